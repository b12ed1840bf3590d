#!/usr/bin/env bash
# The real-time runner's jitter report (issue 17 item 5, docs/realtime.md): dreamchunk-rt-jitter
# paces the SO-101 DREAM-Chunk tick (N = 20) at RATE Hz for TICKS ticks with absolute deadlines
# (clock_nanosleep TIMER_ABSTIME on CLOCK_MONOTONIC), at normal priority and at SCHED_FIFO 80
# with mlockall, each as the machine is and beside a CPU hog on every core (`yes` at normal
# priority). Prints a markdown table of wake-up latency (deadline -> running) and tick duration,
# p50 / p99 / max, with the overruns and the periods they skipped.
#
# Usage: scripts/bench_jitter.sh [TICKS] [RATE]   (default 100000 ticks at 1000 Hz: 100 s per row)
# Environment: DC_HOST_BUILD_DIR (default build/host), DC_BENCH_NO_BUILD=1 to use it as built.
set -euo pipefail
cd "$(dirname "$0")/.."
ticks=${1:-100000}
rate=${2:-1000}
host_dir=${DC_HOST_BUILD_DIR:-build/host}
if [ "${DC_BENCH_NO_BUILD:-0}" != 1 ]; then
  scripts/setup.sh > /dev/null
  cmake --preset host > /dev/null
  cmake --build --preset host --target dreamchunk-rt-jitter > /dev/null
fi
J=$host_dir/firmware/rt_jitter/dreamchunk-rt-jitter
[ -x "$J" ] || { echo "bench_jitter: $J not built" >&2; exit 2; }

hogs=()
stop_hogs() { for p in "${hogs[@]:-}"; do [ -n "$p" ] && kill "$p" 2> /dev/null || true; done; hogs=(); }
trap stop_hogs EXIT
notes=()
field() { grep -o " $1=[0-9.]*" | head -n 1 | cut -d= -f2; }

echo "jitter: $ticks ticks at $rate Hz per row, $(nproc) cores, $(uname -r), load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%Y-%m-%dT%H:%MZ)"
echo
echo "| scheduling | load | wake-up p50 / p99 / max (us) | tick p50 / p99 / max (us) | overruns | missed cycles |"
echo "|---|---|---|---|---|---|"
for load in machine hog; do
  if [ "$load" = hog ]; then
    for _ in $(seq "$(nproc)"); do yes > /dev/null & hogs+=($!); done
  fi
  for sched in normal fifo; do
    args=(--ticks "$ticks" --rate-hz "$rate")
    [ "$sched" = fifo ] && args+=(--priority 80 --lock)
    out=$("$J" "${args[@]}")
    line=$(echo "$out" | grep '^summary')
    label=$sched
    if [ "$sched" = fifo ]; then
      if echo "$line" | grep -q "fifo=yes"; then label="SCHED_FIFO 80 + mlockall"; else label="SCHED_FIFO refused: normal"; fi
      notes+=("$(echo "$out" | grep '^realtime' | sed 's/^/    /')")
    fi
    printf '| %s | %s | %s / %s / %s | %s / %s / %s | %s | %s |\n' "$label" \
      "$([ "$load" = hog ] && echo "+ $(nproc) x yes" || echo "as is")" \
      "$(echo "$line" | field wakeup_us_p50)" "$(echo "$line" | field wakeup_us_p99)" "$(echo "$line" | field wakeup_us_max)" \
      "$(echo "$line" | field tick_us_p50)" "$(echo "$line" | field tick_us_p99)" "$(echo "$line" | field tick_us_max)" \
      "$(echo "$line" | field overruns)" "$(echo "$line" | field missed_cycles)"
  done
  stop_hogs
done
echo
echo "set-up of the SCHED_FIFO rows:"
printf '%s\n' "${notes[@]}" | sort -u
