#!/usr/bin/env bash
# The 7-joint CAN arm on the bench (docs/can-emu.md, docs/deployment.md): starts
# `dreamchunk can-emu --task panda_insert_perturbed` (the simulated Panda behind emulated
# Damiao motors on an slcan pty), the policy source (`dreamchunk policy-server` over openpi's
# WebSocket protocol, or the flow policy on the board) and the firmware binary
# `dreamchunk-arm7` against them, runs K episodes in lockstep, and prints the success rate
# beside `dreamchunk eval` on the same seeds and DREAM-Chunk settings.
#
# The two differ by the drive: over CAN the joints follow the firmware's 500 Hz MIT
# commands (kp / kd, the host's damping and the Panda's gravity torque through tau_ff),
# in eval they follow the simulated Panda's own controller. Both are reported, not compared.
#
# Usage: scripts/bench_can.sh K [options]
#   --source onboard|openpi   policy source of the firmware (default onboard)
#   --n N --seed S --delay D --horizon H --method M --wm FILE
#   --fault ARGS     extra can-emu arguments (e.g. "--fault-silent 3@1:0.3")
#   --gravity firmware|emulator   who compensates gravity (default firmware: the board's Panda
#                    model in tau_ff; emulator: dreamchunk-arm7 --no-gravity and the emulator's
#                    --gravity-comp aid, gravity + Coriolis inside the motors, the old bench)
#   --no-eval        skip the in-process eval
#   --out DIR        where the logs and results go (default build/can-bench)
set -euo pipefail
cd "$(dirname "$0")/.."
K=${1:?usage: scripts/bench_can.sh K [options]}
shift
task=panda_insert_perturbed
source=onboard n=10 seed=1 delay=1 horizon=10 method=dreamchunk wm= fault= eval=1 out=build/can-bench gravity=firmware
while [ $# -gt 0 ]; do
  case $1 in
    --source) source=$2; shift 2 ;;
    --n) n=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --delay) delay=$2; shift 2 ;;
    --horizon) horizon=$2; shift 2 ;;
    --method) method=$2; shift 2 ;;
    --wm) wm=$2; shift 2 ;;
    --fault) fault=$2; shift 2 ;;
    --gravity) gravity=$2; shift 2 ;;
    --no-eval) eval=0; shift ;;
    --out) out=$2; shift 2 ;;
    *) echo "bench_can: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$wm" ] || wm=models/$task/lewm.dcm
case $gravity in
  firmware) emu_gravity=() fw_gravity=() ;;
  emulator) emu_gravity=(--gravity-comp) fw_gravity=(--no-gravity) ;;
  *) echo "bench_can: --gravity firmware | emulator" >&2; exit 2 ;;
esac
host_dir=${DC_HOST_BUILD_DIR:-build/host}
# DC_BENCH_NO_BUILD=1: use the build as it is (the tests do).
if [ "${DC_BENCH_NO_BUILD:-0}" != 1 ]; then
  scripts/setup.sh > /dev/null
  cmake --preset host > /dev/null
  cmake --build --preset host --target dreamchunk dreamchunk-arm7 > /dev/null
fi
D=$host_dir/sim_host/dreamchunk
FW=$host_dir/firmware/arm7_linux/dreamchunk-arm7
case $($D info "$wm" | head -n 1) in *int8*) int8=--int8 ;; *) int8= ;; esac
mkdir -p "$out"
tag=${task}_${source}_${method}_n${n}_d${delay}_seed${seed}_k${K}_grav-${gravity}
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done; }
trap cleanup EXIT

wait_lines() {
  for _ in $(seq 200); do
    [ "$(wc -l < "$1" 2> /dev/null || echo 0)" -ge "$2" ] && return 0
    sleep 0.05
  done
  echo "bench_can: no address in $1" >&2
  cat "${1%.out}.err" >&2 || true
  exit 1
}

policy=()
case $source in
  onboard) policy=(--policy "models/$task/policy.dcm") ;;
  openpi)
    $D policy-server --task "$task" --port 0 --quiet --seed "$seed" > "$out/$tag.server.out" 2> "$out/$tag.server.err" &
    pids+=($!)
    server_pid=$!
    wait_lines "$out/$tag.server.out" 1
    policy=(--policy-server "$(sed -n 's/^openpi //p' "$out/$tag.server.out")") ;;
  *) echo "bench_can: --source onboard | openpi" >&2; exit 2 ;;
