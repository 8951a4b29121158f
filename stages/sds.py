"""The paper's simplifier: Score Distillation Sampling with the condition muted.

Needs the optional extra ``sds`` (``pip install 'layervec[sds]'``) and Stable Diffusion
weights (a Hugging Face model id in the local cache, or a local folder with the
``unet``, ``vae``, ``text_encoder``, ``tokenizer`` and ``scheduler`` sub-folders).

The image is encoded to the SD latent (mean of the VAE posterior times ``latent_scale``).
Each step draws t uniformly in [t_min, t_max), noises the latent, predicts the noise with
the muted condition and applies the SDS gradient w(t) (eps_hat - eps), w = 1, through the
surrogate loss ``loss_scale * sum(grad * z) / (h * w)`` (h, w: latent size) with plain SGD.
The decoded latent after each of ``save_steps`` is a level.

Muting (``mute``): ``empty_prompt`` conditions on the empty prompt; ``zero_guidance``
uses classifier-free guidance with scale 0 (only the unconditional prediction); ``both``
(the default) does both. Every option reduces to the prediction for the empty prompt,
which is the only one computed.
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from pipeline import UserError, check_seed
from stages.simplify import Simplifier

log = logging.getLogger(__name__)

MUTES = ("empty_prompt", "zero_guidance", "both")
CLASSICAL = "the classical simplifiers (simplifier=l0|gaussian|bilateral|slic) need no weights"


@dataclass
class DiffusionModels:
    """What SDS needs from a latent diffusion model."""

    unet: Any
    vae: Any
    text_encoder: Any
    tokenizer: Any
    alphas_cumprod: Any  # torch tensor (T,)


def require_extra() -> None:
    missing = []
    for module in ("diffusers", "transformers"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    if missing:
        raise UserError(f"simplifier=sds needs {' and '.join(missing)}: pip install 'layervec[sds]'; {CLASSICAL}")


def locate_model(model: str) -> str:
    """A local folder holding ``model`` (a folder path or a Hugging Face id); UserError if absent."""
    path = Path(model).expanduser()
    if path.is_dir():
        if not (path / "unet").is_dir():
            raise UserError(f"simplifier.model folder {str(path)!r} has no unet/ sub-folder; "
                            "point it at a diffusers Stable Diffusion folder")
        return str(path)
    if model.startswith((".", "/", "~")):
        raise UserError(f"simplifier.model folder {model!r} does not exist; {CLASSICAL}")
    from huggingface_hub import snapshot_download

    try:
        return snapshot_download(model, local_files_only=True)
    except Exception:  # noqa: BLE001 - any failure means: not in the local cache
        pass
    if os.environ.get("HF_HUB_OFFLINE", "").lower() in ("1", "true", "yes", "on"):
        cache = os.environ.get("HF_HUB_CACHE", "~/.cache/huggingface/hub")
        raise UserError(f"Stable Diffusion weights {model!r} are not in the Hugging Face cache ({cache}) and the hub "
                        f"is offline; download them with `huggingface-cli download {model}` or pass "
                        f"simplifier.model=/path/to/folder; {CLASSICAL}")
    try:
        return snapshot_download(model, allow_patterns=["unet/*", "vae/*", "text_encoder/*", "tokenizer/*",
                                                        "scheduler/*", "model_index.json"])
    except Exception as error:  # noqa: BLE001 - network or hub errors all end the same way
        raise UserError(f"Stable Diffusion weights {model!r} could not be found locally or downloaded "
                        f"({type(error).__name__}); run `huggingface-cli download {model}` where there is network, "
                        f"or pass simplifier.model=/path/to/folder; {CLASSICAL}") from None


def load_models(folder: str, device, dtype) -> DiffusionModels:
    """Load a diffusers Stable Diffusion folder; UNet in ``dtype``, the rest in float32."""
    import torch
    from diffusers import AutoencoderKL, DDPMScheduler, UNet2DConditionModel
    from transformers import CLIPTextModel, CLIPTokenizer

    unet = UNet2DConditionModel.from_pretrained(folder, subfolder="unet", torch_dtype=dtype).to(device)
    vae = AutoencoderKL.from_pretrained(folder, subfolder="vae", torch_dtype=torch.float32).to(device)
    text_encoder = CLIPTextModel.from_pretrained(folder, subfolder="text_encoder").to(device)
    tokenizer = CLIPTokenizer.from_pretrained(folder, subfolder="tokenizer")
    scheduler = DDPMScheduler.from_pretrained(folder, subfolder="scheduler")
    for module in (unet, vae, text_encoder):
        module.eval().requires_grad_(False)
    return DiffusionModels(unet, vae, text_encoder, tokenizer, scheduler.alphas_cumprod.to(device))


def prompt_embedding(models: DiffusionModels, prompt: str):
    import torch

    tokens = models.tokenizer(prompt, padding="max_length", max_length=models.tokenizer.model_max_length,
                              truncation=True, return_tensors="pt").input_ids
    with torch.no_grad():
        return models.text_encoder(tokens.to(models.alphas_cumprod.device))[0]


def sds_levels(models: DiffusionModels, image: np.ndarray, *, steps: int, save_steps: list[int], lr: float,
               t_min: int, t_max: int, loss_scale: float, latent_scale: float, prompt: str, guidance: float,
               seed: int, autocast: bool) -> tuple[list[np.ndarray], dict]:
    """Run SDS on ``image`` ((H, W, 3) in [0, 1], sides multiples of the VAE factor).

    Returns the decoded images after each of ``save_steps`` and a record of the run
    (``timesteps``, ``saved_steps``, ``latent_change``).
    """
    import torch

    device = models.alphas_cumprod.device
    generator = torch.Generator(device="cpu").manual_seed(seed)
    pixels = torch.as_tensor(image, dtype=torch.float32, device=device).permute(2, 0, 1)[None] * 2 - 1
    with torch.no_grad():
        latent = models.vae.encode(pixels).latent_dist.mean * latent_scale
    start = latent.clone()
    latent.requires_grad_(True)
    optimizer = torch.optim.SGD([latent], lr=lr)
    unconditional = prompt_embedding(models, "")
    conditional = prompt_embedding(models, prompt) if guidance != 0 and prompt else None
    area = latent.shape[-1] * latent.shape[-2]
    levels, timesteps, saved = [], [], []
    for step in tqdm(range(1, steps + 1), desc="sds", leave=False, disable=None):
        t = int(torch.randint(t_min, t_max, (1,), generator=generator))
        noise = torch.randn(latent.shape, generator=generator).to(device)
        a = models.alphas_cumprod[t]
        with torch.no_grad():
            noisy = a.sqrt() * latent + (1 - a).sqrt() * noise
            timestep = torch.tensor([t], device=device)
            with torch.autocast(device.type, enabled=autocast):
                predicted = models.unet(noisy.to(models.unet.dtype), timestep, encoder_hidden_states=unconditional.to(models.unet.dtype)).sample
                if conditional is not None:
                    guided = models.unet(noisy.to(models.unet.dtype), timestep, encoder_hidden_states=conditional.to(models.unet.dtype)).sample
                    predicted = predicted + guidance * (guided - predicted)
            gradient = torch.nan_to_num(predicted.float() - noise)  # w(t) = 1
        optimizer.zero_grad()
        (loss_scale * (gradient * latent).sum() / area).backward()
        optimizer.step()
        timesteps.append(t)
        if step in save_steps:
            with torch.no_grad():
                decoded = models.vae.decode(latent / latent_scale).sample
            levels.append(((decoded[0].permute(1, 2, 0).float().cpu().numpy() + 1) / 2).clip(0, 1))
            saved.append(step)
    change = float((latent.detach() - start).abs().mean())
    return levels, {"timesteps": timesteps, "saved_steps": saved, "latent_change": change}


class SdsSimplifier(Simplifier):
    VERSION = 1
    LIBRARIES = ("torch", "diffusers", "transformers", "numpy", "opencv-contrib-python-headless")

    def __init__(self, model: str = "stable-diffusion-v1-5/stable-diffusion-v1-5", mute: str = "both",
                 prompt: str = "", guidance_scale: float = 7.5, steps: int = 80, save_steps=(20, 40, 60, 80),
                 lr: float = 0.1, t_min: int = 50, t_max: int = 949, loss_scale: float = 2000.0,
                 latent_scale: float = 0.18215, resolution: int = 512, seed: int = 0, device: str = "cpu"):
        if mute not in MUTES:
            raise UserError(f"simplifier.mute must be one of {', '.join(MUTES)}, got {mute!r}")
        save_steps = sorted(int(s) for s in save_steps)
        if not save_steps or save_steps[0] < 1 or save_steps[-1] > steps:
            raise UserError(f"simplifier.save_steps must lie in 1..{steps}, got {save_steps}")
        if not 0 <= t_min < t_max or resolution < 8:
            raise UserError("simplifier.t_min < t_max and resolution >= 8 are required")
        require_extra()
        self.folder = locate_model(model)
        self.model, self.mute = model, mute
        self.prompt = "" if mute in ("empty_prompt", "both") else str(prompt)
        self.guidance = 0.0 if mute in ("zero_guidance", "both") else float(guidance_scale)
        self.steps, self.save_steps, self.lr = int(steps), save_steps, float(lr)
        self.t_min, self.t_max, self.loss_scale, self.latent_scale = int(t_min), int(t_max), float(loss_scale), float(latent_scale)
        self.resolution, self.seed, self.device = int(resolution), check_seed(seed, "simplifier.seed"), device
        self._models: DiffusionModels | None = None

    def models(self) -> DiffusionModels:
        import torch

        if self._models is None:
            device = torch.device(self.device)
            dtype = torch.float16 if device.type == "cuda" else torch.float32
            self._models = load_models(self.folder, device, dtype)
        return self._models

    def simplify(self, image):
        import cv2

        models = self.models()
        factor = 2 ** (len(models.vae.config.block_out_channels) - 1)
        height, width = image.shape[:2]
        scale = self.resolution / max(height, width)
        # The model sees the long side at its resolution, both sides multiples of its factor.
        size = (max(factor, round(width * scale / factor) * factor), max(factor, round(height * scale / factor) * factor))
        resized = cv2.resize(image, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC)
        levels, record = sds_levels(
            models, np.clip(resized, 0, 1), steps=self.steps, save_steps=self.save_steps, lr=self.lr,
            t_min=self.t_min, t_max=self.t_max, loss_scale=self.loss_scale, latent_scale=self.latent_scale,
            prompt=self.prompt, guidance=self.guidance, seed=self.seed,
            autocast=models.alphas_cumprod.device.type == "cuda")
        log.info("sds: %d steps, latent moved by %.4f on average", self.steps, record["latent_change"])
        return [cv2.resize(level.astype(np.float32), (width, height), interpolation=cv2.INTER_CUBIC) for level in levels]
