#!/usr/bin/env bash
# Float vs int8 world model (issue 5), figures only (never fails on speed):
#  1. Google Benchmark, host: encode, predict and match of the shipped SO-101 LeWM at
#     N = 1, 5, 10, 20, 30, float core vs int8 core, in one run, with the MAC rate of each
#     predict row and this core's measured MAC peak (peak_vpdpbusd: int8, peak_vpdpwssd:
#     16-bit pairs);
#  2. callgrind: instructions per int8 SO-101 tick (N = 10, chunk 30, d = 1) on this host,
#     and the MACs per tick;
#  3. libtorch on the same model (when the host build has libtorch);
#  4. the Cortex-M7 figures: scripts/m7_tick.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -f build/host/build.ninja ] || cmake --preset host > /dev/null
cmake --build build/host --target dc_bench_int8 -j1 > /dev/null
bin=build/host/sim_host/dc_bench_int8

echo "=== 1. host benchmark, float vs int8 (shipped LeWM: obs 13, hidden 256, latent 128)"
"$bin" --benchmark_min_time=0.2 "$@"

echo
echo "=== 2. instructions per int8 SO-101 tick on $(uname -m) (valgrind --tool=callgrind)"
# valgrind does not emulate AVX-512: the CPU it reports has AVX2 at most, so these counts
# are of the AVX2 twins whatever the host runs natively.
for mode in --tick-callgrind-float --tick-callgrind --tick-callgrind-shipped --tick-callgrind-wide; do
  out=$(mktemp)
  valgrind --tool=callgrind --callgrind-out-file="$out" --toggle-collect=int8_control_tick "$bin" $mode 2>&1 |
    grep -E "MACs|refs" | tee "$out.log"
  refs=$(grep refs "$out.log" | tr -d ',' | awk '{print $NF}')
  echo "instructions per tick: $(( refs / 300 )) (300 ticks, N = 10, chunk 30, d = 1)"
  callgrind_annotate "$out" 2>/dev/null | grep -E '^ *[0-9,]+ +\([ 0-9.]+%\) ' | sed -n '2,5p' | cut -c1-120
  rm -f "$out" "$out.log"
done

echo
echo "=== 3. libtorch, the same model"
if cmake --build build/host --target dc_bench_torch -j1 > /dev/null 2>&1; then
  build/host/sim_host/dc_bench_torch
else
  echo "(no libtorch in this build)"
fi
