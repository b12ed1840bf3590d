#!/usr/bin/env bash
# The README's results section: `dreamchunk demo` on every task with shipped models, at
# sigma = 0.2, 1 deg backlash, d = 1, the task's execution horizon, seed 1: naive open
# loop, Random Switch and DREAM-Chunk (LeWM) at N = 5, 10, 20, then DREAM-Chunk with each
# other shipped world model. Writes build/results/TASK[-WM]/{results.json,results.md,
# success_vs_n.png}, build/results/TASK.md and build/results/results.md (the tables of
# every task run so far, claims checked).
# Usage: scripts/results.sh [EPISODES (default 500)] [TASK...]
#   WM_EPISODES=K: episodes of the other world models' rows (default EPISODES)
set -euo pipefail
cd "$(dirname "$0")/.."
episodes=${1:-500}
shift || true
wm_episodes=${WM_EPISODES:-$episodes}
tasks=("$@")
[ ${#tasks[@]} -gt 0 ] || tasks=(so101_usb_insert so101_catch_rolling so101_pick_insert panda_insert_perturbed)
scripts/setup.sh
cmake --preset host > /dev/null
cmake --build --preset host --target dreamchunk
bin=build/host/sim_host/dreamchunk
out=build/results
mkdir -p "$out"
for task in "${tasks[@]}"; do
  if [ ! -f "models/$task/policy.dcm" ] || [ ! -f "models/$task/lewm.dcm" ]; then
    echo "results: no shipped policy + LeWM for $task (scripts/train_models.sh $task): skipped"
    continue
  fi
  start=$(date +%s)
  md=$out/$task.md
  cmd="scripts/results.sh $episodes $task"
  [ "$wm_episodes" = "$episodes" ] || cmd="WM_EPISODES=$wm_episodes $cmd"
  echo "\`$cmd\`: $episodes episodes per setting ($wm_episodes for the other world models), sigma 0.2, 1 deg backlash, d = 1, seed 1" > "$md.tmp"
  echo >> "$md.tmp"
  "$bin" demo --task "$task" --episodes "$episodes" --out "$out/$task"
  cat "$out/$task/results.md" >> "$md.tmp"
  for wm in ebjepa rssm; do
    [ -f "models/$task/$wm.dcm" ] || continue
    "$bin" demo --task "$task" --wm "$wm" --no-baselines --episodes "$wm_episodes" --out "$out/$task-$wm"
    echo >> "$md.tmp"
    cat "$out/$task-$wm/results.md" >> "$md.tmp"
  done
  mv "$md.tmp" "$md"
  echo "results: $task took $(( $(date +%s) - start )) s"
done
# All tasks' tables so far (a run per task adds to the others'), and one summary table:
# success per setting and the claims (DC 20 beats naive / beats RS 20 / non-decreasing in
# N / nearest-dream distance falls).
all=$out/results.md
summary=$out/summary.md
: > "$all"
{
  echo "| task | naive | RS 5 | RS 10 | RS 20 | DC 5 | DC 10 | DC 20 | DC 20, EB-JEPA | DC 20, RSSM | claims |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
} > "$summary"
for task in so101_usb_insert so101_catch_rolling so101_pick_insert panda_insert_perturbed; do
  [ -f "$out/$task.md" ] || continue
  { cat "$out/$task.md"; echo; } >> "$all"
  awk -v task="$task" -f scripts/results_summary.awk "$out/$task.md" >> "$summary"
done
echo "tables: $all, summary: $summary"
