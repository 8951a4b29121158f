# @package _global_
# Ablation: with and without the overlap loss of the structure optimisation.
hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/ablate_overlap/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      structure.overlap_weight: 2.0e-7,0
      input: ${images:${dataset}}
