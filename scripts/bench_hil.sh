#!/usr/bin/env bash
# Hardware in the loop on the bench, as a user runs it (docs/hil.md, docs/deployment.md):
# starts `dreamchunk servo-emu --task T` (the MuJoCo task behind the emulated STS3215 bus),
# `dreamchunk policy-server` (the task's flow policy over openpi's WebSocket protocol and
# the chunk link) and the firmware binary `dreamchunk-so101` against them, runs K episodes
# in lockstep, and prints the success rate with its 95 % interval beside `dreamchunk eval`
# on the same seeds and settings.
#
# Usage: scripts/bench_hil.sh K [options]
#   --source openpi|link|link-pty|onboard   policy source of the firmware (default openpi):
#                    the openpi client, the chunk link over UDP or over a pty (a UART), the
#                    flow policy on the board
#   --task T --n N --seed S --sigma X --backlash-deg B --delay D --horizon H --method M --wm FILE
#   --latency-ms X --latency-per-candidate-ms Y   latency the policy server adds (remote VLA)
#   --simulated-latency   the firmware counts each batch's round trip as simulated time
#                    (dreamchunk-so101 --lockstep --simulated-latency, docs/deployment.md)
#   --safety-filter  the firmware's safety filter on, in the firmware and in eval alike
#   --aarch64        run the aarch64 build of the firmware under qemu-aarch64
#   --wall-clock     real time at 30 Hz instead of lockstep
#   --no-eval        skip the in-process eval
#   --out DIR        where the logs and results go (default build/hil)
set -euo pipefail
cd "$(dirname "$0")/.."
K=${1:?usage: scripts/bench_hil.sh K [options]}
shift
source=openpi task=so101_pick_insert n=10 seed=1 sigma=0.2 backlash=1 delay=1 horizon=30 method=dreamchunk wm=
latency=0 latency_n=0 simulated=() aarch64=0 wall=0 eval=1 out=build/hil safety=()
while [ $# -gt 0 ]; do
  case $1 in
    --source) source=$2; shift 2 ;;
    --task) task=$2; shift 2 ;;
    --n) n=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --sigma) sigma=$2; shift 2 ;;
    --backlash-deg) backlash=$2; shift 2 ;;
    --delay) delay=$2; shift 2 ;;
    --horizon) horizon=$2; shift 2 ;;
    --method) method=$2; shift 2 ;;
    --wm) wm=$2; shift 2 ;;
    --latency-ms) latency=$2; shift 2 ;;
    --latency-per-candidate-ms) latency_n=$2; shift 2 ;;
    --simulated-latency) simulated=(--simulated-latency); shift ;;
    --aarch64) aarch64=1; shift ;;
    --safety-filter) safety=(--safety-filter); shift ;;
    --wall-clock) wall=1; shift ;;
    --no-eval) eval=0; shift ;;
    --out) out=$2; shift 2 ;;
    *) echo "bench_hil: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$wm" ] || wm=models/$task/lewm.dcm
# The builds: the presets' folders (the tests point these at their own build trees).
host_dir=${DC_HOST_BUILD_DIR:-build/host}
a64_dir=${DC_AARCH64_BUILD_DIR:-build/aarch64-linux}

# DC_BENCH_NO_BUILD=1: use the builds as they are (the tests do).
if [ "${DC_BENCH_NO_BUILD:-0}" != 1 ]; then
  scripts/setup.sh > /dev/null
  cmake --preset host > /dev/null
  cmake --build --preset host --target dreamchunk dreamchunk-so101 > /dev/null
  if [ "$aarch64" = 1 ]; then
    cmake --preset aarch64-linux > /dev/null
    cmake --build --preset aarch64-linux --target dreamchunk-so101 > /dev/null
  fi
