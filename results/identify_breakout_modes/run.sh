#!/usr/bin/env bash
# Who is playing? K = 12 Breakout players: the ladder's five snapshots and the default player, each
# greedy and sampling (player.policy=sample, T = 1), so every network appears in two modes (#31 item 6).
# Reduced budget for a 2-core CPU: 60 trajectories per player (the paper's 4:1:1 start mix; paper
# 300), 6 epochs (paper 20), CNN clones, 20 held-out trajectories and 20 cross-imitation episodes per
# player. Resumable: rerun the same command (same RUN folder) after a kill.
# Usage: results/identify_breakout_modes/run.sh
set -euo pipefail
{
cd "$(dirname "$0")/../.."
RUN=${RUN:-outputs/identify/Breakout_modes}
OUT=results/identify_breakout_modes
players="["
for v in ppo-s1-50k ppo-s1-100k ppo-s1-200k ppo-s1-400k ppo-s1-600k; do players+="embedded:$v,embedded:$v@sample,"; done
players+="embedded,embedded@sample]"
cmd=(python -m bc_lightning.identify game=Breakout "players=$players" model=cnn torch_threads=1
     data.protocol.trajectories=60 epochs=6 eval.heldout.episodes=20 eval.interpolatory.episodes=20 "hydra.run.dir=$RUN")
echo "${cmd[@]}" > "$OUT/command.txt"
start=$(date +%s)
"${cmd[@]}" 2>&1 | tee "$OUT/identify.log.txt"
echo "wall time: $(( $(date +%s) - start )) s" | tee -a "$OUT/command.txt"
cp "$RUN"/identify.json "$RUN"/identify.md "$RUN"/accuracy.csv "$RUN"/*.png "$OUT"/
mkdir -p "$OUT/players" && cp -r "$RUN"/players/. "$OUT/players/" 2>/dev/null || true
exit
}
