# @package _global_
# One SLURM job per point, via submitit (pip install -e ".[slurm]"). Edit partition and account
# for your cluster; Lightning reads the SLURM environment by itself (trainer=ddp for several GPUs).
#   python -m bc_lightning.train experiment=table3 launcher=slurm trainer=gpu
defaults:
  - override /hydra/launcher: submitit_slurm

hydra:
  launcher:
    timeout_min: 720
    cpus_per_task: 8
    gpus_per_node: 1
    tasks_per_node: 1
    mem_gb: 64
    nodes: 1
    partition: null
    additional_parameters: {}
    setup: []
