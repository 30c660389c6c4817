#!/usr/bin/env bash
# Who is playing? K = 12 Breakout players: the ladder's five snapshots and the default player, each
# greedy and sampling (player.policy=sample, T = 1), so every network appears in two modes (#31 item 6).
# Reduced budget for a 2-core CPU: TRAJ=120 trajectories per player (the paper's 4:1:1 start mix;
# paper 300), EPOCHS=8 (paper 20), CNN clones trained with THREADS=2 torch threads, 20 held-out
# trajectories and 20 cross-imitation episodes per player. Resumable: rerun the same command (same
# RUN folder) after a kill. The first, smaller run was TRAJ=60 EPOCHS=6 THREADS=1
# OUT=results/identify_breakout_modes/budget_60x6. TARGETS=distribution trains every clone on the
# distribution its player drew each action from, as the dataset records it (a distillation; one-hot
# for a greedy player): OUT=results/identify_breakout_modes/distilled, and with EPOCHS=20
# OUT=results/identify_breakout_modes/distilled_20_epochs.
# Usage: [TRAJ=120] [EPOCHS=8] [THREADS=2] [TARGETS=selected] [OUT=...] results/identify_breakout_modes/run.sh
set -euo pipefail
{
cd "$(dirname "$0")/../.."
TRAJ=${TRAJ:-120}
EPOCHS=${EPOCHS:-8}
THREADS=${THREADS:-2}
TARGETS=${TARGETS:-selected}
suffix=$([ "$TARGETS" = selected ] || echo "_$TARGETS")
RUN=${RUN:-outputs/identify/Breakout_modes_${TRAJ}x${EPOCHS}$suffix}
OUT=${OUT:-results/identify_breakout_modes}
mkdir -p "$OUT"
players="["
for v in ppo-s1-50k ppo-s1-100k ppo-s1-200k ppo-s1-400k ppo-s1-600k; do players+="embedded:$v,embedded:$v@sample,"; done
players+="embedded,embedded@sample]"
cmd=(python -m bc_lightning.identify game=Breakout "players=$players" model=cnn torch_threads=$THREADS
     data.protocol.trajectories=$TRAJ epochs=$EPOCHS eval.heldout.episodes=20 eval.interpolatory.episodes=20 "hydra.run.dir=$RUN")
[ "$TARGETS" = selected ] || cmd+=("data.targets=$TARGETS")
echo "${cmd[@]}" > "$OUT/command.txt"
start=$(date +%s)
"${cmd[@]}" 2>&1 | tee "$OUT/identify.log.txt"
echo "wall time: $(( $(date +%s) - start )) s" | tee -a "$OUT/command.txt"
# Keep the pipeline's own lines (per player: its clone's accuracy and temperature), not the progress bars.
{ grep "identification.pipeline" "$OUT/identify.log.txt" || true; } > "$OUT/identify.log.tmp"
mv "$OUT/identify.log.tmp" "$OUT/identify.log.txt"
cp "$RUN"/identify.json "$RUN"/identify.md "$RUN"/accuracy.csv "$RUN"/*.png "$OUT"/
mkdir -p "$OUT/players" && cp -r "$RUN"/players/. "$OUT/players/" 2>/dev/null || true
exit
}