esac

# Gravity: the board feeds the Panda's model in tau_ff (--gravity emulator: the emulator's
# --gravity-comp aid instead, docs/can-emu.md).
# shellcheck disable=SC2086
$D can-emu --task "$task" --episodes "$K" --seed "$seed" "${emu_gravity[@]}" --cycle-us 2000 $fault \
  --results "$out/$tag.can.json" > "$out/$tag.emu.out" 2> "$out/$tag.emu.err" &
pids+=($!)
emu_pid=$!
wait_lines "$out/$tag.emu.out" 2
pty=$(sed -n 1p "$out/$tag.emu.out")
sensor=$(sed -n 2p "$out/$tag.emu.out")

start=$(date +%s.%N)
set +e
# 500 Hz streaming (the emulator's 2 ms cycle; it does not pace the wire, docs/can-emu.md).
"$FW" --can "slcan:$pty" --board panda --wm "$wm" "${policy[@]}" --object-sensor "udp:127.0.0.1:$sensor" \
  --method "$method" --candidates "$n" --delay "$delay" --horizon "$horizon" --chunk "$horizon" --seed "$seed" \
  --lockstep --ticks 0 --stream-hz 500 --reply-margin-us 60000 "${fw_gravity[@]}" --quiet > "$out/$tag.firmware.out" 2>&1
fw_rc=$?
set -e
wall_s=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
wait "$emu_pid" || true
if [ -n "${server_pid:-}" ]; then kill "$server_pid" 2> /dev/null || true; wait "$server_pid" || true; fi
if [ "$fw_rc" -ne 0 ] || [ ! -s "$out/$tag.can.json" ]; then
  echo "bench_can: the firmware exited $fw_rc" >&2
  tail -n 20 "$out/$tag.firmware.out" >&2
  tail -n 5 "$out/$tag.emu.err" >&2
  exit 1
fi

num() { grep -o "\"$1\":[-0-9.e]*" "$2" | head -n 1 | cut -d: -f2; }
field() { grep '^summary' "$out/$tag.firmware.out" | tr ' ' '\n' | sed -n "s/^$1=//p"; }
can_s=$(num successes "$out/$tag.can.json")
printf 'bench_can %s, %s, N=%s s=%s d=%s, seed %s, %s episodes, firmware dreamchunk-arm7 (%s) over slcan, gravity: %s\n' \
  "$task" "$method" "$n" "$horizon" "$delay" "$seed" "$K" "$source" "$gravity"
printf '  CAN   success %s/%s = %.3f [%s, %s]  (%s ticks in %s s; faults %s, recoveries %s, CAN timeouts %s; tick CAN time median %s us)\n' \
  "$can_s" "$K" "$(awk -v s="$can_s" -v k="$K" 'BEGIN { print s / k }')" "$(num ci_low "$out/$tag.can.json")" \
  "$(num ci_high "$out/$tag.can.json")" "$(field ticks)" "$wall_s" "$(field board_faults)" "$(field board_recoveries)" \
  "$(field can_timeouts)" "$(field tick_can_us_median)"
grep -o '"failures":{[^}]*}' "$out/$tag.can.json" | sed 's/^/  CAN   /'
if [ "$eval" = 1 ]; then
  $D eval --task "$task" --method "$method" --n "$n" --delay "$delay" --horizon "$horizon" --wm-file "$wm" $int8 \
    --episodes "$K" --seed "$seed" --json > "$out/$tag.eval.json" 2> /dev/null
  ev_s=$(num successes "$out/$tag.eval.json")
  printf '  eval  success %s/%s = %.3f [%s, %s]  (dreamchunk eval: the simulated Panda controller, not the MIT drive)\n' \
    "$ev_s" "$K" "$(awk -v s="$ev_s" -v k="$K" 'BEGIN { print s / k }')" "$(num ci_low "$out/$tag.eval.json")" \
    "$(num ci_high "$out/$tag.eval.json")"
fi
echo "  logs and results: $out/$tag.*"
