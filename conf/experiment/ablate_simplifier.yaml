# @package _global_
# Ablation: the simplified sequence from each simplifier (the paper: SDS vs Gaussian,
# bilateral, SLIC; here the classical ones and L0; add sds where its weights exist).
hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/ablate_simplifier/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      simplifier: regions,l0,gaussian,bilateral,slic
      input: ${images:${dataset}}
