#!/usr/bin/env bash
# The SO-101 firmware (dreamchunk-so101) runs DREAM-Chunk closed loop over the real
# serial driver against `dreamchunk servo-emu` on a pty: clean, with dropped and
# corrupted replies, with an overload, a vanished servo, a duplicate id, and the bus
# cycle measurement. Checks closed-loop motion, retries and named faults, the supervisor's
# transitions (docs/supervisor.md: a fault-free run stays in run; the overload and the
# vanished servo are its faults, and the firmware exits after --fault-exit-s in them), and
# that the emulator never received a goal outside the calibrated range.
# Usage: so101_over_pty.sh path/to/dreamchunk path/to/dreamchunk-so101 calibration.json
set -euo pipefail
emu_bin=$1
fw_bin=$2
cal=$3
tmp=$(mktemp -d)
emu_pid=
cleanup() {
  [ -n "$emu_pid" ] && kill "$emu_pid" 2> /dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT

fail() {
  echo "FAIL: $*"
  echo "--- firmware output (last lines)"
  grep -v '^tick' "$tmp/fw.out" | tail -20 || true
  exit 1
}

# start_emu NAME [emulator options...]: the pty path is the first line on stdout.
start_emu() {
  local name=$1
  shift
  : > "$tmp/$name.pty"
  "$emu_bin" servo-emu --servos 6 --baud 1000000 --calibration "$cal" --stats "$tmp/$name.json" "$@" \
    > "$tmp/$name.pty" 2> "$tmp/$name.err" &
  emu_pid=$!
  for _ in $(seq 100); do
    [ -s "$tmp/$name.pty" ] && break
    sleep 0.05
  done
  pty=$(head -n 1 "$tmp/$name.pty")
  [ -e "$pty" ] || fail "$name: no pty path from the emulator"
}

stop_emu() {
  kill "$emu_pid"
  wait "$emu_pid" || true
  emu_pid=
}

# run NAME "emulator options" firmware options...: sets $rc, output in $tmp/fw.out
run() {
  local name=$1 emu_opts=$2
  shift 2
  # shellcheck disable=SC2086
  start_emu "$name" $emu_opts
  set +e
  "$fw_bin" --port "$pty" --calibration "$cal" --stand-in "$@" > "$tmp/fw.out" 2>&1
  rc=$?
  set -e
  stop_emu
  cp "$tmp/fw.out" "$tmp/$name.out"
  summary=$(grep '^summary' "$tmp/fw.out" || true)
}

field() { echo "$summary" | tr ' ' '\n' | sed -n "s/^$1=//p"; }
# The emulator's --stats JSON without jq: a top-level counter (the per-servo array cut
# out first), and one field of every servo, smallest or largest.
emu_stat() { sed 's/"servos":\[[^]]*\]//' "$tmp/$2.json" | grep -o "\"$1\":[0-9]*" | head -n 1 | cut -d: -f2; }
servo_min() { grep -o "\"$1\":[0-9]*" "$tmp/$2.json" | cut -d: -f2 | sort -n | head -n 1; }
servo_max() { grep -o "\"$1\":[0-9]*" "$tmp/$2.json" | cut -d: -f2 | sort -n | tail -n 1; }
gt() { awk -v a="$1" -v b="$2" 'BEGIN { exit !(a > b) }'; }

"$emu_bin" servo-emu --help > /dev/null

# 1. Clean: closed-loop motion, no failures, every goal inside the calibrated range.
# A wide margin: on a loaded CI machine a 3 ms stall of either process is not rare.
run clean "" --ticks 300 --rate-hz 100 --quiet --timeout-margin-us 10000
[ "$rc" -eq 0 ] || fail "clean: exit $rc"
gt "$(field motion_rad)" 0.2 || fail "clean: no closed-loop motion ($(field motion_rad) rad)"
[ "$(field failed)" -eq 0 ] || fail "clean: failed transactions"
gt "$(field acted)" 290 || fail "clean: the loop acted on $(field acted) ticks"
[ "$(emu_stat out_of_calibration_goals clean)" -eq 0 ] || fail "clean: goals outside the calibrated range"
[ "$(emu_stat out_of_limit_goals clean)" -eq 0 ] || fail "clean: goals outside the angle limits"
[ "$(servo_min goals_written clean)" -ge 290 ] || fail "clean: goals were not written every tick"
[ "$(field supervisor_faults)" -eq 0 ] || fail "clean: supervisor faults $(field supervisor_faults)"
[ "$(field supervisor_state)" = run ] || fail "clean: the supervisor ends in $(field supervisor_state)"
grep -q '^supervisor homing -> run cause=none tick=0$' "$tmp/fw.out" || fail "clean: the supervisor did not start in run"
echo "clean:   motion $(field motion_rad) rad, clamped $(field clamped_commands), bus median $(field bus_us_median) us, retries $(field retries)"

# 2. Dropped and corrupted replies: retried, named, counted; still closed loop, still in range.
run faulty "--fault-drop 0.05 --fault-corrupt 0.05 --seed 7" --ticks 300 --rate-hz 100 --quiet
[ "$rc" -eq 0 ] || fail "faulty: exit $rc"
gt "$(field retries)" 10 || fail "faulty: no retries"
gt "$(field timeouts)" 0 || fail "faulty: no timeouts named"
gt "$(field bad_checksums)" 0 || fail "faulty: no bad checksums named"
gt "$(field motion_rad)" 0.2 || fail "faulty: no closed-loop motion"
gt "$(emu_stat dropped_replies faulty)" 0 || fail "faulty: the emulator dropped nothing"
gt "$(emu_stat corrupted_replies faulty)" 0 || fail "faulty: the emulator corrupted nothing"
[ "$(emu_stat out_of_calibration_goals faulty)" -eq 0 ] || fail "faulty: goals outside the calibrated range"
echo "faulty:  retries $(field retries), timeouts $(field timeouts), bad_checksums $(field bad_checksums), failed $(field failed), motion $(field motion_rad) rad"

# 3. Overload: the latched error bit is named, the supervisor's fault turns the torque off
# in that tick, and the firmware stops after --fault-exit-s (default 1 s = 100 ticks; exit 3).
run overload "--fault-overload 3@0.5" --ticks 300 --rate-hz 100 --quiet
[ "$rc" -eq 3 ] || fail "overload: exit $rc, expected 3"
grep -q 'device_fault servo=3 error=0x20 faults=overload' "$tmp/fw.out" || fail "overload: fault not named"
grep -q '^supervisor [a-z_]* -> fault cause=device_error tick=' "$tmp/fw.out" || fail "overload: no supervisor fault"
grep -q '^supervisor torque_off cause=device_error' "$tmp/fw.out" || fail "overload: the torque stayed on"
grep -q '^device_fault after 100 ticks in fault: cause=device_error' "$tmp/fw.out" || fail "overload: no exit after the fault time"
[ "$(field supervisor_device_error)" -eq 1 ] || fail "overload: supervisor_device_error $(field supervisor_device_error)"
[ "$(emu_stat out_of_calibration_goals overload)" -eq 0 ] || fail "overload: goals outside the calibrated range"
echo "overload: $(grep device_fault "$tmp/fw.out")"

# 4. A servo vanishes: 1/3 s without it is the supervisor's joint_timeout fault (the missing
# servo is named), then bus lost after --fault-exit-s (exit 4).
run vanish "--fault-vanish 4@0.5" --ticks 300 --rate-hz 100 --quiet
[ "$rc" -eq 4 ] || fail "vanish: exit $rc, expected 4"
grep -q 'diagnose servo=4 joint=wrist_flex status=timeout' "$tmp/fw.out" || fail "vanish: servo not named"
grep -q '^supervisor [a-z_]* -> fault cause=joint_timeout tick=' "$tmp/fw.out" || fail "vanish: no supervisor fault"
grep -q '^bus_lost after 100 ticks in fault: cause=joint_timeout' "$tmp/fw.out" || fail "vanish: no exit after the fault time"
echo "vanish:  $(grep diagnose "$tmp/fw.out")"

# 5. Duplicate id: replies collide, named as corrupt replies of that id; no motion starts.
run duplicate "--fault-duplicate-id 2" --ticks 300 --rate-hz 100 --quiet
[ "$rc" -eq 4 ] || fail "duplicate: exit $rc, expected 4"
grep -q 'diagnose servo=2 joint=shoulder_lift status=bad_checksum' "$tmp/fw.out" || fail "duplicate: not named"
[ "$(servo_max goals_written duplicate)" -le 1 ] || fail "duplicate: the loop ran"
echo "duplicate: $(grep diagnose "$tmp/fw.out")"

# 6. Bus cycle measurement at 1 Mbps: at least the 88 bytes, never faster than the wire.
run measure "" --measure 500
[ "$rc" -eq 0 ] || fail "measure: exit $rc"
line=$(grep '^measure' "$tmp/fw.out")
summary=$line
bytes=$(field bytes_per_cycle)
gt "$bytes" 87.99 || fail "measure: $bytes bytes per cycle"
gt "$(field cycle_us_median)" 850 || fail "measure: a cycle faster than the wire"
echo "measure: $line"
