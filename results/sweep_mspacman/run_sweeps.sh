#!/usr/bin/env bash
# The paper's MsPacman sweeps (Table II) on a 2-core CPU, at budget=sweep_cpu (conf/budget/sweep_cpu.yaml):
#
#   results/sweep_mspacman/run_sweeps.sh          # both lanes, then the comparison page
#
#   lane A: hparams_search=mspacman_cnn (12 points, about 2 min each: one sweep finishes early),
#           then mspacman_combined (12 points)
#   lane B: hparams_search=mspacman_separate (12 points: the VAE, by validation reconstruction loss),
#           then mspacman_separate_predictor (12 points, on the VAE that won step 1)
# Each sweep runs in its fixed folder multirun/sweep_mspacman/<sweep>, one torch thread, with the
# default (embedded) MsPacman player. Re-running this script after a kill skips every finished or
# failed point and resumes the killed one; a point that diverges is recorded as failed and the
# sweep goes on. The summaries, each sweep's wall time and the comparison with Table II are
# copied to results/sweep_mspacman/ (python results/sweep_mspacman/compare.py).
set -euo pipefail
{
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
out=results/sweep_mspacman
sweep() {  # name [overrides...]: one sweep, timed; its summary copied next to this script
  local name=$1 t0; shift
  t0=$(date +%s)
  python -m bc_lightning.train hparams_search="$name" budget=sweep_cpu callbacks.progress_bar=null "$@" \
    >>"$out/$name.log" 2>&1
  # Wall time of this invocation, appended: a sweep resumed after a kill has several lines.
  echo "$(date -u +%FT%TZ) $name $(( $(date +%s) - t0 )) s" >>"$out/wall_times.txt"
  cp "multirun/sweep_mspacman/$name/sweep_summary.md" "$out/$name.md"
  cp "multirun/sweep_mspacman/$name/sweep_summary.csv" "$out/$name.csv"
}
winner() {  # csv metric mode: the winner's overrides of model.vae_*
  python - "$1" "$2" "$3" <<'PY'
import csv, math, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r["status"] == "ok" and r[sys.argv[2]] not in ("", "None")]
best = (min if sys.argv[3] == "min" else max)(rows, key=lambda r: float(r[sys.argv[2]]))
print(" ".join(o for o in best["overrides"].split() if o.startswith("model.vae_")))
PY
}
lane_a() { sweep mspacman_cnn; sweep mspacman_combined; }
lane_b() {
  sweep mspacman_separate
  # shellcheck disable=SC2046
  sweep mspacman_separate_predictor $(winner "$out/mspacman_separate.csv" val/loss_recon min)
}
# Points finished on another machine come back from the repository first (keep.sh save kept them).
results/sweep_mspacman/keep.sh restore
# The four sweeps share one dataset (the same player and 18 trajectories): generated once, first.
python -m bc_lightning.generate game=MsPacman budget=sweep_cpu >>"$out/generate.log" 2>&1
lane_a & a=$!
lane_b & b=$!
status=0
wait $a || status=1
wait $b || status=1
python "$out/compare.py"
exit $status
}
