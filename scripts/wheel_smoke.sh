#!/usr/bin/env bash
# Builds the abi3 wheel (PEP 517, maturin --release), installs it into a fresh virtual
# environment in a temporary directory (its dependencies from the package index), and runs a
# smoke test there in isolated mode, so nothing of the source tree can be imported.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
python3 -m pip wheel --quiet --no-deps --wheel-dir "$work/dist" "$root"
wheel="$(ls "$work"/dist/refgov-*.whl)"
case "$wheel" in
    *-cp310-abi3-*) ;;
    *) echo "wheel_smoke: expected a cp310-abi3 wheel, got $(basename "$wheel")" >&2; exit 1 ;;
esac
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet "$wheel"
cd "$work"
"$work/venv/bin/python" -I - "$root" <<'PY'
import sys

import numpy as np

import refgov
import refgov._core as core
from refgov.admissible import admissible_set
from refgov.design import build_governor
from refgov.models import paper_loop

root = sys.argv[1]
assert not refgov.__file__.startswith(root), f"imported from the source tree: {refgov.__file__}"
cl = paper_loop()
_, rows = admissible_set(cl, u_lim=6.0)
w = np.zeros(3000)
w[0] = 100.0
out = core.simulate(**cl.sim_blocks(), w=w, governor=build_governor(cl, rows))
u = float(np.max(np.abs(out["u"])))
assert rows.rows == 152 and u <= 6.0 * (1 + 1e-12), (rows.rows, u)
print(f"wheel_smoke: {refgov.__file__}: 152 rows, governed impulse max |u| = {u:.12f} N")
PY
