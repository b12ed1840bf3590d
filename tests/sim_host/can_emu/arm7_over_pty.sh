#!/usr/bin/env bash
# dreamchunk-arm7 end to end over can-emu's slcan pty (docs/can-emu.md): the firmware binary,
# the on-board flow policy and the shipped Panda models, in lockstep. The firmware feeds the
# Panda's gravity torque itself (boards/arm7/panda_gravity.hpp): the emulator runs without
# its --gravity-comp aid, as a real Damiao motor would.
#   1. 2 episodes of panda_insert_perturbed: both run (the emulator's results), the firmware
#      saw both (episodes_reset), no board fault, no CAN reply timeout;
#      The firmware records the bus (--record): log2asc accepts the log (when can-utils is
#      installed) and `dreamchunk can-play --fast` replays its frames onto a fresh emulator.
#   2. --fault-silent 3@1:0.3 on the emulator (silent from 1 s for 0.3 s; without a duration
#      it never answers again; its motor then reports communication_lost, a motor_fault): the firmware names silent_joint on joint 3, holds
#      (hold cycles sent), pauses the task, resumes (a recovery, the cycle restarted from the
#      arm's pose) and the episode still runs to its end.
#   3. --fault-bus-off 1:0.05 (a burst shorter than the motors' 100 ms TIMEOUT): the slcan
#      adapter refuses frames; the firmware names bus_error (it polls the adapter's status while
#      holding), holds, resumes, and the episode runs to its end.
# Usage: arm7_over_pty.sh DREAMCHUNK DREAMCHUNK_ARM7 SOURCE_DIR WORK_DIR
set -uo pipefail
D=$1 FW=$2 SRC=$3 OUT=$4
M=$SRC/models/panda_insert_perturbed
mkdir -p "$OUT"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done; }
trap cleanup EXIT
fail() { echo "FAIL: $*"; exit 1; }

# run NAME EPISODES [can-emu args...]: emulator + firmware; logs in $OUT/NAME.*
run() {
  local name=$1 episodes=$2
  shift 2
  "$D" can-emu --task panda_insert_perturbed --episodes "$episodes" --seed 1 --linger-s 5 "$@" \
    --results "$OUT/$name.json" > "$OUT/$name.emu.out" 2> "$OUT/$name.emu.err" &
  local emu=$!
  pids+=($emu)
  for _ in $(seq 200); do
    [ "$(wc -l < "$OUT/$name.emu.out")" -ge 2 ] && break
    sleep 0.05
  done
  [ "$(wc -l < "$OUT/$name.emu.out")" -ge 2 ] || fail "$name: can-emu printed no pty / port: $(cat "$OUT/$name.emu.err")"
  local pty port
  pty=$(sed -n 1p "$OUT/$name.emu.out")
  port=$(sed -n 2p "$OUT/$name.emu.out")
  timeout 240 "$FW" --can "slcan:$pty" --board panda --wm "$M/lewm.dcm" --policy "$M/policy.dcm" \
    --object-sensor "udp:127.0.0.1:$port" --lockstep --ticks 0 --stream-hz 500 --reply-margin-us 60000 --quiet \
    --record "$OUT/$name.fw.log" > "$OUT/$name.fw.out" 2>&1
  local rc=$?
  wait "$emu" || true
  [ "$rc" -eq 0 ] || { tail -n 5 "$OUT/$name.fw.out"; fail "$name: the firmware exited $rc"; }
  [ -s "$OUT/$name.json" ] || fail "$name: no results from can-emu: $(tail -n 3 "$OUT/$name.emu.err")"
}
field() { grep '^summary' "$OUT/$1.fw.out" | tr ' ' '\n' | sed -n "s/^$2=//p"; }
num() { grep -o "\"$2\":[-0-9.e]*" "$OUT/$1.json" | head -n 1 | cut -d: -f2; }

run clean 2
[ "$(num clean episodes)" = 2 ] || fail "clean: $(num clean episodes) episodes ran, expected 2"
[ "$(field clean episodes_reset)" = 2 ] || fail "clean: the firmware saw $(field clean episodes_reset) episodes"
[ "$(field clean board_faults)" = 0 ] || fail "clean: board faults $(field clean board_faults)"
[ "$(field clean fault_events)" = 0 ] || fail "clean: fault events $(field clean fault_events)"
[ "$(field clean can_timeouts)" = 0 ] || fail "clean: CAN reply timeouts $(field clean can_timeouts)"
[ "$(field clean acted)" -gt 20 ] || fail "clean: only $(field clean acted) ticks acted"
[ "$(field clean supervisor_faults)" = 0 ] || fail "clean: supervisor faults $(field clean supervisor_faults)"
[ "$(field clean supervisor_safe_holds)" = 0 ] || fail "clean: supervisor safe holds $(field clean supervisor_safe_holds)"
[ "$(field clean stream_cycles)" -gt 2000 ] || fail "clean: only $(field clean stream_cycles) stream cycles"
echo "clean: $(num clean episodes) episodes, $(num clean successes) successes, $(field clean ticks) ticks," \
  "$(field clean stream_cycles) stream cycles, faults 0"
