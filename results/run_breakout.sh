#!/usr/bin/env bash
# Table III, Breakout row, full paper protocol, on a 2-core CPU (about 3.5 h).
#
# Breakout has no reduced budget (conf/game_budget/ holds none for it), so the one-row script runs
# the paper's protocol: 300 trajectories, 20 epochs (the Separate VAE 20 + 20), 300 + 300 episodes,
# in fp32 (the committed row ran with EXTRA=trainer.precision=bf16-mixed on a CPU with AMX), one
# torch thread per run, two lanes. Every step resumes after a kill.
set -euo pipefail
OUT=${OUT:-outputs/table3_breakout} exec bash "$(dirname "$0")/run_table3_cpu.sh" Breakout
