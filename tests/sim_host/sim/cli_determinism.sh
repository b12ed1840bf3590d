#!/usr/bin/env bash
# Usage: cli_determinism.sh path/to/dreamchunk
set -euo pipefail
bin=$1
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for sub in sim collect tasks eval demo info servo-emu; do "$bin" "$sub" --help > /dev/null; done
# Every task: same seed, same JSON, whatever the thread count.
for task in $("$bin" tasks | awk '{print $1}'); do
  "$bin" sim --task "$task" --episodes 2 --seed 5 --sigma 0.2 --backlash-deg 1 --jobs 2 --json > "$tmp/t2.json" 2> /dev/null
  "$bin" sim --task "$task" --episodes 2 --seed 5 --sigma 0.2 --backlash-deg 1 --jobs 1 --json > "$tmp/t1.json" 2> /dev/null
  cmp "$tmp/t1.json" "$tmp/t2.json"
done
"$bin" tasks | grep -q so101_pick_insert
"$bin" tasks | grep -q panda_insert_perturbed
args=(sim --task so101_pick_insert --episodes 6 --seed 7 --sigma 0.2 --backlash-deg 1 --json)
"$bin" "${args[@]}" --jobs 2 > "$tmp/a.json" 2> /dev/null
"$bin" "${args[@]}" --jobs 1 > "$tmp/b.json" 2> /dev/null
cmp "$tmp/a.json" "$tmp/b.json"
panda=(sim --task panda_insert_perturbed --episodes 4 --seed 7 --sigma 0.2 --json)
"$bin" "${panda[@]}" --jobs 2 > "$tmp/pa.json" 2> /dev/null
"$bin" "${panda[@]}" --jobs 1 > "$tmp/pb.json" 2> /dev/null
cmp "$tmp/pa.json" "$tmp/pb.json"
grep -q '"success_rate"' "$tmp/a.json"
grep -q '"policy":"expert"' "$tmp/a.json"
"$bin" sim --task so101_pick_insert --episodes 2 --seed 3 --policy expert-open-loop --horizon 30 --json > "$tmp/o.json" 2> /dev/null
grep -q '"policy":"expert-open-loop"' "$tmp/o.json"
"$bin" collect --task so101_pick_insert --episodes 2 --seed 3 --out "$tmp/demos.bin" --json > "$tmp/c.json" 2> /dev/null
head -c 18 "$tmp/demos.bin" | grep -q "DREAMCHUNK-DEMOS 1"
if "$bin" sim --task no_such_task > /dev/null 2>&1; then echo "unknown task accepted"; exit 1; fi
if "$bin" eval --task so101_pick_insert --policy-file "$tmp/none.dcm" --wm-file "$tmp/none.dcm" > /dev/null 2>&1; then echo "missing model accepted"; exit 1; fi
bad=$("$bin" eval --task so101_pick_insert --policy-file "$tmp/demos.bin" --wm-file "$tmp/demos.bin" 2>&1 || true)
echo "$bad" | grep -q bad_magic
if "$bin" sim --task so101_pick_insert --sigma -1 > /dev/null 2>&1; then echo "negative sigma accepted"; exit 1; fi
"$bin" sim --task so101_pick_insert --episodes 1 --plot "$tmp/plots" > /dev/null 2>&1
test -s "$tmp/plots/servo.png" && test -s "$tmp/plots/ee_path.png"
echo "cli determinism: $(cat "$tmp/a.json")"
