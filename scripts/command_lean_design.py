"""The lean real-time design's acceptance sweep (issue 11, eighth pass): for each candidate
design (keywords of :func:`refgov.command.design_command_governor`), the settling against the
bound on every case of ``scripts/command_ratios.py`` at the given budgets, and the study's
stages that depend on the design (``tests/test_study.py``: the 150 Hz resonance stage and the
3 kg stage, both budgets ``command`` 60 and ``command_rt``), with the design's size.

The study stages run :func:`refgov.study.run_study` itself with the candidate as the default
design (the module's ``design_command_governor`` wrapped for the run), so the figures are the
tests' own. The candidate ``{}`` is the default design, whose size follows the plant
(:func:`refgov.command.design_size`: the design rule, docs/beyond.md, "The leaner real-time
design (issue 11, eighth pass)"); ``block_ones`` / ``block_group`` / ``band_doubling`` in a
candidate fix them.

Usage::

    python scripts/command_lean_design.py --candidates '{"lean": {"block_ones": 2}}' \\
        [--budgets 3,4,5,10,60] [--cases default,...|none] [--study resonance,mass3|none]
        [--out FILE.jsonl] [--latency-bin BIN --cost-budgets 3,4,5]
    python scripts/command_lean_design.py --table FILE.jsonl [--table-costs COSTS.jsonl]

``--latency-bin``: the per-step callgrind counts of the candidate's own replay at 1 ms and
0.1 ms and the work bound (``scripts/command_design_sweep.py``'s ``cost``), per budget.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from refgov import command as cg
from refgov.models import Controller, Plant, build_closed_loop
from refgov.study import StudyParams, run_study

ROOT = Path(__file__).resolve().parents[1]


# The sweep's module (which loads command_ratios as it does for itself): its helpers, not a copy.
sys.path.insert(0, str(ROOT / "scripts"))
sweep = importlib.import_module("command_design_sweep")
ratios = sweep.ratios


def resonance_loop() -> Any:
    """tests/test_study.py's stage with a collocated 150 Hz mode (P = 1/(M s^2) + 0.3/(s^2 +
    2 zeta w s + w^2), M = 14 kg, zeta = 0.05) under the paper's PID (10 Hz, 1 ms)."""
    m, ts, wr, zr = 14.0, 1e-3, 2 * np.pi * 150.0, 0.05
    num = np.polyadd([1.0, 2 * zr * wr, wr**2], [0.3 * m, 0.0, 0.0])
    den = np.polymul([m, 0.0, 0.0], [1.0, 2 * zr * wr, wr**2])
    return build_closed_loop(Plant.from_transfer_function(num, den, ts), Controller.pid(m, 10, ts))


STUDY = {
    "resonance": (lambda: {"loop": resonance_loop()}, {}),
    "mass3": (lambda: {}, {"mass": 3.0}),
}


def study_case(name: str, design_kw: dict[str, Any]) -> dict[str, Any]:
    """One study stage with the candidate as the default design."""
    loop_kw, params_kw = STUDY[name]
    orig = cg.design_command_governor
    cg.design_command_governor = functools.partial(orig, **design_kw)  # type: ignore
    try:
        st = run_study(StudyParams(**params_kw), variants=False, **loop_kw())
    finally:
        cg.design_command_governor = orig  # type: ignore[assignment]
    b = st.time_optimal_s
    out: dict[str, Any] = {"case": name, "bound_ms": b * 1e3}
    for key in ("command", "command_rt"):
        s = st.methods[key].metrics.settling_s
        out[key] = None if s is None else s / b
    return out


def table(sweep: Path, costs: Path | None = None) -> str:
    """Markdown table of a sweep's JSON lines (and of a ``--latency-bin`` run's, by name)."""
    recs = [json.loads(x) for x in sweep.read_text().splitlines() if x.strip()]
    cost: dict[str, dict[str, Any]] = {}
    if costs is not None:
        for x in costs.read_text().splitlines():
            if x.strip():
                r = json.loads(x)
                cost.setdefault(r["name"], {}).update(r.get("cost", {}))
    budgets = ["3", "4", "5", "10", "60"]
    head = (
        "| candidate | nz | rows | "
        + " | ".join(f"worst of 11, {b} it." for b in budgets)
        + " | 150 Hz stage 60 it. / 5 it. | 3 kg stage 60 it. / 5 it. "
        "| worst step 1 ms / 0.1 ms, 4 it. | 5 it. | work bound 5 it. |"
    )
    lines = [head, "|" + "---|" * (len(budgets) + 8)]

    def k(v: float | None) -> str:
        return "-" if v is None else f"{v / 1e3:,.0f} k"

    for r in recs:
        cells = []
        for b in budgets:
            vals = {c: v.get(b) for c, v in r["ratios"].items()}
            worst = max(vals, key=lambda c: np.inf if vals[c] is None else vals[c])
            w = vals[worst]
            txt = "not settled" if w is None else f"{w:.4f}"
            cells.append(f"**{txt}** ({worst})" if w is None or w > 1.05 else f"{txt} ({worst})")
        st = r["study"]

        def pair(name: str, st: dict[str, Any] = st) -> str:
            if name not in st:
                return "-"
            a, b = st[name]["command"], st[name]["command_rt"]
            return f"{a:.3f} / {b:.3f}"

        c = cost.get(r["name"], {})
        c4, c5 = c.get("4"), c.get("5")
        lines.append(
            f"| {r['name']} | {r['nz']} | {r['rows']} | "
            + " | ".join(cells)
            + f" | {pair('resonance')} | {pair('mass3')} | "
            + (f"{k(c4['1khz']['worst'])} / {k(c4['10khz']['worst'])}" if c4 else "-")
            + " | "
            + (f"{k(c5['1khz']['worst'])} / {k(c5['10khz']['worst'])}" if c5 else "-")
            + " | "
            + (f"{k(c5['1khz']['bound'])} / {k(c5['10khz']['bound'])}" if c5 else "-")
            + " |"
        )
    return "\n".join(lines)


