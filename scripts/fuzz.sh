#!/usr/bin/env bash
# Fuzzes every parser of outside bytes with libFuzzer (docs/fuzzing.md): installs what it
# needs (scripts/setup.sh: clang, libclang-rt-14-dev), builds the fuzz preset, then runs
# the targets one after the other, each on a copy of its seed corpus (fuzz/corpus/<target>;
# the repository's corpus is never written), and prints one table row per target.
#
# Usage: scripts/fuzz.sh [SECONDS_PER_TARGET | --runs N] [--max-time S] [--make-corpus] [TARGET...]
#   SECONDS_PER_TARGET  fuzz each target this long (default 60)
#   --runs N            fuzz each target for N executions (the long run: --runs 10000000)
#   --max-time S        with --runs: stop a target after S seconds all the same
#   --make-corpus       rewrite fuzz/corpus with dc_make_corpus first (the project's encoders)
#   TARGET...           only these (feetech_parser model_loader ...); default: all
# Environment: FUZZ_BUILD_DIR (default build/fuzz), FUZZ_WORK (default $FUZZ_BUILD_DIR/run;
# wiped per target), FUZZ_SEED (libFuzzer -seed, default 0 = random).
# Exit status: 1 if any target crashed (crash, leak, timeout or OOM input under
# $FUZZ_WORK/<target>/artifacts), 2 on a usage or build error.
set -euo pipefail
cd "$(dirname "$0")/.."

all_targets=(feetech_parser model_loader lerobot_calibration demo_file openpi_codec chunk_link_frames
             chunk_link_payload slcan_host slcan_device damiao_reply can_log)
seconds=60
runs=""
max_time=""
make_corpus=0
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs=${2:?--runs needs a count}; shift 2 ;;
    --max-time) max_time=${2:?--max-time needs seconds}; shift 2 ;;
    --make-corpus) make_corpus=1; shift ;;
    -h|--help) sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    [0-9]*) seconds=$1; shift ;;
    *) targets+=("$1"); shift ;;
  esac
done
[ ${#targets[@]} -gt 0 ] || targets=("${all_targets[@]}")
for t in "${targets[@]}"; do
  [[ " ${all_targets[*]} " == *" $t "* ]] || { echo "fuzz.sh: unknown target $t (${all_targets[*]})" >&2; exit 2; }
done

scripts/setup.sh
build=${FUZZ_BUILD_DIR:-build/fuzz}
work=${FUZZ_WORK:-$build/run}
echo "=== fuzz: configure and build ($build)"
mkdir -p "$build"
cmake --preset fuzz -B "$build" > "$build/configure.log" 2>&1 || { cat "$build/configure.log"; exit 2; }
cmake --build "$build" --target dc_fuzz || exit 2
if [ "$make_corpus" = 1 ]; then
  "$build/fuzz/dc_make_corpus" fuzz/corpus "$PWD"
fi

mkdir -p "$work"
results="$work/results.md"
# libFuzzer's last status line: "#N DONE cov: C ft: F corp: U/S ... exec/s: E ..."
field() { sed -n "s/.* $1: \([0-9]*\).*/\1/p" | tail -1; }
stat() { sed -n "s/^stat::$1: *\([0-9]*\).*/\1/p" "$2" | tail -1; }
{
  echo "| target | executions | time (s) | exec/s | coverage (cov) | features (ft) | corpus (seeds -> end) | new units | crashes |"
  echo "|---|---|---|---|---|---|---|---|---|"
} > "$results"
crashed=()
for t in "${targets[@]}"; do
  dir="$work/$t"
  rm -rf "$dir"
  mkdir -p "$dir/corpus" "$dir/artifacts"
  cp fuzz/corpus/"$t"/* "$dir/corpus/"
  seeds=$(ls "$dir/corpus" | wc -l)
  limit=(-max_total_time="$seconds")
  if [ -n "$runs" ]; then
    limit=(-runs="$runs")
    [ -z "$max_time" ] || limit+=(-max_total_time="$max_time")
  fi
  echo "=== fuzz $t: ${limit[*]}"
  start=$(date +%s%N)
  set +e
  UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1} "$build/fuzz/fuzz_$t" "${limit[@]}" -seed="${FUZZ_SEED:-0}" \
    -timeout=30 -print_final_stats=1 -artifact_prefix="$dir/artifacts/" "$dir/corpus" > "$dir/log.txt" 2>&1
  rc=$?
  set -e
  elapsed_ns=$(( $(date +%s%N) - start ))
  execs=$(stat number_of_executed_units "$dir/log.txt")
  new=$(stat new_units_added "$dir/log.txt")
  last=$(grep -E '^#[0-9]+' "$dir/log.txt" | tail -1 || true)
  cov=$(echo "$last" | field cov)
  ft=$(echo "$last" | field ft)
  units=$(ls "$dir/corpus" | wc -l)
  arts=$(find "$dir/artifacts" -type f | wc -l)
  crashes=$arts
  [ "$rc" = 0 ] || [ "$crashes" -gt 0 ] || crashes="rc=$rc"
  execs=${execs:-0}
  elapsed=$(( (elapsed_ns + 500000000) / 1000000000 ))
  rate=$(( execs * 1000000000 / (elapsed_ns > 0 ? elapsed_ns : 1) ))
  printf '| %s | %s | %s | %s | %s | %s | %s -> %s | %s | %s |\n' "$t" "$execs" "$elapsed" "$rate" "${cov:-?}" \
    "${ft:-?}" "$seeds" "$units" "${new:-?}" "$crashes" >> "$results"
  if [ "$crashes" != 0 ]; then
    crashed+=("$t")
    echo "=== fuzz $t: CRASH (exit $rc): $(grep -m1 -E 'ERROR|invariant|runtime error' "$dir/log.txt" || true)"
    find "$dir/artifacts" -type f | sed 's/^/    /'
  else
    echo "=== fuzz $t: $execs executions in $elapsed s, cov ${cov:-?}, ${new:-?} new units"
  fi
done

echo
echo "fuzz results ($(date -u +%Y-%m-%d), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)):"
cat "$results"
if [ ${#crashed[@]} -gt 0 ]; then
  echo "fuzz: crashes in ${crashed[*]} (inputs and logs under $work/<target>/)"
  exit 1
fi
echo "fuzz: no crashes in ${#targets[@]} targets"
