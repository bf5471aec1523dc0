"""The real-time iteration budget against the sample period (docs/beyond.md, "The 10 kHz
real-time setting (issue 11, eleventh pass)"): the paper's stage and the parameter sets of
``tests/test_command_compare.py`` at 0.1, 0.2, 0.5 and 0.75 ms, through
``scripts/command_ratios.py``'s ``run_case`` (the default design, settling over the bound with
the same limits, uncertified samples, excess over any limit). The disturbance is 100 N (or the
case's impulse) for 1 ms, as ``round(1 ms / ts)`` samples (one sample at 0.75 ms).

Usage: ``python scripts/command_rt_periods.py [--cases ts_0.2ms,ts_0.5ms_150N,...]
[--budgets 2,3,4,5,60] [--work-budgets none,rt]`` (about 1 min CPU for every case at these
budgets); ``rt`` in ``--budgets`` is :func:`refgov.command.rt_max_iter` at each case's period,
in ``--work-budgets`` :func:`refgov.command.rt_work_budget` of each case's design (``none``: no
work budget, the default).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
ratios = importlib.import_module("command_ratios")

#: name: (paper_loop kwargs, impulse [N], u_lim [N], other limits, ts [s], impulse samples),
#: as ``command_ratios.CASES``.
CASES: dict[str, tuple[dict[str, float], float, float, dict[str, float], float, int]] = {}
for _ts, _width in ((1e-4, 10), (2e-4, 5), (5e-4, 2), (7.5e-4, 1)):
    _tag = f"ts_{_ts * 1e3:g}ms"
    CASES[_tag] = ({}, 100.0, 6.0, {}, _ts, _width)
    CASES[f"{_tag}_50N"] = ({}, 50.0, 6.0, {}, _ts, _width)
    CASES[f"{_tag}_150N"] = ({}, 150.0, 6.0, {}, _ts, _width)
    CASES[f"{_tag}_4N"] = ({}, 100.0, 4.0, {}, _ts, _width)
    CASES[f"{_tag}_28kg"] = ({"mass": 28.0}, 100.0, 6.0, {}, _ts, _width)
    CASES[f"{_tag}_pid20"] = ({"pole_hz": 20.0}, 100.0, 6.0, {}, _ts, _width)
CASES["ts_0.1ms_vmax"] = ({}, 100.0, 6.0, {"v_max": 7.5e-3}, 1e-4, 10)


def main() -> None:
    """Runs the cases and prints one line per case and budget."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma list of " + ", ".join(CASES))
    ap.add_argument("--budgets", default="2,3,4,5,60", help="Newton iteration budgets, or rt")
    ap.add_argument(
        "--work-budgets", default="none", help="work budgets per step [instructions], rt or none"
    )
    args = ap.parse_args()
    ratios.CASES.update(CASES)
    budgets: list[int | str] = [b if b == "rt" else int(b) for b in args.budgets.split(",")]
    works: list[int | str | None] = [
        None if w == "none" else w if w.startswith("rt") else int(w)
        for w in args.work_budgets.split(",")
    ]
    print(
        f"{'case':16s} {'it.':>4s} {'work':>7s} {'bound':>7s} {'/bound':>7s} {'uncert.':>7s} "
        f"{'excess':>7s}"
    )
    for name in args.cases.split(","):
        for r in ratios.run_case(name, budgets, {}, work_budgets=works):
            wb = "-" if r["work_budget"] is None else str(r["work_budget"])
            q = "-" if r["ratio"] is None else f"{r['ratio']:7.4f}"
            print(
                f"{r['case']:16s} {r['budget']:4d} {wb:>7s} {r['bound_ms']:7.2f} {q:>7s} "
                f"{r['uncertified']:7d} {r['excess']:7.1e}",
                flush=True,
            )


if __name__ == "__main__":
    main()
