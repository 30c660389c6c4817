# @package _global_
# The paper's MsPacman sweeps (hparams_search=mspacman_*, Table II) on a 2-core CPU:
#   python -m bc_lightning.train hparams_search=mspacman_combined budget=sweep_cpu
#   results/sweep_mspacman/run_sweeps.sh            # all four, two lanes, then the summaries
# Each point trains on 18 trajectories (paper 300) for 8 epochs (paper 20): about 5.5k training
# stacks, so about 7 min per Combined VAE point and 2 per CNN point at one torch thread (12 ms per
# training stack and epoch for the Combined VAE, conf/budget/cpu.yaml). The grid, the split and
# every other hyperparameter stay the paper's; every point's label names the cuts and this budget.
# The points optimize a validation metric, as the paper's tuning did, so Algorithm 1 and the
# synthetic frames are off. The sweep folder is fixed: re-running the same command after a kill
# skips the finished points (and those that failed), resumes the killed one from its last.ckpt,
# and writes sweep_summary.md at the end whatever the points' outcomes.
budget_name: sweep_cpu
torch_threads: 1
data:
  protocol:
    trajectories: 18     # paper 300; a multiple of 6 keeps the 4:1:1 start mix
epochs: 8                # paper 20
trainer:
  precision: 32-true
callbacks:
  algorithm1: null
  synthetic_frames: null
hydra:
  sweep:
    # Named by the sweep (each hparams_search sets sweep_name): Hydra's own ${hydra:runtime.choices...}
    # does not resolve here, where the basic sweeper reads the folder before HydraConfig is set.
    dir: multirun/sweep_mspacman/${sweep_name}
