#!/usr/bin/env bash
# The test command: installs what it needs, then configures, builds and runs the
# tests of every workflow preset (host, host-asan, aarch64-linux, cortex-m7), then the
# fuzz smoke (the fuzz preset: every libFuzzer target for 50000 runs on its seed corpus;
# the long runs are scripts/fuzz.sh, docs/fuzzing.md).
# Usage: scripts/test.sh [preset...]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh

presets=("$@")
[ ${#presets[@]} -gt 0 ] || presets=(host host-asan aarch64-linux cortex-m7 fuzz)

failed=()
for preset in "${presets[@]}"; do
  echo "=== workflow ${preset}"
  start=$(date +%s)
  if cmake --workflow --preset "$preset"; then
    echo "=== workflow ${preset}: passed in $(( $(date +%s) - start )) s"
  else
    echo "=== workflow ${preset}: FAILED"
    failed+=("$preset")
  fi
done

if [ ${#failed[@]} -gt 0 ]; then
  echo "workflows failed: ${failed[*]}"
  exit 1
fi
echo "all ${#presets[@]} workflows passed: ${presets[*]}"
