# Slurm through Hydra's submitit launcher (pip install 'layervec[slurm]').
# Use with: python run.py -m hydra/launcher=slurm hydra.launcher.partition=NAME ...
# Put the cache on the shared filesystem (cache_dir=/shared/path, cache.lock=lockfile).
defaults:
  - submitit_slurm

timeout_min: 120
cpus_per_task: 4
gpus_per_node: 0
tasks_per_node: 1
mem_gb: 16
nodes: 1
partition: null
array_parallelism: 32
