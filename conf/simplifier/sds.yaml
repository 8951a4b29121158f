# Score Distillation Sampling with Stable Diffusion, condition muted (the paper's simplifier).
# Needs: pip install 'layervec[sds]' and the weights (a Hugging Face id in the local cache or a folder).
_target_: stages.sds.SdsSimplifier
model: stable-diffusion-v1-5/stable-diffusion-v1-5
mute: both               # empty_prompt | zero_guidance | both
prompt: ""               # used only with mute=zero_guidance (and then weighted 0)
guidance_scale: 7.5      # used only with mute=empty_prompt (conditional = unconditional)
steps: 80
save_steps: [20, 40, 60, 80]
lr: 0.1                  # plain SGD on the latent
t_min: 50                # timesteps uniform in [t_min, t_max)
t_max: 949
loss_scale: 2000.0       # the surrogate loss sum(grad * z) / (h * w) is scaled by this
latent_scale: 0.18215
resolution: 512          # long side the model sees
seed: ${seed}
device: ${device}
