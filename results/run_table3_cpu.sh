#!/usr/bin/env bash
# One Table III row on a 2-core CPU: results/run_table3_cpu.sh <Game>
#
# The game's reduced protocol is conf/game_budget/<Game>_cpu.yaml (budget=cpu; Breakout has none
# and runs the paper's full protocol): generate the dataset, train the three imitators in two
# lanes (Combined VAE then CNN, and the Separate VAE), one torch thread each, in fp32 (on a CPU with
# bf16 units, EXTRA=trainer.precision=bf16-mixed is about 1.6x faster; the label names it),
# then evaluate all three together on the same episodes from their best-validation checkpoints,
# let each clone play (its own game score beside the player's), and write the report. Every results.json label names each departure from the paper.
#
# Every step resumes: re-run the script after a kill (a finished training is not repeated).
set -euo pipefail
# The body is one brace block, read whole before it runs: bash otherwise reads a script as it goes,
# so editing it (or a git pull) during an hour-long run would make the run execute garbage.
{
game=${1:?usage: results/run_table3_cpu.sh <Game>}
out=${OUT:-outputs/table3_cpu/$game}
common="game=$game budget=cpu ${EXTRA:-}"   # EXTRA: more overrides for every step (a smoke run: EXTRA=experiment=quick)
python -m bc_lightning.generate $common
train() {  # model
  local m=$1 resume=""
  [ -f "$out/$m/results.json" ] && { echo "done: $out/$m"; return 0; }
  [ -f "$out/$m/checkpoints/last.ckpt" ] && resume="ckpt_path=last"
  python -m bc_lightning.train model=$m $common callbacks.progress_bar=null callbacks.algorithm1=null $resume \
    hydra.run.dir=$out/$m
}
( train combined && train cnn ) &
lane=$!
train separate
wait $lane
# WHICH=last evaluates the end of training instead of the best-validation checkpoint.
ckpt() { python -c 'import json, sys; print(json.load(open(sys.argv[1]))["checkpoints"][sys.argv[2]])' "$out/$1/results.json" "${WHICH:-best}"; }
[ -f "$out/evaluate/results.json" ] || python -m bc_lightning.evaluate $common \
  checkpoints=[$(ckpt combined),$(ckpt cnn),$(ckpt separate)] hydra.run.dir=$out/evaluate
# The clones at the controls (eval.driver=imitator): each clone's own score beside the player's on the
# same seeds, to the first life loss (CLONE_EPISODES interpolatory episodes) and over full games.
[ -f "$out/clone_drives/results.json" ] || python -m bc_lightning.evaluate $common eval.driver=imitator \
  conditions=[interpolatory] eval.interpolatory.episodes=${CLONE_EPISODES:-12} eval.full_games=${FULL_GAMES:-5} \
  checkpoints=[$(ckpt combined),$(ckpt cnn),$(ckpt separate)] hydra.run.dir=$out/clone_drives
python -m bc_lightning.report $out
exit
}
