#!/usr/bin/env bash
# A training of hours outlives the machine it ran on only through the repository: players_out/ is
# local and ignored. This keeps one resumable copy of each unfinished run in in_progress/.
#
#   results/players/in_progress.sh save players_out/MsPacman-qrdqn     # before a session stops
#   results/players/in_progress.sh restore MsPacman-qrdqn              # on a fresh clone, before resuming
#   results/players/in_progress.sh drop MsPacman-qrdqn                 # once the player has shipped
#
# save copies the run's latest checkpoint (weights, target network, optimizer, counters and
# epsilon; never a replay buffer), its history, wall time, log and Hydra config into
# in_progress/<run>/, replacing the older checkpoint there. restore copies it back into
# players_out/<run>/ unless that folder already holds a checkpoint as far along or further.
# The same player command then resumes it (in_progress/README.md gives each run's command).
set -euo pipefail
{
# BC_ROOT: the repository (default: the one holding this script); tests point it elsewhere.
root=${BC_ROOT:-$(cd "$(dirname "$0")/../.." && pwd)}
steps_of() { basename "$1" | sed -E 's/^[a-z0-9]+_([0-9]+)_steps\.zip$/\1/'; }
latest() { ls "$1"/*_steps.zip 2>/dev/null | awk -F_ '{print $(NF-1), $0}' | sort -n | tail -1 | cut -d" " -f2- || true; }
readme() {  # in_progress/README.md: one line per unfinished run, with the commands that resume it
  local d out=$root/in_progress/README.md
  [ -d "$root/in_progress" ] || return 0
  if ! ls -d "$root"/in_progress/*/ >/dev/null 2>&1; then rm -rf "$root/in_progress"; return 0; fi
  {
    echo "# Unfinished long runs"
    echo
    echo "Each folder holds one unfinished run. A player training keeps its latest resumable checkpoint"
    echo "(weights, target network, optimizer, counters; no replay buffer), its history and its Hydra"
    echo "config (\`results/players/in_progress.sh save <run folder>\`): a fresh clone resumes it with the"
    echo "two commands on its line (restore copies it into players_out/, then the run's own command goes"
    echo "on from the checkpoint, refilling the replay buffer first). A sweep keeps its finished points"
    echo "(\`results/sweep_mspacman/keep.sh save\`). A folder goes once its result ships."
    echo
    for d in "$root"/in_progress/*/; do
      local n; n=$(basename "$d")
      # Another kind of run (a sweep) writes its own line: results/sweep_mspacman/keep.sh.
      if [ -f "$d/resume.txt" ]; then echo "- \`$n\`: $(cat "$d/resume.txt")"; continue; fi
      local c; c=$(ls "$d"checkpoints/*_steps.zip | head -1)
      local cmd; cmd=$(python -c 'import json,sys; print([e for e in map(json.loads, filter(str.strip, open(sys.argv[1]))) if e["event"] == "start"][-1]["command"])' "$d/history.jsonl")
      echo "- \`$n\`: $(steps_of "$c") steps. \`results/players/in_progress.sh restore $n && $cmd\`"
    done
  } > "$out"
}
case "${1:-}" in
  save)
    run=${2:?give the run folder, e.g. players_out/MsPacman-qrdqn}; name=$(basename "$run")
    ckpt=$(latest "$run/checkpoints"); [ -n "$ckpt" ] || { echo "error: no checkpoint in $run/checkpoints" >&2; exit 2; }
    dst=$root/in_progress/$name; tmp=$dst.tmp
    rm -rf "$tmp"; mkdir -p "$tmp/checkpoints" "$tmp/logs/.hydra"
    cp "$ckpt" "$tmp/checkpoints/"
    cp "$run/history.jsonl" "$run/wall_time_s.txt" "$tmp/"
    [ -f "$run/train.log" ] && cp "$run/train.log" "$tmp/"
    cp "$run"/logs/.hydra/*.yaml "$tmp/logs/.hydra/"
    # The folder is replaced whole, so a kill mid-copy never leaves a half-saved run under its name.
    rm -rf "$dst"; mv "$tmp" "$dst"
    echo "saved $(basename "$ckpt") ($(steps_of "$ckpt") steps) to in_progress/$name"
    readme ;;
  restore)
    name=${2:?give the run name, e.g. MsPacman-qrdqn}; src=$root/in_progress/$name; dst=$root/players_out/$name
    [ -d "$src" ] || { echo "error: no in_progress/$name to restore" >&2; exit 2; }
    have=$(latest "$dst/checkpoints"); want=$(latest "$src/checkpoints")
    if [ -n "$have" ] && [ "$(steps_of "$have")" -ge "$(steps_of "$want")" ]; then
      echo "players_out/$name already at $(steps_of "$have") steps: nothing restored"; exit 0
    fi
    mkdir -p "$dst/checkpoints" "$dst/logs/.hydra"
    cp "$want" "$dst/checkpoints/"; cp "$src/history.jsonl" "$src/wall_time_s.txt" "$dst/"
    [ -f "$src/train.log" ] && cp "$src/train.log" "$dst/"
    cp "$src"/logs/.hydra/*.yaml "$dst/logs/.hydra/"
    echo "restored players_out/$name at $(steps_of "$want") steps" ;;
  drop)
    name=${2:?give the run name}; rm -rf "$root/in_progress/$name"; echo "dropped in_progress/$name"
    readme ;;
  readme) readme ;;  # rewrite in_progress/README.md (keep.sh of a sweep calls it)
  *) echo "usage: $0 save <run folder> | restore <run name> | drop <run name> | readme" >&2; exit 2 ;;
esac
exit
}
