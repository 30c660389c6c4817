#!/usr/bin/env bash
# Table III, Pong row, REDUCED protocol, on a 2-core CPU.
#
# The paper's Pong protocol (300 full games, ~730k stacks, 20 epochs, 300 + 300 evaluation
# episodes of full games) is several CPU-days here, so this run keeps the start mix, sticky
# actions, split, models and hyperparameters, and shrinks only the sizes set below. Every run's
# results.json carries a `label` that lists each departure from the paper (bc_lightning.paper.
# protocol_deviations), and the report prints it in the row, so the row cannot pass for a full one.
# On a GPU machine run the full protocol instead: drop the TRAJ/EPOCHS/EPISODES overrides.
#
# Every step resumes: re-run this script after a kill.
set -euo pipefail
out=${OUT:-outputs/table3_pong}
TRAJ=${TRAJ:-18}          # paper: 300 (same 4:1:1 start mix: 12/3/3, split 14 train / 4 val)
EPOCHS=${EPOCHS:-10}      # paper: 20
EPISODES=${EPISODES:-12}  # paper: 300 per condition (interpolatory 8/2/2)
data="game=Pong data.protocol.trajectories=$TRAJ"
common="$data epochs=$EPOCHS trainer.precision=bf16-mixed torch_threads=1 callbacks.progress_bar=null ckpt_path=last callbacks.algorithm1=null"
python -m bc_lightning.generate $data
train() {  # model, extra overrides...
  local m=$1; shift
  python -m bc_lightning.train model=$m $common hydra.run.dir=$out/$m "$@"
}
( train combined && train cnn ) &
lane=$!
train separate
wait $lane
# Each imitator is evaluated from its best-validation-accuracy checkpoint, as its results.json names it
# (WHICH=last: the end of training instead).
ckpt() { python -c 'import json, sys; print(json.load(open(sys.argv[1]))["checkpoints"][sys.argv[2]])' "$out/$1/results.json" "${WHICH:-best}"; }
python -m bc_lightning.evaluate $data \
  eval.interpolatory.episodes=$EPISODES eval.extrapolatory.episodes=$EPISODES \
  checkpoints=[$(ckpt combined),$(ckpt cnn),$(ckpt separate)] \
  hydra.run.dir=$out/evaluate
python -m bc_lightning.report $out
