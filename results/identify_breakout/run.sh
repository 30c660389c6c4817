#!/usr/bin/env bash
# Who is playing? on the Breakout ladder: K = 6 players (random, four snapshots of one PPO run, and
# the shipped player, which is a separate ~600k-step run of similar skill to the 600k snapshot).
# Reduced budget for a 2-core CPU (about 30-40 min there, alone): 120 trajectories per player
# (the paper's 4:1:1 start mix; paper 300), 8 epochs (paper 20), 30 held-out trajectories per
# player, 30 cross-imitation episodes per driver (paper's Algorithm 1: 300), the pooled Combined
# VAE for 1 epoch. Resumable: rerun the same command (same RUN folder) after a kill.
# Usage: results/identify_breakout/run.sh
# The committed results were made from the seed-1 run's own checkpoints (LADDER=players_out/Breakout-s1/checkpoints,
# file:$LADDER/ppo_<N>_steps.zip); the embedded ppo-s1-* variants are those checkpoints without
# their optimizer state: the same policy weights, other file hashes (so other dataset folders).
set -euo pipefail
cd "$(dirname "$0")/../.."
RUN=${RUN:-outputs/identify/Breakout_ladder}
OUT=results/identify_breakout
players="[random,embedded:ppo-s1-100k,embedded:ppo-s1-200k,embedded:ppo-s1-400k,embedded:ppo-s1-600k,embedded]"
cmd=(python -m bc_lightning.identify game=Breakout "players=$players" model=cnn
     data.protocol.trajectories=120 epochs=8 eval.heldout.episodes=30 eval.interpolatory.episodes=30
     identify.pooled_vae=true identify.pooled_epochs=1 "hydra.run.dir=$RUN")
echo "${cmd[@]}" > "$OUT/command.txt"
start=$(date +%s)
"${cmd[@]}" 2>&1 | tee "$OUT/identify.log.txt"
echo "wall time: $(( $(date +%s) - start )) s" | tee -a "$OUT/command.txt"
cp "$RUN"/identify.json "$RUN"/identify.md "$RUN"/accuracy.csv "$RUN"/*.png "$OUT"/
mkdir -p "$OUT/players" && cp -r "$RUN"/players/. "$OUT/players/" 2>/dev/null || true