fi
D=$host_dir/sim_host/dreamchunk
case $($D info "$wm" | head -n 1) in *int8*) int8=--int8 ;; *) int8= ;; esac
fw=("$host_dir/firmware/so101_linux/dreamchunk-so101")
[ "$aarch64" = 1 ] && fw=(qemu-aarch64 -L /usr/aarch64-linux-gnu "$a64_dir/firmware/so101_linux/dreamchunk-so101")
mkdir -p "$out"
tag=${task}_${source}_${method}_n${n}_d${delay}_seed${seed}_k${K}
[ "$aarch64" = 1 ] && tag=${tag}_aarch64
[ ${#safety[@]} -gt 0 ] && tag=${tag}_safety
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done; }
trap cleanup EXIT

# wait_lines FILE N: until FILE has N lines (the tools print where they serve, then serve).
wait_lines() {
  for _ in $(seq 200); do
    [ "$(wc -l < "$1" 2> /dev/null || echo 0)" -ge "$2" ] && return 0
    sleep 0.05
  done
  echo "bench_hil: no address in $1" >&2
  cat "${1%.out}.err" >&2 || true
  exit 1
}

policy=()
if [ "$source" = onboard ]; then
  policy=(--policy "models/$task/policy.dcm")
else
  $D policy-server --task "$task" --port 0 --link-udp 0 --link-pty --quiet --latency-ms "$latency" \
    --latency-per-candidate-ms "$latency_n" --seed "$seed" --stats "$out/$tag.server.json" \
    > "$out/$tag.server.out" 2> "$out/$tag.server.err" &
  pids+=($!)
  server_pid=$!
  wait_lines "$out/$tag.server.out" 3
  case $source in
    openpi) policy=(--policy-server "$(sed -n 's/^openpi //p' "$out/$tag.server.out")") ;;
    link) policy=(--link "udp:$(sed -n 's/^link udp //p' "$out/$tag.server.out")") ;;
    link-pty) policy=(--link "serial:$(sed -n 's/^link pty //p' "$out/$tag.server.out")") ;;
    *) echo "bench_hil: --source openpi | link | link-pty | onboard" >&2; exit 2 ;;
  esac
fi

clock=--lockstep
[ "$wall" = 1 ] && clock=--wall-clock
$D servo-emu --task "$task" --episodes "$K" --seed "$seed" --sigma "$sigma" --backlash-deg "$backlash" $clock \
  --write-calibration "$out/$tag.calibration.json" --results "$out/$tag.hil.json" \
  > "$out/$tag.emu.out" 2> "$out/$tag.emu.err" &
pids+=($!)
emu_pid=$!
wait_lines "$out/$tag.emu.out" 2
pty=$(sed -n 1p "$out/$tag.emu.out")
sensor=$(sed -n 2p "$out/$tag.emu.out")

pacing=(--lockstep "${simulated[@]}")
# A reply's deadline beyond its wire time. In lockstep the emulator owns time, so a long one
# costs nothing while it answers at once, and a loaded machine that deschedules it for a
# while does not turn into "bus lost" (a run with 10 reads in a row past 20 ms did, on a
# machine running four other jobs); in real time the bench keeps a realistic 20 ms.
margin=200000
[ "$wall" = 1 ] && pacing=(--rate-hz 30) && margin=20000
start=$(date +%s.%N)
set +e
"${fw[@]}" --port "$pty" --calibration "$out/$tag.calibration.json" --wm "$wm" "${policy[@]}" \
  --object-sensor "udp:127.0.0.1:$sensor" --method "$method" --candidates "$n" --delay "$delay" --horizon "$horizon" \
  "${pacing[@]}" "${safety[@]}" --ticks 0 --quiet --timeout-margin-us "$margin" > "$out/$tag.firmware.out" 2>&1
