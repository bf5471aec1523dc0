"""Print the solver comparison's table (docs/beyond.md) from benches/results/qp_compare.json.

Usage: ``python benches/python/qp_compare_table.py [FILE] [--previous] [--cases a,b]
[--admm [--callgrind FILE]]``. One
markdown table per case: each solver's median and worst step [us] (the whole governor step; the
worst is the largest per-sample minimum over the cycles), the library call alone, iterations,
closed-loop settling at sample resolution and its ratio to the bound, unsolved samples, and the
agreement with the tight reference (objective gap, applied force); then per own setting the
verdict of issue 11: the best library's worst sample among those that settle at the same sample,
over the own worst sample. Each case carries the commit it ran on; with ``--previous`` also the
earlier runs of replaced cases (``qp_compare --merge``).

With ``--admm`` (for ``benches/results/qp_compare_admm.json``): per case the fixed-cost ADMM at
each budget beside the own solver and DAQP: settling and its ratio to the bound, the samples
without a certified plan and those that applied the shifted plan, the step time, and with
``--callgrind FILE`` (``benches/qp-compare/scripts/callgrind_admm.sh``) the instructions per
step, one ADMM iteration's cost and the fixed part (docs/beyond.md, "A fixed-cost solver").
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "benches" / "results" / "qp_compare.json"


def _us(v: Any) -> str:
    """ns as us: 3 significant figures below 100 us, whole us above ("-" when absent)."""
    if v is None or v != v:  # None or NaN
        return "-"
    us = float(v) / 1e3
    return f"{us:.3g}" if us < 100 else f"{us:,.0f}"


def _ms(v: Any) -> str:
    return "never" if v is None else f"{1e3 * float(v):.0f}"


def _header(case: dict[str, Any], doc: dict[str, Any]) -> str:
    """The case's title line: limits, solver, problem size, bound, run."""
    bound = case["time_optimal_s"]
    size = case.get("problem")
    shape = ""
    if size:
        shape = (
            f"; {size['nz']} variables, {size['soft_rows']} hinge rows, "
            f"{size['lower_bounds'] + size['upper_bounds']} simple bounds"
        )
    run = case.get("run") or doc.get("run") or {}
    commit = (run.get("commit") or "?")[:7] + (" + changes" if run.get("dirty") else "")
    cycles = case.get("cycles", doc.get("cycles"))
    own = case.get("own_cycles", doc.get("own_cycles"))
    daqp = case.get("daqp_cycles", cycles)
    when = run.get("started_utc") or "?"
    load = run.get("loadavg") or "?"
    return (
        f"**{case['case']}** ({case['limits']}; {case.get('solver', 'penalty')} solver{shape}; "
        f"bound {1e3 * bound:.2f} ms; {case['samples']} samples; run {when} on `{commit}`, "
        f"cycles: {cycles} clarabel/OSQP, {daqp} DAQP, {own} own; load {load})"
    )


def verdict(case: dict[str, Any]) -> list[str]:
    """Per own setting: the libraries that settle at the same sample, the best of them at the
    worst sample, and own worst / that (issue 11's bar: >= 5x)."""
    results = case["results"]
    libs = [r for r in results if r["max_iter"] is None]
    out = []
    for own in (r for r in results if r["max_iter"] is not None):
        settle = own["settling_samples_s"]
        same = [r for r in libs if settle is not None and r["settling_samples_s"] == settle]
        best_any = min(libs, key=lambda r: r["step_worst_ns"], default=None)
        line = f"- {case['case']}, {own['solver']}: worst {_us(own['step_worst_ns'])} us, "
        line += f"settling {_ms(settle)} ms; "
        if same:
            best = min(same, key=lambda r: r["step_worst_ns"])
            ratio = best["step_worst_ns"] / own["step_worst_ns"]
            names = ", ".join(r["solver"] for r in same)
            line += (
                f"same settling: {names}; best of them {best['solver']} "
                f"{_us(best['step_worst_ns'])} us: **{ratio:.1f}x** "
                f"({'met' if ratio >= 5 else 'not met'})"
            )
        else:
            line += "no library settles at the same sample"
        if best_any is not None:
            ratio_any = best_any["step_worst_ns"] / own["step_worst_ns"]
            line += (
                f"; fastest library at its worst sample: {best_any['solver']} "
                f"{_us(best_any['step_worst_ns'])} us ({ratio_any:.1f}x, settling "
                f"{_ms(best_any['settling_samples_s'])} ms)"
            )
        out.append(line)
    return out


