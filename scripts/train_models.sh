#!/usr/bin/env bash
# Produces the shipped models of a task under models/TASK/ (policy.dcm and the world
# models), from demonstrations collected here: the command behind every file in models/.
# Usage: scripts/train_models.sh TASK [WM...]     (WM: lewm ebjepa rssm; default lewm)
# All shipped: scripts/train_models.sh TASK lewm ebjepa rssm, for each of the four tasks.
# Same machine, same commands, same files (one libtorch thread, one OpenBLAS thread).
set -euo pipefail
cd "$(dirname "$0")/.."
task=${1:?usage: scripts/train_models.sh TASK [lewm|ebjepa|rssm ...]}
shift
wms=("$@")
[ ${#wms[@]} -gt 0 ] || wms=(lewm)
scripts/setup.sh
cmake --preset host > /dev/null
cmake --build --preset host --target dreamchunk
export OPENBLAS_NUM_THREADS=1
bin=build/host/sim_host/dreamchunk
out=models/$task
work=build/train/$task
mkdir -p "$out" "$work"
# Demonstrations: the closed-loop expert exposed to sigma_e = 0.2 with 1 deg backlash, so
# the demonstrations hold recoveries (paper Fig. 4); failed episodes are dropped by the
# policy trainer.
"$bin" collect --task "$task" --episodes 150 --sigma-e 0.2 --backlash-deg 1 --seed 7 --out "$work/demos.bin"
# The policy: 512 wide on the SO-101 tasks, where that measured better than 384; longer
# runs for the USB plug (40,000 steps) and the Panda (80,000), whose flow losses were still
# falling at 15,000 and whose success rose with each longer run (docs/learning.md); the
# Panda 384 wide (512 did not help it at 15,000 steps), within the 20 MB budget of models/.
hidden=512
steps=15000
case $task in
  so101_usb_insert) steps=40000 ;;
  panda_insert_perturbed) hidden=384 steps=80000 ;;
esac
"$bin" train policy --demos "$work/demos.bin" --out "$out/policy.dcm" --steps "$steps" --hidden "$hidden" --seed 1 \
  --csv "$out/policy.loss.csv" --png "$work/policy.loss.png"
# LeWM, the default world model: the 8-step rollout loss (docs/world-models.md: its dreams
# stay closer to the real encodings, and DREAM-Chunk gains from N = 5 to 20 with it). The
# ablations EB-JEPA and RSSM at half width, within the 20 MB budget of models/.
for wm in "${wms[@]}"; do
  case $wm in
    lewm) args=(--steps 1000 --rollout 8) ;;
    ebjepa) args=(--steps 2000 --hidden 128 --embed 64 --latent 64 --action-hidden 64 --action-embed 64 --pred-hidden 128) ;;
    rssm) args=(--steps 2000 --hidden 128 --embed 64 --deter 64 --cats 8 --classes 16 --blocks 4) ;;
    *) echo "unknown world model $wm" >&2; exit 2 ;;
  esac
  "$bin" train wm --kind "$wm" --demos "$work/demos.bin" --out "$out/$wm.dcm" "${args[@]}" --seed 1 \
    --csv "$out/$wm.loss.csv" --png "$work/$wm.loss.png"
done
ls -l "$out"
