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
. "$(dirname "$0")/harness_bin.sh"   # BIN, profile_steps
TMP=$(mktemp -d)
echo "{" > "$OUT.tmp"
first=1
for case in paper_rt rate_rt; do
  for cfg in own_rt admm_10 admm_15 admm_25 admm_50 admm_100; do
    steps=100; K=${cfg#admm_}
    if [ "$cfg" = own_rt ]; then steps=600; K=10; fi
    # Without the per-step list (this file is indented JSON, one value per line).
    row=$(profile_steps "$TMP" "$steps" "$case" "$cfg" --admm-iters "$K" "$@" \
      | python3 -c 'import json,sys; d=json.load(sys.stdin); d.pop("per_step"); print(json.dumps(d))')
    [ $first = 1 ] || echo "," >> "$OUT.tmp"
    first=0
    printf '"%s/%s": %s' "$case" "$cfg" "$row" >> "$OUT.tmp"
    echo "$case $cfg $row"
  done
done
echo "}" >> "$OUT.tmp"
python3 -c "import json,sys; json.dump(json.load(open(sys.argv[1])), open(sys.argv[2],'w'), indent=1)" "$OUT.tmp" "$OUT"
rm -rf "$TMP" "$OUT.tmp"
