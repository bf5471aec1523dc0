#!/bin/bash
# Per-step instruction counts (callgrind) of the own real-time solver and the fixed-cost ADMM
# at each budget, in the harness's closed loop (docs/beyond.md, "A fixed-cost solver: ADMM with
# one factor"). Each step is `problem`, the solve and `step_with_plan` (own: `step`), counted
# alone (`--toggle-collect`) and dumped per step.
#
#   bash benches/qp-compare/scripts/callgrind_admm.sh OUT.json [harness flags, e.g. --admm-rho ...]
#
# own_rt runs 600 steps (its cost depends on the sample); admm_K 100 (its cost does not).
set -euo pipefail
OUT=$1; shift
HERE=$(cd "$(dirname "$0")/.." && pwd)
. "$(dirname "$0")/harness_bin.sh"   # sets BIN
TMP=$(mktemp -d)
echo "{" > "$OUT.tmp"
first=1
for case in paper_rt rate_rt; do
  for cfg in own_rt admm_10 admm_15 admm_25 admm_50 admm_100; do
    steps=100; K=${cfg#admm_}
    if [ "$cfg" = own_rt ]; then steps=600; K=10; fi
    rm -f "$TMP"/cg.*
    valgrind --tool=callgrind --callgrind-out-file="$TMP/cg.%p" \
      --toggle-collect='*callgrind_one_step*' --dump-after='qp_compare::callgrind_one_step' \
      "$BIN" --callgrind "$steps" --cases "$case" --solvers "$cfg" --admm-iters "$K" "$@" \
      > "$TMP/log" 2>&1
    row=$(python3 - "$TMP" <<'PY'
import glob, json, re, statistics, sys
counts = []
for f in glob.glob(sys.argv[1] + "/cg.*.*"):
    part = int(re.search(r"\.(\d+)$", f).group(1))
    total = int(re.search(r"^summary:\s*(\d+)", open(f).read(), re.M).group(1))
    counts.append((part, total))
c = [t for _, t in sorted(counts)]
print(json.dumps({"steps": len(c), "median": int(statistics.median(c)), "max": max(c),
                  "max_step": c.index(max(c)), "min": min(c)}))
PY
)
    [ $first = 1 ] || echo "," >> "$OUT.tmp"
    first=0
    printf '"%s/%s": %s' "$case" "$cfg" "$row" >> "$OUT.tmp"
    echo "$case $cfg $row"
  done
done
echo "}" >> "$OUT.tmp"
python3 -c "import json,sys; json.dump(json.load(open(sys.argv[1])), open(sys.argv[2],'w'), indent=1)" "$OUT.tmp" "$OUT"
rm -rf "$TMP" "$OUT.tmp"
