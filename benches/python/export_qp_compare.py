"""Write benches/qp-compare/data/cases.json: the command governor's cases for the solver comparison.

The library comparison (``cargo bench --manifest-path benches/qp-compare/Cargo.toml``,
docs/beyond.md "The solver against the libraries") reads this file. Per case (SI units):

* ``design``: every argument of the Rust ``CommandGovernor::with_check`` as
  ``refgov.command.core_governor_kwargs`` builds it (``h``, ``fx``, ..., ``u_lim``, ``shift``
  and the certification data ``check``), for the design ``refgov reproduce`` runs
  (``refgov.study.run_study``: ``design_command_governor(cl, limits, admissible=rows)``);
* ``loop``: the closed loop ``x+ = a x + b r + bw w``, ``y = c x``, ``u = l x + d r`` (with the
  ``u_{k-1}`` state when the case has a force-rate limit), the plant's state count ``np``;
* ``w``: the disturbance per sample [N] (100 N during the first 1 ms sample; the first
  ``SAMPLES`` = 600 samples of the study's run), ``r_star`` = 0,
  the settling band ``tol`` [m], the sample time ``ts`` [s];
* ``time_optimal_s``: the bound with the case's limits; ``python``: the settling [s] of
  the design's own closed loop (``refgov.command.simulate_rust``, the Rust core from Python) at
  60 iterations (``command``) and at the real-time setting of the case's sample period
  (``command_rt``: ``refgov.command.rt_max_iter(ts)``, 5 at 1 ms, 3 at 0.1 ms; the case's
  ``rt_max_iter``, the benchmark's ``own_rt``), and its applied
  references ``python.r``, which the benchmark's own-solver closed loop must reproduce.

Cases (``CASES``): ``paper`` (|u| <= 6 N) and ``rate`` (|u| <= 6 N and |u_k - u_{k-1}| <= 2 N
per sample) with the design before (``BEFORE``: 64 ms, the rest terminal as rows, tail band
rows, the penalty solver; what ``refgov reproduce`` ran when the comparison was first made),
and ``paper_rt`` / ``rate_rt``: the same stage, impulse and limits with
``refgov.command.RT_DESIGN`` (80 ms, the rest as a quadratic cost, no tail band rows, softer
rate rows with a margin, the bounds solver: the |u| rows are simple bounds of the problem).
The design's ``solver`` is in ``design`` (the benchmark's own solver runs it).

Usage: ``python benches/python/export_qp_compare.py [--out FILE] [--cases paper,rate_rt]
[--bar]`` (``--bar``: the issue's other real-time bar cases, ``BAR_CASES``, into
``data/cases_bar.json``).
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path
from typing import Any

import numpy as np

from refgov import command, study
from refgov.constraints import Constraints
from refgov.metrics import evaluate

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "benches" / "qp-compare" / "data" / "cases.json"
#: The design before ``RT_DESIGN`` (``design_command_governor``'s defaults when the comparison
#: was first made), pinned so that the old cases keep documenting it whatever the default is.
BEFORE: dict[str, Any] = command.LEGACY_DESIGN
#: Per case: the study's limits and the design settings.
CASES: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "paper": ({}, BEFORE),
    "rate": ({"du_max": 2.0}, BEFORE),
    "paper_rt": ({}, command.RT_DESIGN),
    "rate_rt": ({"du_max": 2.0}, command.RT_DESIGN),
    # The paper's case at 0.1 ms (10 kHz: the 100 N impulse over 10 samples); 600 samples are
    # 60 ms, it settles in about 37.
    "paper_rt_10khz": ({"ts": 1e-4, "impulse_width": 1e-3}, command.RT_DESIGN),
}
#: The issue's other cases of the real-time bar (``scripts/command_ratios.py``) with
#: ``RT_DESIGN``, for the fixed-cost ADMM's study (``--bar``: written to ``BAR_OUT``, not to the
#: file the library tests read). The 0.1 ms case keeps 600 samples too (60 ms: it settles in ~40).
BAR_CASES: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "impulse_150N_rt": ({"impulse": 150.0}, command.RT_DESIGN),
    "u_lim_4N_rt": ({"u_lim": 4.0}, command.RT_DESIGN),
    "mass_28kg_rt": ({"mass": 28.0}, command.RT_DESIGN),
    "all_three_rt": ({"stroke": 72e-6, "v_max": 7.5e-3, "du_max": 2.0}, command.RT_DESIGN),
    "ts_0.1ms_rt": ({"ts": 1e-4, "impulse_width": 1e-3}, command.RT_DESIGN),
}
BAR_OUT = OUT.with_name("cases_bar.json")
#: Samples kept of each run (as benches/data/command.json): the governor settles in about 40.
SAMPLES = 600


def _jsonable(v: Any) -> Any:
    """numpy arrays and scalars as lists and numbers; infinities as the strings "inf"/"-inf"."""
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if np.isfinite(f) else ("inf" if f > 0 else "-inf" if f < 0 else "nan")
    if isinstance(v, (np.integer, np.bool_)):
        return v.item()
    return v


@functools.cache
def _study(limits: tuple[tuple[str, Any], ...]) -> study.Study:
    """The study's run for these limits (loop, rows, disturbance, bound), once per limits."""
    return study.run_study(study.StudyParams(**dict(limits)).validate(), variants=False)