def main() -> None:
    """Runs the candidates and prints one line per case."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", default='{"default": {}}', help="name: design kw (JSON)")
    ap.add_argument("--budgets", default="3,4,5,10,60", help="Newton iteration budgets")
    ap.add_argument("--cases", default=",".join(ratios.CASES), help="command_ratios cases|none")
    ap.add_argument("--study", default="resonance,mass3", help="study stages|none")
    ap.add_argument("--out", type=Path, default=None, help="JSON lines appended here")
    ap.add_argument("--latency-bin", default=None, help="latency bench binary (callgrind)")
    ap.add_argument("--cost-budgets", default="3,4,5", help="budgets of the callgrind runs")
    ap.add_argument("--table", type=Path, default=None, help="print the table of a sweep file")
    ap.add_argument("--table-costs", type=Path, default=None, help="... with these costs")
    args = ap.parse_args()
    if args.table:
        print(table(args.table, args.table_costs))
        return
    budgets = [int(b) for b in args.budgets.split(",")]
    cands = json.loads(args.candidates)
    for name, kw in cands.items():
        rec: dict[str, Any] = {"name": name, "design": kw, "ratios": {}, "study": {}}
        t0 = time.time()
        if args.cases != "none":
            for case in args.cases.split(","):
                rs = ratios.run_case(case, budgets, kw)
                rec["nz"] = rec.get("nz", rs[0]["nz"])
                rec["rows"] = rec.get("rows", rs[0]["rows"])
                line = " ".join(
                    f"{r['budget']}:" + ("-" if r["ratio"] is None else f"{r['ratio']:.4f}")
                    for r in rs
                )
                rec["ratios"][case] = {str(r["budget"]): r["ratio"] for r in rs} | {
                    "uncertified": sum(r["uncertified"] for r in rs)
                }
                rec["ratios"][case]["excess"] = max(r["excess"] for r in rs)
                print(
                    f"{name:10s} {case:15s} nz {rs[0]['nz']:3d} rows {rs[0]['rows']:4d} {line} "
                    f"unc {rec['ratios'][case]['uncertified']} "
                    f"exc {rec['ratios'][case]['excess']:.1e}",
                    flush=True,
                )
        if args.study != "none":
            for st in args.study.split(","):
                r = study_case(st, kw)
                rec["study"][st] = r
                print(
                    f"{name:10s} study {st:10s} bound {r['bound_ms']:.2f} ms  60 it. "
                    f"{r['command']}  rt {r['command_rt']}",
                    flush=True,
                )
        if args.latency_bin:
            rec["cost"] = {}
            for b in (int(v) for v in args.cost_budgets.split(",")):
                c = sweep.cost(args.latency_bin, kw, b)
                rec["cost"][str(b)] = c
                print(
                    f"{name:10s} cost {b} it.: 1 ms median {c['1khz']['median']:.0f} worst "
                    f"{c['1khz']['worst']} (sample {c['1khz']['worst_sample']}) bound "
                    f"{c['1khz']['bound']:.0f} | 0.1 ms median {c['10khz']['median']:.0f} worst "
                    f"{c['10khz']['worst']} (sample {c['10khz']['worst_sample']}) bound "
                    f"{c['10khz']['bound']:.0f} | nz {c['1khz']['nz']}/{c['10khz']['nz']} "
                    f"solve rows {c['1khz']['solve_rows']}/{c['10khz']['solve_rows']}",
                    flush=True,
                )
        rec["wall_s"] = time.time() - t0
        if args.out:
            with args.out.open("a") as fh:
                fh.write(json.dumps(rec) + "\n")


if __name__ == "__main__":
    main()
