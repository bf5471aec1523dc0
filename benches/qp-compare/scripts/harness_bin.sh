# Sourced by the callgrind scripts beside it: builds the qp-compare harness (release, as
# `cargo bench`) if needed and sets BIN to its executable, from cargo's own build messages
# (so CARGO_TARGET_DIR and the hash in the name are cargo's). HERE: the harness's directory.
BIN=$(cargo bench --manifest-path "$HERE/Cargo.toml" --bench qp_compare --no-run --message-format=json 2>/dev/null \
  | python3 -c 'import json,sys
for l in sys.stdin:
    m=json.loads(l)
    if m.get("reason")=="compiler-artifact" and m.get("executable") and m["target"]["name"]=="qp_compare": print(m["executable"])')
