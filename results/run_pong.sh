#!/usr/bin/env bash
# Table III, Pong row, REDUCED protocol, on a 2-core CPU (about 85 min in bf16 with AMX, 3 h in fp32 on AVX2).
#
# The paper's Pong protocol (300 full games, about 730k stacks, 20 epochs, 300 + 300 episodes of
# full games) is several CPU-days here. conf/game_budget/Pong_cpu.yaml keeps the start mix, sticky
# actions, split, models and hyperparameters (the CNN's Pong override included) and cuts 18
# trajectories, 10 epochs and 12 episodes per condition; every results.json label names each cut.
# On a GPU machine run the full protocol instead: python -m bc_lightning.train game=Pong ...
# without budget=cpu. Every step resumes after a kill.
set -euo pipefail
OUT=${OUT:-outputs/table3_pong} exec bash "$(dirname "$0")/run_table3_cpu.sh" Pong
