# @package _global_
# A reduced protocol sized for a 2-core CPU: about 75 min per game for all three imitators (two
# training lanes, one torch thread each, bf16 autocast) plus their joint Algorithm-1 evaluation.
# The per-game sizes are in conf/game_budget/<Game>_cpu.yaml; a game without one (Breakout) runs
# the paper's full protocol. The start mix, split, hyperparameters (Pong's CNN override included)
# and both evaluation conditions stay the paper's; trajectories, then epochs, then episodes are
# cut, in that order, and every results.json label names each cut.
#   python -m bc_lightning.train game=Qbert model=cnn budget=cpu
#   python -m bc_lightning.train experiment=table3_cpu        # all games x all models
#   results/run_table3_cpu.sh Qbert                            # one game: generate, 3 trainings, joint evaluation, report
torch_threads: 1
trainer:
  precision: bf16-mixed    # autocast on the CPU; weights and losses stay fp32 (named in the label)
