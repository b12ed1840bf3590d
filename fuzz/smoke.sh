#!/usr/bin/env bash
# The CI fuzz smoke of one target (ctest, fuzz preset): RUNS executions from the seed
# corpus with a fixed seed; new units and crash files go under WORKDIR (the build tree),
# never into the repository's corpus (libFuzzer writes only into its first directory).
# Usage: fuzz/smoke.sh FUZZER CORPUS_DIR WORKDIR RUNS
set -euo pipefail
bin=$1 corpus=$2 work=$3 runs=$4
rm -rf "$work"
mkdir -p "$work/new" "$work/artifacts"
exec "$bin" -runs="$runs" -seed=1 -timeout=30 -print_final_stats=1 \
  -artifact_prefix="$work/artifacts/" "$work/new" "$corpus"
