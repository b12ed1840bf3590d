#!/usr/bin/env bash
# Benchmarks of the float DREAM-Chunk core (the main job before the demo existed):
#  1. Google Benchmark, host: per-tick (encode + match) and per-cycle (pool build)
#     cost of paper-size JEPA and RSSM world models at N = 1, 5, 10, 20, 30;
#  2. callgrind: instructions per SO-101 control tick (N = 20, chunk 30) on this host,
#     a figure that does not depend on machine load;
#  3. Cortex-M7 (mps2-an500 under qemu): the SO-101 footprint image's flash and
#     static RAM (arm-none-eabi-size) and its own per-object breakdown.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh

cmake --preset host >/dev/null
cmake --build --preset host
cmake --preset cortex-m7 >/dev/null
cmake --build --preset cortex-m7 --target so101_footprint >/dev/null

echo
echo "=== 1. host benchmark (paper-size models, obs 700 -> 512 -> 256, chunk 30)"
build/host/sim_host/dc_bench_core --benchmark_min_time=0.2 "$@"

echo
echo "=== 2. instructions per SO-101 tick on $(uname -m) (valgrind --tool=callgrind)"
out=$(mktemp)
valgrind --tool=callgrind --callgrind-out-file="$out" --toggle-collect=so101_control_tick \
  build/host/firmware/so101_footprint 2>&1 | grep -E "so101_footprint:|refs" | tee "$out.log"
refs=$(grep refs "$out.log" | tr -d ',' | awk '{print $NF}')
echo "instructions per tick: $(( refs / 300 )) (300 ticks, N = 20, chunk 30, latent 256, hidden 128)"
rm -f "$out" "$out.log"

echo
echo "=== 3. Cortex-M7 SO-101 footprint image (N = 20, chunk 30, 6 actions, latent 256)"
image=build/cortex-m7/firmware/so101_footprint.elf
arm-none-eabi-size -A "$image" | grep -E "section|\.text|\.rodata|\.data|\.bss|Total"
arm-none-eabi-size -B "$image" | tail -1 | awk '{printf "flash (text + data): %d B, static RAM (data + bss): %d B\n", $1 + $2, $2 + $3}'
qemu-system-arm -M mps2-an500 -cpu cortex-m7 -nographic -semihosting-config enable=on,target=native -kernel "$image"