fw_rc=$?
set -e
wall_s=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
# A firmware that stopped early (bus lost, a usage error) leaves the emulator waiting for
# episodes that never come: stop it, or the bench would wait forever.
[ "$fw_rc" -ne 0 ] && kill "$emu_pid" 2> /dev/null
wait "$emu_pid" || true
if [ -n "${server_pid:-}" ]; then kill "$server_pid" 2> /dev/null || true; wait "$server_pid" || true; fi
if [ "$fw_rc" -ne 0 ] || [ ! -s "$out/$tag.hil.json" ]; then
  echo "bench_hil: the firmware exited $fw_rc" >&2
  grep -v '^tick' "$out/$tag.firmware.out" | tail -n 20 >&2
  tail -n 5 "$out/$tag.emu.err" >&2
  exit 1
fi

num() { grep -o "\"$1\":[-0-9.e]*" "$2" | head -n 1 | cut -d: -f2; }
field() { grep '^summary' "$out/$tag.firmware.out" | tr ' ' '\n' | sed -n "s/^$1=//p"; }
hil_s=$(num successes "$out/$tag.hil.json")
hil_lo=$(num ci_low "$out/$tag.hil.json")
hil_hi=$(num ci_high "$out/$tag.hil.json")
ticks=$(field ticks)
printf 'bench_hil %s, %s, N=%s s=%s d=%s, sigma %s, backlash %s deg, seed %s, %s episodes, firmware %s%s\n' \
  "$task" "$method" "$n" "$horizon" "$delay" "$sigma" "$backlash" "$seed" "$K" "$source" "$([ "$aarch64" = 1 ] && echo ' (aarch64, qemu)')"
printf '  HIL   success %s/%s = %.3f [%.3f, %.3f]  (%s ticks in %s s = %s ticks/s; batch round trip mean %s us, max %s us; late ticks %s, stale batches %s, lockstep waits %s)\n' \
  "$hil_s" "$K" "$(awk -v s="$hil_s" -v k="$K" 'BEGIN { print s / k }')" "$hil_lo" "$hil_hi" "$ticks" "$wall_s" \
  "$(awk -v t="$ticks" -v w="$wall_s" 'BEGIN { printf "%.0f", t / w }')" "$(field round_trip_us_mean)" \
  "$(field round_trip_us_max)" "$(field late_ticks)" "$(field stale_batches)" "$(field lockstep_waits)"
if [ "$eval" = 1 ]; then
  $D eval --task "$task" --method "$method" --n "$n" --delay "$delay" --horizon "$horizon" --sigma "$sigma" --backlash-deg "$backlash" \
    --wm-file "$wm" $int8 "${safety[@]}" --episodes "$K" --seed "$seed" --json > "$out/$tag.eval.json" 2> /dev/null
  ev_s=$(num successes "$out/$tag.eval.json")
  ev_lo=$(num ci_low "$out/$tag.eval.json")
  ev_hi=$(num ci_high "$out/$tag.eval.json")
  printf '  eval  success %s/%s = %.3f [%.3f, %.3f]  (dreamchunk eval, in process, same seeds)\n' "$ev_s" "$K" \
    "$(awk -v s="$ev_s" -v k="$K" 'BEGIN { print s / k }')" "$ev_lo" "$ev_hi"
  inside=$(awk -v s="$hil_s" -v k="$K" -v lo="$ev_lo" -v hi="$ev_hi" 'BEGIN { r = s / k; print (r >= lo && r <= hi) ? "yes" : "no" }')
  echo "  HIL success rate inside eval's 95 % interval: $inside"
  # Episode for episode: both record (failure, index, seed, steps, success) per episode in
  # the same JSON layout. The bench reproduces eval exactly when the policy source draws the
  # episode's noise (on the board, or a server that reads noise_seed, docs/openpi-protocol.md);
  # otherwise the two are samples of the same distribution.
  episodes() { grep -o '"failure":"[^"]*","index":[0-9]*,"seed":[0-9]*,"steps":[0-9]*,"success":[a-z]*' "$1"; }
  same=$(paste -d '|' <(episodes "$out/$tag.hil.json") <(episodes "$out/$tag.eval.json") | awk -F'|' '$1 == $2' | wc -l)
  echo "  episodes identical to eval's (outcome and length): $same/$K"
fi
echo "  logs and results: $out/$tag.*"
