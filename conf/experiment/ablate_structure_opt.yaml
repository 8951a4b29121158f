# @package _global_
# Ablation: with and without the Stage I structure optimisation.
hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/ablate_structure_opt/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      structure.iterations: 50,0
      input: ${images:${dataset}}
