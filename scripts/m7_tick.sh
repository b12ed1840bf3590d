#!/usr/bin/env bash
# The int8 DREAM-Chunk tick on a Cortex-M7 (mps2-an500 under qemu-system-arm), closed
# over a recorded SO-101 run: collects calibration and held-out demonstrations,
# quantizes the shipped JEPA world model, records 120 ticks (N = 10, chunk 30), builds
# firmware/m7_tick and runs it with `-icount shift=0`. Prints instructions per tick,
# the replay hash against the host's, and the image's flash and RAM.
# Usage: scripts/m7_tick.sh [lewm|ebjepa] [latent bits 8|16] [activation bits 8|16] [weight bits 8|16]
#                           [more dreamchunk quantize options...]
# The defaults, lewm 16 16 8 (int16 input layers and GPTQ rounding by the quantizer's
# defaults), run the shipped models/so101_pick_insert/lewm.int8.dcm itself
# (scripts/quantize_models.sh); other variants are quantized here with the same
# calibration (the all-int8 LeWM: scripts/m7_tick.sh lewm 8 8 8; the int16-weight one:
# scripts/m7_tick.sh lewm 16 16 16).
set -euo pipefail
cd "$(dirname "$0")/.."
wm=${1:-lewm}
latent_bits=${2:-16}
activation_bits=${3:-16}
weight_bits=${4:-8}
shift $(($# < 4 ? $# : 4))
work=$PWD/build/m7_tick
bin=build/host/sim_host/dreamchunk
mkdir -p "$work"

[ -f build/host/build.ninja ] || cmake --preset host > /dev/null
cmake --build build/host --target dreamchunk -j1 > /dev/null
[ -f "$work/calib.bin" ] || "$bin" collect --task so101_pick_insert --episodes 20 --sigma-e 0.2 --backlash-deg 1 \
    --seed 7 --out "$work/calib.bin" > /dev/null
[ -f "$work/heldout.bin" ] || "$bin" collect --task so101_pick_insert --episodes 10 --sigma-e 0.2 --backlash-deg 1 \
    --seed 101 --out "$work/heldout.bin" > /dev/null
model="$work/${wm}_int8.dcm"
if [ "$wm/$latent_bits/$activation_bits/$weight_bits" = lewm/16/16/8 ] && [ $# -eq 0 ] &&
    [ -f models/so101_pick_insert/lewm.int8.dcm ]; then
  model=$PWD/models/so101_pick_insert/lewm.int8.dcm
  "$bin" info "$model" | head -1
else
  "$bin" quantize --in "models/so101_pick_insert/$wm.dcm" --calib "$work/calib.bin" --out "$model" \
      --heldout "$work/heldout.bin" --latent-bits "$latent_bits" --activation-bits "$activation_bits" \
      --weight-bits "$weight_bits" "$@"
fi
"$bin" m7-record --int8 "$model" --demos "$work/heldout.bin" --out "$work/recording.bin" --ticks 120

cmake --preset cortex-m7 -DDC_M7_TICK_MODEL="$model" -DDC_M7_TICK_RECORDING="$work/recording.bin" \
    -DDC_M7_TICK_LATENT_BITS="$latent_bits" > /dev/null
cmake --build build/cortex-m7 --target m7_tick -j1 > /dev/null
elf=build/cortex-m7/firmware/m7_tick.elf
status=0
qemu-system-arm -M mps2-an500 -cpu cortex-m7 -nographic -semihosting-config enable=on,target=native \
    -icount shift=0 -kernel "$elf" || status=$?

# Flash: everything loaded from address 0 (vectors, code, constants with the model, the
# .data load image). RAM: .data + .bss + the main stack the linker script reserves.
arm-none-eabi-size -A "$elf" | awk -v stack=$((64 * 1024)) '
  $1 ~ /^\.(vectors|text|rodata|ARM\.extab|ARM\.exidx|preinit_array|init_array|fini_array|data)$/ { flash += $2 }
  $1 ~ /^\.(data|bss)$/ { ram += $2 }
  END {
    printf "flash: %d B (%.1f KiB; budget 1 MiB)\n", flash, flash / 1024
    printf "RAM: %d B .data + .bss, %d B with the 64 KiB stack reservation (%.1f KiB; budget 256 KiB)\n", ram, ram + stack, (ram + stack) / 1024
  }'
exit $status