def case_data(name: str, limits: dict[str, Any], design_kw: dict[str, Any]) -> dict[str, Any]:
    """One case: the design, its loop and disturbance, the bound, Python's own closed loop."""
    st = _study(tuple(sorted(limits.items())))
    params = st.params
    cl = st.loop
    cons = st.constraints
    paper_limits = cons == Constraints(u_lim=params.u_lim)
    design = command.design_command_governor(
        cl, params.u_lim if paper_limits else cons, admissible=st.rows, **design_kw
    )
    kw = command.core_governor_kwargs(design, max_iter=60)
    for k in ("max_iter", "r0"):
        kw.pop(k, None)
    w = np.asarray(st.w)
    rt_max_iter = command.rt_max_iter(cl.ts)
    rt_work_budget = command.rt_work_budget(design)
    # (iterations, work budget): the real-time setting is both (refgov reproduce's command_rt).
    budgets = {"command": (60, None), "command_rt": (rt_max_iter, rt_work_budget)}
    py: dict[str, Any] = {"r": {}}
    for key, (budget, work) in budgets.items():
        kw_work = {} if work is None else {"work_budget": work}
        trace = command.simulate_rust(cl, design, w, max_iter=budget, **kw_work)
        py[key] = evaluate(cl.plant, trace, w, 0.0, tol=params.tol).settling_s
        py["r"][key] = np.asarray(trace["r"])[:SAMPLES]
    return {
        "name": name,
        "limits": cons.describe(),
        "design": kw,
        "rt_max_iter": rt_max_iter,
        "rt_work_budget": rt_work_budget,
        "loop": {
            "a": cl.a,
            "b": np.ravel(cl.b),
            "bw": np.ravel(cl.bw),
            "c": np.ravel(cl.c),
            "l": np.ravel(cl.l),
            "d": float(cl.d),
            "np": int(cl.plant.n),
        },
        "w": w[:SAMPLES],
        "r_star": 0.0,
        "tol": float(params.tol),
        "ts": float(params.ts),
        "time_optimal_s": st.time_optimal_s,
        "python": py,
    }


def main() -> None:
    """Build the cases and write the JSON file."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--cases", default=None)
    ap.add_argument("--bar", action="store_true", help="the other bar cases (BAR_CASES)")
    args = ap.parse_args()
    table = BAR_CASES if args.bar else CASES
    if args.bar and args.out == OUT:
        args.out = BAR_OUT
    names = [c for c in (args.cases or ",".join(table)).split(",") if c]
    data = {
        "description": "command governor cases for the solver comparison (issue 11)",
        "source": "refgov.study.run_study + refgov.command.core_governor_kwargs",
        "cases": [_jsonable(case_data(n, *table[n])) for n in names],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, separators=(",", ":")) + "\n")
    for c in data["cases"]:
        d = c["design"]
        print(
            f"{c['name']}: {c['limits']}, {d['solver']} solver, nz {len(d['fr'])}, "
            f"{len(d['b0'])} rows, "
            f"bound {c['time_optimal_s']} s, python settling command {c['python']['command']} s, "
            f"command_rt {c['python']['command_rt']} s"
        )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
