#!/usr/bin/env bash
# The README's results section: `dreamchunk demo` on every task with shipped models, at
# sigma = 0.2, 1 deg backlash, d = 1, the task's execution horizon, seed 1: naive open
# loop, Random Switch and DREAM-Chunk (LeWM) at N = 5, 10, 20, then DREAM-Chunk with each
# other shipped world model. Writes build/results/TASK[-WM]/{results.json,results.md,
# success_vs_n.png} and build/results/results.md (all tables, claims checked).
# Usage: scripts/results.sh [EPISODES (default 500)] [TASK...]
set -euo pipefail
cd "$(dirname "$0")/.."
episodes=${1:-500}
shift || true
tasks=("$@")
[ ${#tasks[@]} -gt 0 ] || tasks=(so101_usb_insert so101_catch_rolling so101_pick_insert panda_insert_perturbed)
scripts/setup.sh
cmake --preset host > /dev/null
cmake --build --preset host --target dreamchunk
bin=build/host/sim_host/dreamchunk
out=build/results
mkdir -p "$out"
summary=$out/results.md
{
  echo "Produced by \`scripts/results.sh $episodes ${tasks[*]}\` ($episodes episodes per setting, sigma 0.2, 1 deg backlash, d = 1, seed 1)."
  echo
} > "$summary"
for task in "${tasks[@]}"; do
  if [ ! -f "models/$task/policy.dcm" ] || [ ! -f "models/$task/lewm.dcm" ]; then
    echo "results: no shipped policy + LeWM for $task (scripts/train_models.sh $task): skipped" | tee -a "$summary"
    continue
  fi
  start=$(date +%s)
  "$bin" demo --task "$task" --episodes "$episodes" --out "$out/$task"
  cat "$out/$task/results.md" >> "$summary"
  echo >> "$summary"
  for wm in ebjepa rssm; do
    [ -f "models/$task/$wm.dcm" ] || continue
    "$bin" demo --task "$task" --wm "$wm" --no-baselines --episodes "$episodes" --out "$out/$task-$wm"
    cat "$out/$task-$wm/results.md" >> "$summary"
    echo >> "$summary"
  done
  echo "results: $task took $(( $(date +%s) - start )) s"
done
echo "tables: $summary"
