#!/usr/bin/env bash
# Table III, Breakout row, full paper protocol, on a 2-core CPU.
#
# Each model trains 20 epochs (the Separate VAE 20 + 20) in bf16 autocast, one torch thread per
# run, two runs side by side (Combined then CNN in one lane, Separate in the other). The
# Combined run also evaluates itself by Algorithm 1 at the end of fit (the default callback);
# then the three are evaluated together on the same 600 episodes, as the paper compares them,
# and the report puts our row beside the paper's.
#
# Every step resumes: re-run this script after a kill (training continues from last.ckpt).
set -euo pipefail
out=${OUT:-outputs/table3_breakout}
common="game=Breakout trainer.precision=bf16-mixed torch_threads=1 callbacks.progress_bar=null ckpt_path=last"
python -m bc_lightning.generate game=Breakout
train() {  # model, extra overrides...
  local m=$1; shift
  python -m bc_lightning.train model=$m $common hydra.run.dir=$out/$m "$@"
}
( train combined && train cnn callbacks.algorithm1=null ) &
lane=$!
train separate callbacks.algorithm1=null
wait $lane
# Each imitator is evaluated from its best-validation-accuracy checkpoint, as its results.json names it
# (WHICH=last: the end of training instead).
ckpt() { python -c 'import json, sys; print(json.load(open(sys.argv[1]))["checkpoints"][sys.argv[2]])' "$out/$1/results.json" "${WHICH:-best}"; }
python -m bc_lightning.evaluate game=Breakout \
  checkpoints=[$(ckpt combined),$(ckpt cnn),$(ckpt separate)] \
  hydra.run.dir=$out/evaluate
python -m bc_lightning.report $out
