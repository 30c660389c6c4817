#!/usr/bin/env bash
# Table III, Breakout row, full paper protocol, on a 2-core CPU. Each model trains 20 epochs
# (the Separate VAE 20 + 20) in bf16 autocast; the three are then evaluated together by
# Algorithm 1 on the same 600 episodes, as the paper compares them.
set -euo pipefail
out=${OUT:-outputs/table3_breakout}
python -m bc_lightning.generate game=Breakout
for m in combined cnn separate; do
  python -m bc_lightning.train game=Breakout model=$m trainer.precision=bf16-mixed \
    callbacks.algorithm1=null callbacks.progress_bar=null hydra.run.dir=$out/$m
done
python -m bc_lightning.evaluate game=Breakout \
  checkpoints=[$out/combined/checkpoints/last.ckpt,$out/cnn/checkpoints/last.ckpt,$out/separate/checkpoints/last.ckpt] \
  hydra.run.dir=$out/evaluate
python -m bc_lightning.report $out
