#!/usr/bin/env bash
# The main job: installs what it needs, builds the host tools, and runs `dreamchunk demo`:
# the SO-101 insertion task (so101_pick_insert) with 1 deg of servo backlash and
# executed-action noise sigma = 0.2, through the firmware tick, for naive open loop,
# Random Switch and DREAM-Chunk at N = 5, 10, 20, with the shipped models under models/.
# Prints the table and the path of a PNG (success vs N with 95 % intervals).
# Extra arguments go to `dreamchunk demo` (e.g. --episodes 500). Core benchmarks:
# scripts/bench.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cmake --preset host > /dev/null
cmake --build --preset host --target dreamchunk
build/host/sim_host/dreamchunk demo --out build/demo "$@"
