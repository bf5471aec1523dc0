"""Settling with the f64 and the f32 governor and the largest row tightening for every case of
tests/test_precision.py: the table of docs/precision.md. Run from the repository root:
``python scripts/precision_table.py``."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from test_precision import CASES, _design, _true_blocks  # noqa: E402

from refgov._core import simulate  # noqa: E402
from refgov.design import build_governor  # noqa: E402
from refgov.metrics import evaluate  # noqa: E402
from refgov.precision import tightening_table, verify_f32  # noqa: E402


def main() -> None:
    """Prints the Markdown table."""
    print(
        "| case | max tightening [N] | / u_lim | settling f64 [ms] | settling f32 [ms] "
        "| delta [ms] | max abs u f32 [N] | exact re-check |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, case in CASES.items():
        cl, rows, g32 = _design(case)
        g64 = build_governor(cl, rows, horizon=case.horizon, beta=case.beta)
        w = np.zeros(3000)
        w[0] = case.impulse
        res = {}
        for key, gov in (("f64", g64), ("f32", g32)):
            tr = simulate(**_true_blocks(cl, case), w=w, r_star=0.0, governor=gov)
            res[key] = (evaluate(cl.plant, tr, w, 0.0, tol=1e-6), np.max(np.abs(tr["u"])))
        worst = max(tightening_table(rows, g32), key=lambda e: e["max_relative"])
        ok = verify_f32(rows, g32)["ok"]
        s64, s32 = res["f64"][0].settling_s, res["f32"][0].settling_s
        print(
            f"| {name} | {worst['max_tightening']:.2e} (i = {worst['step']}) "
            f"| {worst['max_relative']:.1e} | {s64 * 1e3:.2f} | {s32 * 1e3:.2f} "
            f"| {(s32 - s64) * 1e3:+.2f} | {res['f32'][1]:.6f} | {'ok' if ok else 'FAIL'} |"
        )


if __name__ == "__main__":
    main()
