#!/usr/bin/env bash
# Produces the shipped quantized world model models/so101_pick_insert/lewm.int8.dcm
# (kind 4, docs/quantization.md) from the shipped float LeWM: collects calibration
# demonstrations (seed 7, 20 episodes) and held-out ones (seed 101, 10 episodes, never
# used for calibration), quantizes with int16 latent, activations and weights (the
# variant that meets the >= 99 % selection agreement) and prints the agreement on the
# held-out set. Same commands, same bytes (the quantizer is deterministic).
# Usage: scripts/quantize_models.sh
set -euo pipefail
cd "$(dirname "$0")/.."
task=so101_pick_insert
work=build/quant/$task
bin=build/host/sim_host/dreamchunk
mkdir -p "$work"
[ -f build/host/build.ninja ] || cmake --preset host > /dev/null
cmake --build --preset host --target dreamchunk -j1 > /dev/null
# Same demonstration settings as the training data (scripts/train_models.sh): the expert
# exposed to sigma_e = 0.2 with 1 deg backlash.
"$bin" collect --task "$task" --episodes 20 --sigma-e 0.2 --backlash-deg 1 --seed 7 --out "$work/calib.bin" > /dev/null 2>&1
"$bin" collect --task "$task" --episodes 10 --sigma-e 0.2 --backlash-deg 1 --seed 101 --out "$work/heldout.bin" > /dev/null 2>&1
"$bin" quantize --in "models/$task/lewm.dcm" --calib "$work/calib.bin" --heldout "$work/heldout.bin" \
    --out "models/$task/lewm.int8.dcm" --latent-bits 16 --activation-bits 16 --weight-bits 16
"$bin" info "models/$task/lewm.int8.dcm" | head -2
