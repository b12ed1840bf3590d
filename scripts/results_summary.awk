# One summary row of scripts/results.sh for a task, from its build/results/TASK.md: the
# success rate of every setting (95 % intervals for naive, Random Switch N = 20 and
# DREAM-Chunk N = 20), DREAM-Chunk N = 20 with the other world models, and the four
# claims of issue 4 as checked by `dreamchunk demo` (yes / no).
# Usage: awk -v task=TASK -f scripts/results_summary.awk build/results/TASK.md
BEGIN { FS = "|" }
/^\| .*\((lewm|ebjepa|rssm)\) \| N \|/ {
  match($2, /\((lewm|ebjepa|rssm)\)/)
  wm = substr($2, RSTART + 1, RLENGTH - 2)
  next
}
/^\| (naive|random-switch|dreamchunk) \|/ {
  m = $2; gsub(/ /, "", m)
  n = $3; gsub(/ /, "", n)
  s = $4; gsub(/ /, "", s)
  c = $5; gsub(/^ +| +$/, "", c)
  rate[wm ":" m ":" n] = s
  ci[wm ":" m ":" n] = c
  next
}
wm == "lewm" && /^- DREAM-Chunk N = 20 beats naive/ { claim[1] = $0 }
wm == "lewm" && /^- DREAM-Chunk N = 20 beats Random Switch/ { claim[2] = $0 }
wm == "lewm" && /^- DREAM-Chunk success non-decreasing/ { claim[3] = $0 }
wm == "lewm" && /^- nearest-dream distance falls/ { claim[4] = $0 }
function cell(k, with_ci) { return k in rate ? rate[k] (with_ci ? " " ci[k] : "") : "-" }
END {
  for (i = 1; i <= 4; ++i) { sub(/.*: /, "", claim[i]); if (claim[i] == "") claim[i] = "-" }
  printf "| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s / %s / %s / %s |\n", task,
         cell("lewm:naive:1", 1), cell("lewm:random-switch:5", 0), cell("lewm:random-switch:10", 0),
         cell("lewm:random-switch:20", 1), cell("lewm:dreamchunk:5", 0), cell("lewm:dreamchunk:10", 0),
         cell("lewm:dreamchunk:20", 1), cell("ebjepa:dreamchunk:20", 0), cell("rssm:dreamchunk:20", 0),
         claim[1], claim[2], claim[3], claim[4]
}
