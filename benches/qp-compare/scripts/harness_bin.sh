# Sourced by the callgrind scripts beside it (HERE: the harness's directory). Builds the
# qp-compare harness (release, as `cargo bench`) if needed and sets BIN to its executable,
# from cargo's own build messages (so CARGO_TARGET_DIR and the hash in the name are cargo's);
# defines profile_steps.
BIN=$(cargo bench --manifest-path "$HERE/Cargo.toml" --bench qp_compare --no-run --message-format=json 2>/dev/null \
  | python3 -c 'import json,sys
for l in sys.stdin:
    m=json.loads(l)
    if m.get("reason")=="compiler-artifact" and m.get("executable") and m["target"]["name"]=="qp_compare": print(m["executable"])')

# profile_steps DIR STEPS CASE SOLVER [harness flags...]: the harness's first STEPS samples of
# CASE with SOLVER under callgrind, one profile per step (its own solve alone), in DIR; prints
# the counts as one JSON object: steps, median, max, the step of the max, min, per_step.
profile_steps() {
  local dir=$1 steps=$2 case=$3 cfg=$4
  shift 4
  rm -f "$dir"/cg.*
  valgrind --tool=callgrind --callgrind-out-file="$dir/cg.%p" \
    --toggle-collect='*callgrind_one_step*' --dump-after='qp_compare::callgrind_one_step' \
    "$BIN" --callgrind "$steps" --cases "$case" --solvers "$cfg" "$@" > "$dir/log" 2>&1
  python3 - "$dir" <<'PY'
import glob, json, re, statistics, sys
counts = []
for f in glob.glob(sys.argv[1] + "/cg.*.*"):
    part = int(re.search(r"\.(\d+)$", f).group(1))
    total = int(re.search(r"^summary:\s*(\d+)", open(f).read(), re.M).group(1))
    counts.append((part, total))
c = [t for _, t in sorted(counts)]
print(json.dumps({"steps": len(c), "median": int(statistics.median(c)), "max": max(c),
                  "max_step": c.index(max(c)), "min": min(c), "per_step": c}))
PY
}
