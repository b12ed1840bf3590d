#!/usr/bin/env bash
# Bus cycle figures of the SO-101 over the Feetech driver: bytes per read + write cycle of
# 6 servos and the cycle time against `dreamchunk servo-emu` paced at the given baud
# (median, p99, ratio to the 88-byte wire time). Needs a host build (cmake --preset host).
# Usage: [REALTIME=1] scripts/bus_cycle.sh [cycles] [baud] [extra servo-emu options...]
# REALTIME=1 runs both processes at SCHED_FIFO priority 50 (--realtime), as a board would.
set -euo pipefail
cd "$(dirname "$0")/.."
cycles=${1:-5000}
baud=${2:-1000000}
shift $(( $# > 2 ? 2 : $# ))
build=build/host
cal=tests/data/so101_lerobot_calibration.json
out=$(mktemp)
rt=()
[ "${REALTIME:-0}" = 1 ] && rt=(--realtime)
"$build/sim_host/dreamchunk" servo-emu --servos 6 --baud "$baud" --calibration "$cal" ${rt[@]+"${rt[@]}"} "$@" \
  > "$out" 2> /dev/null &
emu=$!
trap 'kill $emu 2> /dev/null || true; rm -f "$out"' EXIT
for _ in $(seq 100); do [ -s "$out" ] && break; sleep 0.05; done
"$build/firmware/so101_linux/dreamchunk-so101" --port "$(head -n 1 "$out")" --baud "$baud" --calibration "$cal" \
  --measure "$cycles" ${rt[@]+"${rt[@]}"} | grep -E '^(measure|bus|realtime)'
