#!/usr/bin/env bash
# The safety filter's effect on the tasks (issue 17; core/include/dreamchunk/safety_filter.hpp):
# `dreamchunk eval` with and without --safety-filter on the same seeds, per task and method,
# with the filter's interventions. Prints a markdown table.
#
# Usage: scripts/bench_safety.sh K [--seeds "2 3"] [--tasks "..."] [--methods "dreamchunk naive"]
set -euo pipefail
cd "$(dirname "$0")/.."
K=${1:?usage: scripts/bench_safety.sh K [options]}
shift
seeds="2 3" tasks="so101_pick_insert so101_catch_rolling so101_usb_insert panda_insert_perturbed" methods="dreamchunk naive"
while [ $# -gt 0 ]; do
  case $1 in
    --seeds) seeds=$2; shift 2 ;;
    --tasks) tasks=$2; shift 2 ;;
    --methods) methods=$2; shift 2 ;;
    *) echo "bench_safety: unknown option $1" >&2; exit 2 ;;
  esac
done
host_dir=${DC_HOST_BUILD_DIR:-build/host}
if [ "${DC_BENCH_NO_BUILD:-0}" != 1 ]; then
  scripts/setup.sh > /dev/null
  cmake --preset host > /dev/null
  cmake --build --preset host --target dreamchunk > /dev/null
fi
D=$host_dir/sim_host/dreamchunk
num() { grep -o "\"$1\":[-0-9.e]*" | head -n 1 | cut -d: -f2; }
echo "| task | method | seed | without the filter | with the filter | interventions per command (accel / vel / clamped values) |"
echo "|---|---|---|---|---|---|"
for task in $tasks; do
  for m in $methods; do
    for s in $seeds; do
      off=$($D eval --task "$task" --method "$m" --n 10 --sigma 0.2 --backlash-deg 1 --episodes "$K" --seed "$s" --json 2> /dev/null)
      on=$($D eval --task "$task" --method "$m" --n 10 --sigma 0.2 --backlash-deg 1 --episodes "$K" --seed "$s" --json \
        --safety-filter 2> /dev/null)
      fmt() { printf '%s/%s [%.3f, %.3f]' "$(echo "$1" | num successes)" "$K" "$(echo "$1" | num ci_low)" "$(echo "$1" | num ci_high)"; }
      cmds=$(echo "$on" | num commands)
      acc=$(echo "$on" | num acceleration_limited)
      vel=$(echo "$on" | num velocity_limited)
      clp=$(echo "$on" | num position_clamped)
      echo "| $task | $m | $s | $(fmt "$off") | $(fmt "$on") | $(awk -v a="$acc" -v v="$vel" -v p="$clp" -v c="$cmds" 'BEGIN { if (c > 0) printf "%.2f / %.3f / %.2f", a / c, v / c, p / c; else print "-" }') |"
    done
  done
done
