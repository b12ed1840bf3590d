#!/usr/bin/env bash
# Produces the shipped models of a task under models/TASK/ (policy.dcm and the world
# models), from demonstrations collected here: the command behind every file in models/.
# Usage: scripts/train_models.sh TASK [WM...]     (WM: lewm ebjepa rssm; default lewm)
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
"$bin" train policy --demos "$work/demos.bin" --out "$out/policy.dcm" --steps 15000 --hidden 512 --seed 1 \
  --csv "$out/policy.loss.csv" --png "$work/policy.loss.png"
for wm in "${wms[@]}"; do
  "$bin" train wm --kind "$wm" --demos "$work/demos.bin" --out "$out/$wm.dcm" --steps 2000 --seed 1 \
    --csv "$out/$wm.loss.csv" --png "$work/$wm.loss.png"
done
ls -l "$out"
