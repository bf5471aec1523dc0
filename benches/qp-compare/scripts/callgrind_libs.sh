#!/bin/bash
# Per-step instruction counts (callgrind) of the own solver and the libraries in the harness's
# closed loop (docs/beyond.md, "The solver against the libraries"): a stable figure for the
# worst samples where wall clock on a shared machine is not. Each step is `problem`, the solve
# and `step_with_plan` (own: `step`), counted alone (`--toggle-collect`) and dumped per step;
# one process per case and solver, every sample of the case.
#
#   bash benches/qp-compare/scripts/callgrind_libs.sh OUT.json [CASES [SOLVERS [STEPS]]]
#
# CASES: comma-separated (default: the five of data/cases.json); SOLVERS: the harness's
# `--solvers` keys (default own_rt,own_full,daqp); STEPS: samples per run (default 600, all).
# OUT.json: per "case/solver" the step count, median, max, the step of the max, min and the
# count of every step (`per_step`), so a step's count can be read beside its timing. An
# existing OUT.json keeps its other entries (those of this run replace theirs).
set -euo pipefail
OUT=$1
CASES=${2:-paper,rate,paper_rt,rate_rt,paper_rt_10khz}
SOLVERS=${3:-own_rt,own_full,daqp}
STEPS=${4:-600}
HERE=$(cd "$(dirname "$0")/.." && pwd)
. "$(dirname "$0")/harness_bin.sh"   # BIN, profile_steps
TMP=$(mktemp -d)
echo "{" > "$TMP/out.json"
first=1
for case in ${CASES//,/ }; do
  for cfg in ${SOLVERS//,/ }; do
    row=$(profile_steps "$TMP" "$STEPS" "$case" "$cfg")
    [ $first = 1 ] || echo "," >> "$TMP/out.json"
    first=0
    printf '"%s/%s": %s' "$case" "$cfg" "$row" >> "$TMP/out.json"
    echo "$case $cfg $(python3 -c 'import json,sys; d=json.loads(sys.argv[1]); d.pop("per_step"); print(d)' "$row")"
  done
done
echo "}" >> "$TMP/out.json"
python3 - "$TMP/out.json" "$OUT" <<'PY'
import json, os, sys
d = json.load(open(sys.argv[2])) if os.path.exists(sys.argv[2]) else {}
d.update(json.load(open(sys.argv[1])))
# One line per entry: the per-step lists stay readable in a diff.
body = ",\n".join(f" {json.dumps(k)}: {json.dumps(v)}" for k, v in d.items())
open(sys.argv[2], "w").write("{\n" + body + "\n}\n")
PY
rm -rf "$TMP"
