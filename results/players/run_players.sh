#!/usr/bin/env bash
# Player training on a 2-core CPU: two lanes, one torch thread each, run side by side.
#
# Every job resumes from its latest checkpoint (every 100k steps; 50k for the ladder run), so
# re-running this script after a kill or at the start of a session carries unfinished trainings
# forward. A job whose final zip exists is skipped by the command itself (it only re-scores).
#   lane A: the Breakout ladder (seed 1, snapshots at 50k..600k), then Enduro, Qbert, BeamRider
#   lane B: SpaceInvaders, Seaquest, MsPacman
# The lr / clip schedules of the six games decay over 2M steps (as Pong's did). A finished player
# is shipped (python -m bc_lightning.players.embed) when it passes its floor. A checkpoint can be
# shipped before the run ends: python -m bc_lightning.players.embed players_out/<Game> <Game> --steps 1000000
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
ship() {  # out_dir game: the finished player becomes the game's embedded default if it plays its game
  [ -f "bc_lightning/players/embedded/$2.zip" ] && return 0
  OMP_NUM_THREADS=1 python -m bc_lightning.players.embed "$1" "$2" >>"$1/ship.log" 2>&1 || echo "not shipped: $2 (see $1/ship.log)"
}
laneA() {
  job players_out/Breakout-s1 Breakout 600000 seed=1 checkpoint_every=50000
  for g in Enduro Qbert BeamRider; do job players_out/$g $g "$steps" && ship players_out/$g $g; done
}
laneB() {
  for g in SpaceInvaders Seaquest MsPacman; do job players_out/$g $g "$steps" && ship players_out/$g $g; done
}
case "${1:-both}" in
  A) laneA ;;
  B) laneB ;;
  *) laneA & laneB; wait ;;
esac
