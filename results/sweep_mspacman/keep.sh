#!/usr/bin/env bash
# The MsPacman sweeps outlive the machine they ran on only through the repository (multirun/ is
# local and ignored): this keeps every finished point in in_progress/sweep_mspacman/.
#
#   results/sweep_mspacman/keep.sh save      # before a session stops, with the sweeps unfinished
#   results/sweep_mspacman/keep.sh restore   # run_sweeps.sh does this first, on any machine
#   results/sweep_mspacman/keep.sh drop      # once every sweep has its summary
#
# A finished (or failed) point is its folder's point.json, results.json and .hydra/: a re-run of
# the sweep skips it. A point that had not finished is not kept (its checkpoints are tens of MB):
# it runs again from its start and, being deterministic, gives the same results.
set -euo pipefail
{
here=$(cd "$(dirname "$0")" && pwd)
root=${BC_ROOT:-$(cd "$here/../.." && pwd)}
live=$root/multirun/sweep_mspacman
kept=$root/in_progress/sweep_mspacman
points() { find "$1" -mindepth 3 -maxdepth 3 -name results.json 2>/dev/null | sort; }
copy_points() {  # from to
  local r job rel
  for r in $(points "$1"); do
    job=$(dirname "$r"); rel=${job#"$1"/}
    mkdir -p "$2/$rel"
    cp "$job/point.json" "$job/results.json" "$2/$rel/"
    [ -d "$job/.hydra" ] && cp -r "$job/.hydra" "$2/$rel/"
  done
}
case "${1:-}" in
  save)
    tmp=$kept.tmp; rm -rf "$tmp"; mkdir -p "$tmp"
    copy_points "$live" "$tmp"
    n=$(points "$tmp" | wc -l)
    echo "$n finished points kept. \`results/sweep_mspacman/run_sweeps.sh\` restores them and runs the rest." \
      > "$tmp/resume.txt"
    # Replaced whole, so a kill mid-copy never leaves a half-saved sweep under its name.
    rm -rf "$kept"; mv "$tmp" "$kept"
    echo "kept $n finished sweep points in in_progress/sweep_mspacman"
    BC_ROOT=$root "$here/../players/in_progress.sh" readme ;;
  restore)
    [ -d "$kept" ] || { echo "no in_progress/sweep_mspacman: nothing to restore"; exit 0; }
    mkdir -p "$live"
    # A point already here (this machine ran it) is left as it is.
    for r in $(points "$kept"); do
      job=$(dirname "$r"); rel=${job#"$kept"/}
      [ -f "$live/$rel/results.json" ] && continue
      mkdir -p "$live/$rel"; cp -r "$job/." "$live/$rel/"
    done
    echo "restored the kept sweep points into multirun/sweep_mspacman" ;;
  drop)
    rm -rf "$kept"; echo "dropped in_progress/sweep_mspacman"
    BC_ROOT=$root "$here/../players/in_progress.sh" readme ;;
  *) echo "usage: $0 save | restore | drop" >&2; exit 2 ;;
esac
exit
}
