#!/usr/bin/env bash
# Table III rows on a 2-core CPU: results/run_table3_cpu.sh <Game> [<Game> ...]
#
# The game's reduced protocol is conf/game_budget/<Game>_cpu.yaml (budget=cpu; Breakout has none
# and runs the paper's full protocol): generate the dataset, train the three imitators in two
# lanes, one torch thread each, in fp32 (on a CPU with bf16 units, EXTRA=trainer.precision=bf16-mixed
# is about 1.6x faster; the label names it), then evaluate all three together on the same episodes
# from their best-validation checkpoints, let each clone play (its own game score beside the
# player's), and write the report. Every results.json label names each departure from the paper.
#
# Several games run as a pipeline, so neither core waits while the other finishes a game:
#   lane A, per game: generate, Combined VAE, CNN; then straight on to the next game;
#   lane B, per game: Separate VAE (once lane A has generated that game's data), then, once lane A
#           has trained that game's other two, the joint evaluation, the clone drives and the report.
# Each game's results are the same bytes as when it runs alone: only the order of the runs changes.
# Each game goes to $ROOT/<Game> (ROOT defaults to outputs/table3_cpu); OUT names the folder
# instead, for a single game. A stochastic player's rows, e.g.:
#   ROOT=outputs/table3_sample EXTRA=player.policy=sample results/run_table3_cpu.sh Breakout
# LANES=1 runs one step at a time instead, a whole game before the next, to leave the other core
# to other work.
#
# Every step resumes: re-run the script after a kill (a finished training is not repeated).
# Stop it with Ctrl-C (or SIGTERM to its process group): each training saves last.ckpt first.
set -euo pipefail
# The body is one brace block, read whole before it runs: bash otherwise reads a script as it goes,
# so editing it (or a git pull) during an hour-long run would make the run execute garbage.
{
[ $# -ge 1 ] || { echo "usage: results/run_table3_cpu.sh <Game> [<Game> ...]" >&2; exit 2; }
[ $# -eq 1 ] || [ -z "${OUT:-}" ] || {
  echo "OUT=$OUT names one game's folder, but $# games were given: unset OUT (each game goes to ${ROOT:-outputs/table3_cpu}/<Game>)" >&2
  exit 2
}
case ${LANES:-2} in 1|2) ;; *) echo "LANES=$LANES: give 1 (one run at a time, beside other work) or 2 (the default)" >&2; exit 2 ;; esac
games=("$@")
# A game's folder, and the overrides of every step (EXTRA: more of them, e.g. EXTRA=experiment=quick for a smoke run).
folder() { echo "${OUT:-${ROOT:-outputs/table3_cpu}/$1}"; }
common() { echo "game=$1 budget=cpu ${EXTRA:-}"; }

train() {  # game model
  local game=$1 m=$2 out resume=""
  out=$(folder "$game")
  [ -f "$out/$m/results.json" ] && { echo "done: $out/$m" >&2; return 0; }
  [ -f "$out/$m/checkpoints/last.ckpt" ] && resume="ckpt_path=last"
  python -m bc_lightning.train model="$m" $(common "$game") callbacks.progress_bar=null callbacks.algorithm1=null \
    $resume hydra.run.dir="$out/$m" >&2
}

# WHICH=last evaluates the end of training instead of the best-validation checkpoint.
ckpt() {  # folder model
  # results.json records its checkpoints relative to its own folder.
  python -c 'import json, sys; from bc_lightning.recorded_paths import resolve_recorded_path as r
print(r(json.load(open(sys.argv[1]))["checkpoints"][sys.argv[2]], sys.argv[3]))' \
    "$1/$2/results.json" "${WHICH:-best}" "$1/$2"
}

finish() {  # game: the joint evaluation, the clones at the controls, the report
  local game=$1 out checkpoints
  out=$(folder "$game")
  checkpoints="checkpoints=[$(ckpt "$out" combined),$(ckpt "$out" cnn),$(ckpt "$out" separate)]"
  [ -f "$out/evaluate/results.json" ] || python -m bc_lightning.evaluate $(common "$game") \
    "$checkpoints" hydra.run.dir="$out/evaluate" >&2
  # eval.driver=imitator: each clone's own score beside the player's on the same seeds, to the first
  # life loss (CLONE_EPISODES interpolatory episodes) and over full games.
  [ -f "$out/clone_drives/results.json" ] || python -m bc_lightning.evaluate $(common "$game") eval.driver=imitator \
    conditions=[interpolatory] eval.interpolatory.episodes="${CLONE_EPISODES:-12}" eval.full_games="${FULL_GAMES:-5}" \
    "$checkpoints" hydra.run.dir="$out/clone_drives" >&2
  python -m bc_lightning.report "$out"
}

# Lane A tells lane B what it has done, one line per event, through the pipe between them; its own
# runs log to stderr. If lane A fails, lane B finishes what it was told and the pipeline fails.
lane_a() {
  local game
  for game in "${games[@]}"; do
    python -m bc_lightning.generate $(common "$game") >&2
    echo "data $game"
    train "$game" combined
    train "$game" cnn
    echo "models $game"
  done
}
lane_b() {
  local event game
  while read -r event game; do
    case $event in
      # </dev/null: the runs must not read lane A's events from this loop's stdin.
      data) train "$game" separate </dev/null ;;
      models) finish "$game" </dev/null ;;
    esac
  done
}
if [ "${LANES:-2}" = 1 ]; then
  # One core, one run at a time (e.g. beside a player training), game by game: lane A's steps of a
  # game, then its lane-B steps, then the next game. The subshell keeps games=(...) to itself.
  for game in "${games[@]}"; do
    events=$(games=("$game"); lane_a)
    lane_b <<<"$events"
  done
else
  lane_a | lane_b
fi
exit
}