lines=$(wc -l < "$OUT/clean.fw.log")
[ "$lines" -eq "$(field clean record_lines)" ] || fail "clean: the log has $lines lines, the firmware logged $(field clean record_lines)"
[ "$(field clean record_sent)" -gt 2000 ] || fail "clean: only $(field clean record_sent) frames sent in the log"
[ "$(field clean record_sink_failures)" = 0 ] || fail "clean: record sink failures"
grep -q '^([0-9]*\.[0-9]\{6\}) can0 001#[0-9A-F]\{16\} T$' "$OUT/clean.fw.log" || fail "clean: no MIT command to motor 1 in the log"
grep -q '^([0-9]*\.[0-9]\{6\}) can0 011#[0-9A-F]\{16\} R$' "$OUT/clean.fw.log" || fail "clean: no reply of motor 1 in the log"
if command -v log2asc > /dev/null; then
  log2asc -I "$OUT/clean.fw.log" -O "$OUT/clean.fw.asc" can0 > "$OUT/log2asc.out" 2>&1 || fail "log2asc refused the log"
  ! grep -qi incorrect "$OUT/log2asc.out" || fail "log2asc: $(head -n 3 "$OUT/log2asc.out")"
  [ "$(grep -c ' Tx \| Rx ' "$OUT/clean.fw.asc")" -ge "$lines" ] || fail "log2asc kept fewer frames than the log has"
  echo "clean: log2asc took the firmware's log ($lines frames)"
else
  echo "clean: log2asc not installed (can-utils): the log's format is checked by hal_can_record"
fi
# The firmware's own commands, replayed at top speed onto a fresh emulator (no task).
head -n 2000 "$OUT/clean.fw.log" > "$OUT/replay.log"
"$D" can-emu --linger-s 0 > "$OUT/replay.emu.out" 2> "$OUT/replay.emu.err" &
replay_emu=$!
pids+=($replay_emu)
for _ in $(seq 200); do [ -s "$OUT/replay.emu.out" ] && break; sleep 0.05; done
"$D" can-play "$OUT/replay.log" --slcan "$(sed -n 1p "$OUT/replay.emu.out")" --direction T --fast \
  > "$OUT/replay.out" 2>&1 || fail "can-play: $(tail -n 3 "$OUT/replay.out")"
kill "$replay_emu" 2> /dev/null || true
sent=$(tr ' ' '\n' < "$OUT/replay.out" | sed -n 's/^sent=//p' | head -n 1)
want=$(grep -c ' T$' "$OUT/replay.log")
[ "$sent" = "$want" ] || fail "can-play sent $sent of the log's $want frames: $(cat "$OUT/replay.out")"
echo "replay: can-play sent the log's $sent commands onto can-emu"

run silent 1 --fault-silent 3@1:0.3
grep -q '^fault silent_joint joint=3 ' "$OUT/silent.fw.out" || fail "silent: no silent_joint fault named on joint 3: $(grep -E '^(fault|resumed)' "$OUT/silent.fw.out")"
grep -q '^resumed after ' "$OUT/silent.fw.out" || fail "silent: the stream did not resume"
[ "$(field silent fault_silent_joint)" -ge 1 ] || fail "silent: fault_silent_joint $(field silent fault_silent_joint)"
[ "$(field silent hold_cycles)" -ge 1 ] || fail "silent: no hold cycles"
[ "$(field silent board_recoveries)" -ge 1 ] || fail "silent: no recovery"
[ "$(field silent final_fault)" = none ] || fail "silent: ends in $(field silent final_fault)"
[ "$(num silent episodes)" = 1 ] || fail "silent: the episode did not run to its end"
[ "$(field silent task_resumes)" -ge 1 ] || fail "silent: the task was not restarted after the hold"
grep -q '^supervisor [a-z_]* -> fault cause=joint_timeout tick=' "$OUT/silent.fw.out" || fail "silent: no supervisor fault: $(grep '^supervisor' "$OUT/silent.fw.out")"
grep -q '^supervisor homing -> run cause=none tick=[1-9]' "$OUT/silent.fw.out" || fail "silent: the supervisor did not return to run"
[ "$(field silent supervisor_state)" = run ] || fail "silent: the supervisor ends in $(field silent supervisor_state)"
echo "silent: $(grep -E '^(fault|resumed|supervisor)' "$OUT/silent.fw.out" | tr '\n' ';') hold_cycles=$(field silent hold_cycles)" \
  "recoveries=$(field silent board_recoveries) paused_ticks=$(field silent paused_ticks)"

run busoff 1 --fault-bus-off 1:0.05
grep -q '^fault bus_error ' "$OUT/busoff.fw.out" || fail "busoff: no bus_error named: $(grep -E '^(fault|resumed)' "$OUT/busoff.fw.out")"
grep -q '^resumed after ' "$OUT/busoff.fw.out" || fail "busoff: the stream did not resume"
[ "$(field busoff board_recoveries)" -ge 1 ] || fail "busoff: no recovery"
[ "$(field busoff final_fault)" = none ] || fail "busoff: ends in $(field busoff final_fault)"
[ "$(num busoff episodes)" = 1 ] || fail "busoff: the episode did not run to its end"
grep -q '^supervisor [a-z_]* -> fault cause=bus_off tick=' "$OUT/busoff.fw.out" || fail "busoff: no supervisor fault: $(grep '^supervisor' "$OUT/busoff.fw.out")"
[ "$(field busoff supervisor_state)" = run ] || fail "busoff: the supervisor ends in $(field busoff supervisor_state)"
echo "busoff: $(grep -E '^(fault|resumed)' "$OUT/busoff.fw.out" | tr '\n' ';') status_polls=$(field busoff status_polls)"
echo PASS
