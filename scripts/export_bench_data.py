"""Write benches/data/paper.json: the paper's closed loop, its admissible-set rows and states.

The Rust latency benchmark (``cargo bench -p refgov-benches --bench latency``) reads this file.
Contents (SI units): ``a`` (4x4), ``b``, ``c`` of the closed loop ``x+ = A x + B r``, ``y = C x``;
raw rows ``h``, ``g``, ``m`` of ``|u| <= 6 N`` for i = 0..kappa (q = 2 rows per i); the pruned
rows ``h_pruned``, ``g_pruned``, ``m_pruned`` (redundant rows removed, i = 0 rows kept first);
``states``: closed-loop states of the 100 N impulse response, first without a governor (PID,
r = r* = 0) and then with the governor in the loop, concatenated.

Usage: ``python scripts/export_bench_data.py [--out benches/data/paper.json] [--samples 2000]``.
The rows come from ``refgov.admissible`` when that module exists, otherwise from the NumPy
prototype in ``bench/numpy_governor.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import numpy_governor as ng  # noqa: E402

KAPPA = 75  # FACTS.md: determination index of the constant-reference set for |u| <= 6 N


def rows_from_refgov(loop: ng.PaperLoop):
    """Rows and pruned rows from ``refgov.admissible`` if it exists and fits, else ``None``."""
    if not (ROOT / "python" / "refgov" / "admissible.py").exists():
        return None
    try:
        from refgov import admissible  # type: ignore[import-not-found]
    except Exception as exc:  # the compiled core or the module may be mid-rewrite
        print(f"refgov.admissible not importable ({exc}); using the NumPy prototype")
        return None
    return admissible


def main() -> None:
    """Build the data and write the JSON file."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benches" / "data" / "paper.json")
    ap.add_argument("--samples", type=int, default=1000, help="samples per trajectory (1 ms each)")
    args = ap.parse_args()

    loop = ng.paper_loop()
    h, g, m = ng.constraint_rows(loop.a, loop.b, loop.l, loop.d, ng.U_LIM_N, KAPPA)
    source = "bench/numpy_governor.py"
    if rows_from_refgov(loop) is not None:
        source += " (refgov.admissible present but its API is not wired here yet)"
    keep = ng.prune_rows(h, g, m, keep_first=2)

    w = np.zeros(args.samples)
    w[0] = ng.IMPULSE_N
    free = ng.simulate_numpy(loop, w)
    gov = ng.NumpyGovernor(loop.a, loop.b, loop.c, h, g, m)
    governed = ng.simulate_numpy(loop, w, gov)
    umax_free = float(np.abs(free["u"]).max())
    umax_gov = float(np.abs(governed["u"]).max())
    states = np.vstack([free["x"], governed["x"]])

    data = {
        "description": "paper closed loop (M = 14 kg, Ts = 1 ms, PID 4 poles at -2 pi 10 rad/s, "
        "Tustin), rows of |u| <= 6 N for i = 0..kappa, states of the 100 N impulse response "
        "without and with the governor",
        "source": source,
        "kappa": KAPPA,
        "q": 2,
        "u_lim": ng.U_LIM_N,
        "horizon": 3,
        "beta": 10.0,
        "samples_per_trajectory": args.samples,
        "u_peak_without_governor": umax_free,
        "u_peak_with_governor": umax_gov,
        "a": loop.a.tolist(),
        "b": loop.b.tolist(),
        "c": loop.c.tolist(),
        "h": h.tolist(),
        "g": g.tolist(),
        "m": m.tolist(),
        "pruned_index": keep.tolist(),
        "h_pruned": h[keep].tolist(),
        "g_pruned": g[keep].tolist(),
        "m_pruned": m[keep].tolist(),
        "states": states.tolist(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, separators=(",", ":")) + "\n")
    print(f"wrote {args.out}: {len(g)} raw rows, {len(keep)} pruned, {len(states)} states, "
          f"peak |u| {umax_free:.2f} N free, {umax_gov:.3f} N governed")


if __name__ == "__main__":
    main()
