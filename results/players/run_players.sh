#!/usr/bin/env bash
# Player training on a 2-core CPU: two lanes, one torch thread each, run side by side.
#
# Every job resumes from its latest checkpoint (every 100k steps; 50k for the ladder run), so
# re-running this script after a kill or at the start of a session carries unfinished trainings
# forward. A job whose final zip exists is skipped by the command itself (it only re-scores).
#   lane A: the Breakout ladder (seed 1, snapshots at 50k..600k), then Enduro, Qbert, BeamRider
#   lane B: SpaceInvaders, Seaquest, MsPacman
# The lr / clip schedules of the six games decay over 2M steps (as Pong's did); STEPS stops a job
# earlier at a checkpoint boundary when the floor is met.
set -uo pipefail
steps=${STEPS:-2000000}
common="torch_threads=1 log_every=50000"
job() {  # out_dir game steps extra...
  local out=$1 game=$2 n=$3; shift 3
  [ -f "$out/$game.zip" ] && { echo "done: $out"; return 0; }
  mkdir -p "$out"
  python -m bc_lightning.player game=$game steps=$n out_dir=$out $common "$@" \
    hydra.run.dir=$out/logs >>"$out/train.log" 2>&1
}
laneA() {
  job players_out/Breakout-s1 Breakout 600000 seed=1 checkpoint_every=50000
  for g in Enduro Qbert BeamRider; do job players_out/$g $g "$steps"; done
}
laneB() {
  for g in SpaceInvaders Seaquest MsPacman; do job players_out/$g $g "$steps"; done
}
case "${1:-both}" in
  A) laneA ;;
  B) laneB ;;
  *) laneA & laneB; wait ;;
esac
