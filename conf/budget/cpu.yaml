# @package _global_
# A reduced protocol sized for a 2-core CPU: about 75 min per game for all three imitators (two
# training lanes, one torch thread each, fp32) plus their joint Algorithm-1 evaluation.
# The per-game sizes are in conf/game_budget/<Game>_cpu.yaml; a game without one (Breakout) runs
# the paper's full protocol. The start mix, split, hyperparameters (Pong's CNN override included)
# and both evaluation conditions stay the paper's; trajectories, then epochs, then episodes are
# cut, in that order, and every results.json label names each cut.
# The per-game sizes assume about 12 ms per training stack and epoch for the Combined VAE + CNN lane
# (first measured on Pong in bf16 with AMX). In fp32 on a 2-core AVX2 machine Qbert measured 10.7 ms
# (Combined VAE 8.9 + CNN 1.8) and the Separate VAE 11.1 ms (5.5 per stage), so the estimate holds.
#   python -m bc_lightning.train game=Qbert model=cnn budget=cpu
#   python -m bc_lightning.train experiment=table3_cpu        # all games x all models
#   results/run_table3_cpu.sh Qbert                            # one game: generate, 3 trainings, joint evaluation, report
torch_threads: 1
trainer:
  # The paper's fp32. bf16-mixed autocast is about 1.6x faster on CPUs with bf16 units (AMX or
  # AVX512-BF16), but 7-13x slower on one without them (measured: benchmarks/bench_precision.py), so
  # it is an opt-in: trainer.precision=bf16-mixed (named in the label). Training warns where it would be slow.
  precision: 32-true
