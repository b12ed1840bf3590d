#!/usr/bin/env bash
# Quantizes every task's shipped float LeWM (kind 4, docs/quantization.md) with an int16
# latent and activations and int8 weights, the two input layers' int16 and every weight
# GPTQ-rounded (the quantizer's defaults with --weight-bits 8; the variant with int8
# weights that meets the >= 99 % selection agreement): collects calibration
# demonstrations (seed 7, 20 episodes) and held-out ones (seed 101, 10 episodes, never
# used for calibration) and prints the agreement on the held-out set, sampling the
# candidates with the task's own policy. Same commands, same bytes (the quantizer is
# deterministic).
#   so101_pick_insert: models/so101_pick_insert/lewm.int8.dcm (shipped: the Cortex-M7
#                      image, scripts/m7_tick.sh, runs it)
#   the other tasks:   build/quant/TASK/lewm.int8.dcm (not shipped: each model's float
#                      file is already in models/, and the quantizer remakes these in seconds)
# Usage: scripts/quantize_models.sh [TASK...]   (default: all four)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/host/sim_host/dreamchunk
[ -f build/host/build.ninja ] || cmake --preset host > /dev/null
cmake --build --preset host --target dreamchunk -j1 > /dev/null
tasks=("$@")
[ ${#tasks[@]} -gt 0 ] || tasks=(so101_pick_insert so101_catch_rolling so101_usb_insert panda_insert_perturbed)
for task in "${tasks[@]}"; do
  work=build/quant/$task
  mkdir -p "$work"
  out=$work/lewm.int8.dcm
  [ "$task" = so101_pick_insert ] && out=models/$task/lewm.int8.dcm
  # Same demonstration settings as the training data (scripts/train_models.sh): the expert
  # exposed to sigma_e = 0.2 with 1 deg backlash.
  "$bin" collect --task "$task" --episodes 20 --sigma-e 0.2 --backlash-deg 1 --seed 7 --out "$work/calib.bin" > /dev/null 2>&1
  "$bin" collect --task "$task" --episodes 10 --sigma-e 0.2 --backlash-deg 1 --seed 101 --out "$work/heldout.bin" > /dev/null 2>&1
  echo "== $task"
  "$bin" quantize --in "models/$task/lewm.dcm" --calib "$work/calib.bin" --heldout "$work/heldout.bin" \
      --policy "models/$task/policy.dcm" --out "$out" --latent-bits 16 --activation-bits 16 --weight-bits 8
  "$bin" info "$out" | head -2
done
