"""The planned command governor's settling against the time-optimal bound on every case the
issue-11 bar names (docs/beyond.md section 8, "The deadline's tolerance"): the parameter sets of
``tests/test_command_compare.py``, the paper's case with the issue's limits (each alone and all
three) and the paper's stage at 0.1 ms (100 N x 1 ms as 10 samples).

For each case and budget (60 Newton iterations, the real-time setting ``rt``: the budget of
:func:`refgov.command.rt_max_iter` at the case's sample period, 5 at 1 ms and 3 at 0.1 ms)
it prints the settling [ms], its ratio to the bound with the same limits, the design's size
(nz variables, hinge rows), the samples whose applied plan is not certified for all future
samples and the largest excess over any limit (0: every limit kept at every sample, the stroke
between samples too).

Usage: ``python scripts/command_ratios.py [--cases default,150N,...] [--deadline-tol 0.3e-6]
[--budgets 60,rt,10] [--work-budgets 40000,60000,none] [--solver penalty|bounds]
[--rt-design | --legacy-design] [--design '{"horizon_s": 0.08}']``
(about 1-2 min CPU for every case; the limit cases' terminal sets and the 10 kHz design take
most of it). ``--deadline-tol`` overrides the design's (:data:`refgov.command.DEADLINE_TOL`),
``--solver`` the design's solver (default: the design's, :data:`refgov.command.SOLVER`),
``--work-budgets`` runs each iteration budget at each of the bounds solver's work budgets per
step (instructions, ``rt``: the real-time setting's, :func:`refgov.command.rt_work_budget`;
docs/beyond.md, "The work budget (issue 11, ninth pass)", "A bound that fits 20 us"),
``--design`` any keyword of :func:`refgov.command.design_command_governor` (JSON;
``--rt-design`` starts from :data:`refgov.command.RT_DESIGN`, the default design spelled out,
``--legacy-design`` from :data:`refgov.command.LEGACY_DESIGN`), to compare settings side by side
(docs/beyond.md section 8, "The design for the real-time solve").
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from refgov import command as cg
from refgov.constraints import Constraints, augment, trace_quantities
from refgov.metrics import evaluate
from refgov.models import paper_loop
from refgov.optimal import time_optimal_settling

#: name: (paper_loop kwargs, impulse [N], u_lim [N], other limits, ts [s], impulse samples)
CASES: dict[str, tuple[dict[str, float], float, float, dict[str, float], float, int]] = {
    "default": ({}, 100.0, 6.0, {}, 1e-3, 1),
    "impulse_50N": ({}, 50.0, 6.0, {}, 1e-3, 1),
    "impulse_150N": ({}, 150.0, 6.0, {}, 1e-3, 1),
    "u_lim_4N": ({}, 100.0, 4.0, {}, 1e-3, 1),
    "mass_28kg": ({"mass": 28.0}, 100.0, 6.0, {}, 1e-3, 1),
    "pid_20Hz": ({"pole_hz": 20.0}, 100.0, 6.0, {}, 1e-3, 1),
    "stroke_72um": ({}, 100.0, 6.0, {"stroke": 72e-6}, 1e-3, 1),
    "v_max_7.5mm/s": ({}, 100.0, 6.0, {"v_max": 7.5e-3}, 1e-3, 1),
    "du_max_2N": ({}, 100.0, 6.0, {"du_max": 2.0}, 1e-3, 1),
    "all_three": ({}, 100.0, 6.0, {"stroke": 72e-6, "v_max": 7.5e-3, "du_max": 2.0}, 1e-3, 1),
    "ts_0.1ms": ({}, 100.0, 6.0, {}, 1e-4, 10),
}


def excess(cl: Any, cons: Constraints, trace: dict[str, Any], w: np.ndarray) -> float:
    """Largest excess over any limit, relative to that limit (0 when every limit holds)."""
    q = trace_quantities(cl.plant, trace["x"][:, : cl.plant.n], trace["u"], w)
    worst = 0.0
    lo, hi = cons.u_bounds
    worst = max(worst, float(np.max(q["u"] - hi)) / hi, float(np.max(lo - q["u"])) / -lo)
    for key, lim in (("stroke_between", cons.stroke), ("v", cons.v_max), ("du", cons.du_max)):
        if lim is not None:
            worst = max(worst, float(np.max(np.abs(q[key]) - lim)) / lim)
    return max(worst, 0.0)


def run_case(
    name: str,
    budgets: list[int | str],
    design_kw: dict[str, Any],
    solver: str | None = None,
    work_budgets: list[int | str | None] | None = None,
) -> list[dict[str, Any]]:
    """Every budget of one case: settling, ratio, size, uncertified samples, excess.
    ``budgets``: Newton iterations per sample, ``"rt"`` for the real-time setting at the case's
    sample period (:func:`refgov.command.rt_max_iter`); ``work_budgets``: the bounds solver's
    work budgets per step [instructions] to run each iteration budget at (None: no work budget,
    the default; ``"rt"``: the real-time setting's, :func:`refgov.command.rt_work_budget` of the
    case's design)."""
    loop_kw, impulse, u_lim, limits, ts, width = CASES[name]
    cl = paper_loop(ts=ts, **loop_kw)
    cons = Constraints(u_lim=u_lim, **limits)
    samples = int(round(0.6 / ts)) if ts == 1e-3 else int(round(0.3 / ts))
    w = np.zeros(samples)
    w[:width] = impulse
    p = cl.plant
    bound = time_optimal_settling(
        p.ap, p.bp, p.cp, w[:width], u_lim, ts=ts, constraints=cons if limits else None
    )
    t0 = time.process_time()
    design = cg.design_command_governor(cl, cons if limits else u_lim, **design_kw)
    t_design = time.process_time() - t0
    out = []
    its = [cg.rt_max_iter(ts) if b == "rt" else int(b) for b in budgets]
    for budget, wb in [(b, wb) for b in its for wb in work_budgets or [None]]:
        # "rt": the real-time setting's budget; "rtx0.9": that times 0.9 (its neighbourhood).
        work = int(cg.rt_work_budget(design) * float(wb[3:] or 1.0)) if isinstance(wb, str) else wb
        kw = {} if work is None else {"work_budget": work}
        tr = cg.simulate_rust(cl, design, w, max_iter=budget, solver=solver or design.solver, **kw)
        tr = {k: np.asarray(v) for k, v in tr.items()}
        s = evaluate(p, tr, w).settling_s
        out.append(
            {
                "case": name,
                "budget": budget,
                "work_budget": work,
                "bound_ms": bound * 1e3,
                "settling_ms": None if s is None else s * 1e3,
                "ratio": None if s is None else s / bound,
                "nz": design.nz,
                "rows": design.info["rows"],
                "horizon": design.info["horizon"],
                "uncertified": int(np.sum(tr["guarantee"][width:] != 0)),
                "excess": excess(augment(cl, cons), cons, tr, w),
                "design_cpu_s": t_design,
            }
        )
    return out


def main() -> None:
    """Runs the cases and prints one line per case and budget."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma list of " + ", ".join(CASES))
    ap.add_argument(
        "--budgets",
        default="60,rt",
        help="Newton iteration budgets ('rt': refgov.command.rt_max_iter at each case's period)",
    )
    ap.add_argument(
        "--work-budgets",
        default=None,
        help="bounds solver's work budgets per step [instructions], comma list ('none': none, "
        "'rt': refgov.command.rt_work_budget of each case's design, 'rtx0.9': that times 0.9)",
    )
    ap.add_argument("--deadline-tol", type=float, default=None, help="design's deadline_tol [m]")
    ap.add_argument(
        "--solver", default=None, help="per-sample algorithm: penalty or bounds (the design's)"
    )
    ap.add_argument("--design", default="{}", help="design keywords as JSON")
    ap.add_argument(
        "--rt-design",
        action="store_true",
        help="refgov.command.RT_DESIGN (the default design, spelled out; then --design)",
    )
    ap.add_argument(
        "--legacy-design",
        action="store_true",
        help="refgov.command.LEGACY_DESIGN (the design before; then --design)",
    )
    args = ap.parse_args()
    base = cg.LEGACY_DESIGN if args.legacy_design else cg.RT_DESIGN if args.rt_design else {}
    design_kw = {**base, **json.loads(args.design)}
    if args.deadline_tol is not None:
        design_kw["deadline_tol"] = args.deadline_tol
    budgets: list[int | str] = [b if b == "rt" else int(b) for b in args.budgets.split(",")]
    works: list[int | str | None] | None = None
    if args.work_budgets:
        works = [
            None if v == "none" else v if v.startswith("rt") else int(v)
            for v in args.work_budgets.split(",")
        ]
    tol = design_kw.get("deadline_tol", cg.DEADLINE_TOL)
    solver = args.solver or design_kw.get("solver", cg.SOLVER)
    print(f"deadline_tol {tol * 1e6:g} um, solver {solver}, design {design_kw}")
    print(
        f"{'case':15s} {'it.':>4s} {'work':>8s} {'bound':>7s} {'settling':>8s} {'/bound':>7s} "
        f"{'nz':>3s} {'rows':>5s} {'N':>4s} {'uncert.':>7s} {'excess':>7s}"
    )
    for name in args.cases.split(","):
        for r in run_case(name, budgets, design_kw, args.solver, works):
            s = "-" if r["settling_ms"] is None else f"{r['settling_ms']:8.2f}"
            q = "-" if r["ratio"] is None else f"{r['ratio']:7.4f}"
            wb = "-" if r["work_budget"] is None else str(r["work_budget"])
            print(
                f"{r['case']:15s} {r['budget']:4d} {wb:>8s} {r['bound_ms']:7.2f} {s:>8s} {q:>7s} "
                f"{r['nz']:3d} {r['rows']:5d} {r['horizon']:4d} {r['uncertified']:7d} "
                f"{r['excess']:7.1e}",
                flush=True,
            )


if __name__ == "__main__":
    main()