def table(case: dict[str, Any], doc: dict[str, Any] | None = None) -> str:
    """The markdown table of one case."""
    lines = [
        _header(case, doc or {}),
        "",
        "| solver | step median | step worst (sample) | library call median / worst | "
        "iterations median / max | settling [ms] (/ bound) | unsolved | objective gap max | "
        "max \\|du_0\\| [N] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in case["results"]:
        a = r["agreement"]
        ratio = r["ratio_to_bound"]
        settle = _ms(r["settling_samples_s"]) + (f" ({ratio:.3f})" if ratio else "")
        call = (
            "-"
            if r["max_iter"] is not None
            else f"{_us(r['solve_median_ns'])} / {_us(r['solve_worst_ns'])}"
        )
        lines.append(
            f"| {r['solver']} | {_us(r['step_median_ns'])} | {_us(r['step_worst_ns'])} "
            f"({r['step_worst_sample']}) | {call} | {r['iterations_median']} / "
            f"{r['iterations_max']} | {settle} | {r['unsolved_samples']} | "
            f"{a['objective_gap_max']:.1e} | {a['max_abs_du0_n']:.1e} |"
        )
    lines.append("")
    lines.extend(verdict(case))
    return "\n".join(lines)


def admm_table(case: dict[str, Any], cg: dict[str, Any]) -> str:
    """The fixed-cost ADMM against the own solver and DAQP on one case (``--admm``)."""
    name = case["case"]
    lines = [
        f"**{name}** ({case['limits']}; bound {1e3 * case['time_optimal_s']:.2f} ms)",
        "",
        "| solver | settling [ms] (/ bound) | uncertified | shifted | step median / worst [us] "
        "| instructions per step median / max (step) |",
        "|---|---|---|---|---|---|",
    ]
    for r in case["results"]:
        ratio = r["ratio_to_bound"]
        settle = _ms(r["settling_samples_s"]) + (f" ({ratio:.3f})" if ratio else "")
        unc = r["guarantee_current_sample"] + r["guarantee_none"]
        c = cg.get(f"{name}/{r['key']}")
        ins = "-"
        if c is not None:
            ins = f"{c['median'] / 1e3:,.0f} k / {c['max'] / 1e3:,.0f} k ({c['max_step']})"
        lines.append(
            f"| {r['solver']} | {settle} | {unc} | {r['shifted_samples']} | "
            f"{_us(r['step_median_ns'])} / {_us(r['step_worst_ns'])} | {ins} |"
        )
    lo, hi = cg.get(f"{name}/admm_10"), cg.get(f"{name}/admm_100")
    if lo and hi:
        per = (hi["median"] - lo["median"]) / 90
        fixed = lo["median"] - 10 * per
        lines += [
            "",
            f"- {name}: one ADMM iteration {per / 1e3:.1f} k instructions, the fixed part "
            f"(problem, setup, warm start, step_with_plan) {fixed / 1e3:.0f} k: the bound at K "
            f"iterations is {fixed / 1e3:.0f} k + K x {per / 1e3:.1f} k",
        ]
    return "\n".join(lines)


def main() -> None:
    """Print every case's table (and with --previous the replaced runs') and the verdicts."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", nargs="?", type=Path, default=DEFAULT)
    ap.add_argument("--previous", action="store_true", help="also the replaced runs' tables")
    ap.add_argument("--cases", default="", help="only these cases (comma-separated)")
    ap.add_argument("--admm", action="store_true", help="the fixed-cost ADMM's table")
    ap.add_argument("--callgrind", type=Path, help="per-step counts (callgrind_admm.sh)")
    args = ap.parse_args()
    doc = json.loads(args.file.read_text())
    names = [c for c in args.cases.split(",") if c]
    if args.admm:
        cg = json.loads(args.callgrind.read_text()) if args.callgrind else {}
        for case in doc["cases"]:
            if not names or case["case"] in names:
                print(admm_table(case, cg))
                print()
        return
    print(f"(us; timer {doc['timer_ns']} ns)\n")
    groups = [doc["cases"]] + ([doc.get("previous", [])] if args.previous else [])
    for group in groups:
        for case in group:
            if not names or case["case"] in names:
                print(table(case, doc))
                print()


if __name__ == "__main__":
    main()
