#!/usr/bin/env bash
# Hardware in the loop end to end through the network path, as scripts/bench_hil.sh runs
# it: the firmware binary, `servo-emu --task` and `policy-server`, a few lockstep episodes
# over the openpi WebSocket protocol and over the chunk link (UDP and a pty), and the firmware's
# refusal of a server that wants another api key. Checks what the logs say, not only that
# they ran: every episode reached an end, batches were submitted, no lockstep wait timed
# out, the emulator saw no goal outside the calibrated range.
# Usage: hil_bench.sh REPO HOST_BUILD_DIR OUT_DIR
set -euo pipefail
repo=$1
export DC_HOST_BUILD_DIR=$2
out=$3
export DC_BENCH_NO_BUILD=1
mkdir -p "$out"
cd "$repo"
fail() { echo "FAIL: $*"; exit 1; }
fw=$DC_HOST_BUILD_DIR/firmware/so101_linux/dreamchunk-so101
D=$DC_HOST_BUILD_DIR/sim_host/dreamchunk

"$fw" --help > "$out/help.txt" || fail "--help exits non-zero"
grep -q -- '--policy-server URL' "$out/help.txt" || fail "--help does not document --policy-server"
grep -q 'lerobot/calibration' "$out/help.txt" || fail "--help does not show LeRobot's calibration file"
set +e
"$fw" --port /dev/null --calibration x.json > /dev/null 2>&1
rc=$?
set -e
[ "$rc" -eq 1 ] || fail "no policy source should be a usage error (exit 1), got $rc"

check_run() {  # SOURCE EPISODES
  local source=$1 k=$2 tag
  tag=so101_pick_insert_${source}_dreamchunk_n5_d1_seed11_k${k}
  scripts/bench_hil.sh "$k" --source "$source" --n 5 --seed 11 --out "$out" $3 | tee "$out/$source.txt"
  grep -q '^  HIL   success' "$out/$source.txt" || fail "$source: no HIL line"
  local summary
  summary=$(grep '^summary' "$out/$tag.firmware.out")
  field() { echo "$summary" | tr ' ' '\n' | sed -n "s/^$1=//p"; }
  [ "$(field episodes_reset)" -eq "$k" ] || fail "$source: $(field episodes_reset) episode starts, expected $k"
  [ "$(field submitted)" -ge "$k" ] || fail "$source: only $(field submitted) batches submitted"
  [ "$(field lockstep_timeouts)" -eq 0 ] || fail "$source: lockstep waits timed out"
  [ "$(field rejected_batches)" -eq 0 ] || fail "$source: batches rejected"
  grep -q "\"episodes\":$k" "$out/$tag.hil.json" || fail "$source: the emulator did not finish $k episodes"
  grep -q '"out_of_calibration_goals":0' "$out/$tag.emu.err" || fail "$source: a goal outside the calibrated range"
}
check_run openpi 3 ""
# The policy server draws each episode's noise from the seed the firmware sends, as eval
# seeds its policy: the network path reproduces eval's episodes exactly.
grep -q "episodes identical to eval's (outcome and length): 3/3" "$out/openpi.txt" ||
  fail "openpi: the bench's episodes differ from eval's: $(grep identical "$out/openpi.txt")"
check_run link 2 --no-eval
check_run link-pty 2 --no-eval

# A server that wants a key refuses a firmware without one: a named error, exit 6.
"$D" policy-server --task so101_pick_insert --port 0 --api-key s3cret --quiet > "$out/keyed.out" 2> "$out/keyed.err" &
server=$!
trap 'kill $server 2> /dev/null || true' EXIT
for _ in $(seq 100); do [ -s "$out/keyed.out" ] && break; sleep 0.05; done
url=$(sed -n 's/^openpi //p' "$out/keyed.out")
set +e
"$fw" --port /dev/null --calibration "$repo/tests/data/so101_lerobot_calibration.json" \
  --wm "$repo/models/so101_pick_insert/lewm.dcm" --policy-server "$url" > "$out/keyed.fw" 2>&1
rc=$?
set -e
[ "$rc" -eq 6 ] || fail "a refused api key should exit 6, got $rc: $(cat "$out/keyed.fw")"
grep -q 'auth_failed' "$out/keyed.fw" || fail "the refusal is not named auth_failed: $(cat "$out/keyed.fw")"
echo "hil_bench: passed"
