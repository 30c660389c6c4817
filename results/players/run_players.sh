#!/usr/bin/env bash
# Player training on a 2-core CPU: two lanes, one torch thread each, run side by side.
#
#   results/players/run_players.sh        # both lanes      (A or B: one lane)
#
# Every job resumes from its latest checkpoint (every 100k steps), so re-running this script after
# a kill, or at the start of a session, carries unfinished trainings forward. A job whose final zip
# exists is skipped by the command itself (it only re-scores).
#   lane A: Enduro, Qbert, BeamRider        lane B: SpaceInvaders, Seaquest, MsPacman
#   lane C (run_players.sh C, on its own): MsPacman on a 10M schedule in players_out/MsPacman-10M
#   lane Q (run_players.sh Q, one torch thread: two threads beside other work lose most of their speed): MsPacman's QR-DQN player (algo=qrdqn, RL Zoo
#   Atari hyperparameters, a 1M-step run) in players_out/MsPacman-qrdqn; restored from in_progress/
#   first, so a fresh clone goes on where the last machine stopped; every 50k-step checkpoint from
#   500k on is offered for shipping (the first that passes MsPacman's floor becomes the default)
#   lane G (run_players.sh G, on a GPU machine): the same run, its PPO on the GPU (device=cuda) and
#   its 8 games in worker processes (subprocess_envs=true); C and G share players_out/MsPacman-10M,
#   so either lane resumes the other's checkpoints
# Every schedule (lr, clip) decays over STEPS (2M). Each game first trains to MILESTONE (1M, the
# issue's minimum: stop_at ends the segment on that checkpoint and keeps the 2M schedule) and the
# snapshot ships (python -m bc_lightning.players.embed ... --steps MILESTONE) if it passes its
# floor. Only then does the lane go on to the next game, so every game has a player as early as
# possible; afterwards each training continues to STEPS. A game's embedded player is never
# replaced by this script: shipping a later checkpoint is a decision made on the two scores
# (python -m bc_lightning.players.embed players_out/<Game> <Game> [--steps N]).
# The Breakout ladder was made with: job players_out/Breakout-s1 Breakout 600000 seed=1 checkpoint_every=50000
set -uo pipefail
# One brace block, read whole before it runs, so that editing this file during a run of hours
# cannot change what the run executes (bash otherwise reads a script as it goes).
{
steps=${STEPS:-2000000}
milestone=${MILESTONE:-1000000}
# PRECISION=bf16 (used for Qbert, BeamRider, Seaquest and MsPacman, on a CPU with AMX): the PPO
# updates run the CNN in bf16 autocast, about 1.5-2x the agent steps/s there
# (benchmarks/bench_player_training.py); Breakout, Pong, Enduro and SpaceInvaders were trained in
# fp32. On a CPU without bf16 units bf16 is emulated and many times slower, so the default follows
# the CPU (bc_lightning.cpu_bf16).
default_precision=$(python -c 'from bc_lightning.cpu_bf16 import cpu_has_bf16_units as f; print("bf16" if f() else "fp32")')
common="torch_threads=1 log_every=50000 precision=${PRECISION:-$default_precision}"
job() {  # out_dir game steps extra...
  local out=$1 game=$2 n=$3; shift 3
  [ -f "$out/$game.zip" ] && { echo "done: $out"; return 0; }
  mkdir -p "$out"
  python -m bc_lightning.player game=$game steps=$n out_dir=$out $common "$@" \
    hydra.run.dir=$out/logs >>"$out/train.log" 2>&1
}
ship() {  # out_dir game [embed options]: becomes the game's embedded default if it plays its game
  local out=$1 game=$2; shift 2
  [ -f "bc_lightning/players/embedded/$game.zip" ] && return 0
  OMP_NUM_THREADS=1 python -m bc_lightning.players.embed "$out" "$game" "$@" >>"$out/ship.log" 2>&1 \
    || echo "not shipped: $game $* (see $out/ship.log)"
}
first() {  # game: train to the milestone and ship that snapshot
  local out=players_out/$1
  [ -f "$out/checkpoints/ppo_${milestone}_steps.zip" ] || job "$out" "$1" "$steps" stop_at=$milestone || return 1
  ship "$out" "$1" --steps "$milestone"
}
lane() {  # games...
  for g in "$@"; do first "$g"; done
  for g in "$@"; do job players_out/$g $g "$steps" && ship players_out/$g $g; done
}
long_run() {  # game steps milestones...: a new run on a longer schedule, each milestone shipped if it passes
  local game=$1 n=$2; shift 2
  local out=players_out/$game-$((n / 1000000))M m
  for m in "$@"; do
    [ -f "$out/checkpoints/ppo_${m}_steps.zip" ] || job "$out" "$game" "$n" stop_at=$m || return 1
    ship "$out" "$game" --steps "$m"
  done
  job "$out" "$game" "$n" && ship "$out" "$game"
}
qrdqn_run() {  # MsPacman QR-DQN: one 1M-step segment; each 50k checkpoint from 500k on is offered for shipping
  # One segment, not stop_at milestones: a resume refills the replay buffer (20k steps without updates).
  local out=players_out/MsPacman-qrdqn m pid
  results/players/in_progress.sh restore MsPacman-qrdqn || true
  job "$out" MsPacman 1000000 algo=qrdqn checkpoint_every=50000 log_every=10000 precision=fp32 \
    torch_threads=${THREADS:-1} & pid=$!
  for m in $(seq 500000 50000 1000000); do
    [ -f bc_lightning/players/embedded/MsPacman.zip ] && break
    # The history notes a checkpoint once its zip is written whole.
    saved() { grep -q "\"event\": \"checkpoint\", \"steps\": $m," "$out/history.jsonl" 2>/dev/null; }
    while ! saved && kill -0 $pid 2>/dev/null; do sleep 60; done
    saved || break
    ship "$out" MsPacman --steps "$m"
  done
  wait $pid
}
case "${1:-both}" in
  A) lane Enduro Qbert BeamRider ;;
  B) lane SpaceInvaders Seaquest MsPacman ;;
  # MsPacman's greedy player scored below random after the 2M schedule (results/players/beamrider_mspacman.md):
  # the RL Zoo's 10M schedule, one lane, checked for shipping every 2M steps.
  C) long_run MsPacman 10000000 2000000 4000000 6000000 8000000 ;;
  Q) qrdqn_run ;;
  G) common="$common device=cuda subprocess_envs=true"; long_run MsPacman 10000000 2000000 4000000 6000000 8000000 ;;
  *) lane Enduro Qbert BeamRider & lane SpaceInvaders Seaquest MsPacman; wait ;;
esac
exit
}
