# @package _global_
# Ablation: with and without the simplified sequence (simplifier=none keeps only L0).
hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/ablate_sequence/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      simplifier: regions,none
      input: ${images:${dataset}}
