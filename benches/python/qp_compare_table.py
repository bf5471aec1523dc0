"""Print the solver comparison's table (docs/beyond.md) from benches/results/qp_compare.json.

Usage: ``python benches/python/qp_compare_table.py [FILE] [--previous] [--cases a,b]
[--callgrind FILE] [--admm]``. One
markdown table per case: each solver's median and worst step [us] (the whole governor step; the
worst is the largest per-sample minimum over the cycles), the library call alone, iterations,
closed-loop settling at sample resolution and its ratio to the bound, unsolved samples, and the
agreement with the tight reference (objective gap, applied force); then per own setting the
verdict of issue 11: the best library's worst sample among those that settle at the same sample,
over the own worst sample; last the summary of those verdicts, one row per case and own
setting. With ``--callgrind FILE`` (``benches/qp-compare/scripts/callgrind_libs.sh``) the
tables also give each solver's instructions per step (median / max, the step of the max) and
the verdicts the same ratio in instructions (the largest step of each: a stable figure where the
shared machine's wall clock is not). Each case carries the commit it ran on; with
``--previous`` also the earlier runs of replaced cases (``qp_compare --merge``).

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
    """s as whole ms, or to 0.1 ms when not whole (the 0.1 ms cases' sample resolution)."""
    if v is None:
        return "never"
    ms = 1e3 * float(v)
    return f"{ms:.0f}" if abs(ms - round(ms)) < 1e-6 else f"{ms:.1f}"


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


def _cg(cg: dict[str, Any] | None, case: dict[str, Any], r: dict[str, Any]) -> Any:
    """The callgrind entry of solver ``r`` on ``case`` (None when not counted)."""
    return (cg or {}).get(f"{case['case']}/{r['key']}")


def _k(v: float) -> str:
    """An instruction count in thousands."""
    return f"{v / 1e3:,.0f} k"


def _same_settling(case: dict[str, Any], own: dict[str, Any]) -> list[dict[str, Any]]:
    """The libraries whose closed loop settles at the own setting's sample."""
    settle = own["settling_samples_s"]
    libs = [r for r in case["results"] if r["max_iter"] is None]
    return [r for r in libs if settle is not None and r["settling_samples_s"] == settle]


def verdict(case: dict[str, Any], cg: dict[str, Any] | None = None) -> list[str]:
    """Per own setting: the libraries that settle at the same sample, the best of them at the
    worst sample, and own worst / that (issue 11's bar: >= 5x); with ``cg`` the same ratio of
    the largest steps' instruction counts."""
    results = case["results"]
    libs = [r for r in results if r["max_iter"] is None]
    out = []
    for own in (r for r in results if r["max_iter"] is not None):
        settle = own["settling_samples_s"]
        same = _same_settling(case, own)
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
            c_own, c_best = _cg(cg, case, own), _cg(cg, case, best)
            if c_own and c_best:
                line += (
                    f"; instructions at the largest step: own {_k(c_own['max'])} (step "
                    f"{c_own['max_step']}), {best['solver']} {_k(c_best['max'])} (step "
                    f"{c_best['max_step']}): **{c_best['max'] / c_own['max']:.1f}x**"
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


def table(
    case: dict[str, Any], doc: dict[str, Any] | None = None, cg: dict[str, Any] | None = None
) -> str:
    """The markdown table of one case (with ``cg``: and the instructions per step)."""
    extra = " instructions per step median / max (step) |" if cg else ""
    lines = [
        _header(case, doc or {}),
        "",
        "| solver | step median | step worst (sample) | library call median / worst | "
        "iterations median / max | settling [ms] (/ bound) | unsolved | objective gap max | "
        "max \\|du_0\\| [N] |" + extra,
        "|---|---|---|---|---|---|---|---|---|" + ("---|" if cg else ""),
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
            + (_ins(_cg(cg, case, r)) if cg else "")
        )
    lines.append("")
    lines.extend(verdict(case, cg))
    return "\n".join(lines)


def _ins(c: dict[str, Any] | None) -> str:
    """The instructions column of one solver ("-" when not counted)."""
    if c is None:
        return " - |"
    return f" {_k(c['median'])} / {_k(c['max'])} ({c['max_step']}) |"


def summary(cases: list[dict[str, Any]], cg: dict[str, Any] | None = None) -> str:
    """The verdicts of every case in one markdown table: per own setting, the best library at
    the same settling sample, the ratio of the worst samples (and of the largest steps'
    instructions with ``cg``) and whether issue 11's 5x bar holds."""
    lines = [
        "| case | budget | own worst [us] | own settling [ms] (/ bound) | libraries that settle "
        "the same | best of them, worst [us] | ratio | instructions own / best (ratio) | bar |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for case in cases:
        for own in (r for r in case["results"] if r["max_iter"] is not None):
            same = _same_settling(case, own)
            ratio = own["ratio_to_bound"]
            settle = _ms(own["settling_samples_s"]) + (f" ({ratio:.3f})" if ratio else "")
            budget = f"{own['max_iter']} it." + (" (real time)" if own["key"] == "own_rt" else "")
            row = f"| `{case['case']}` | {budget} | {_us(own['step_worst_ns'])} | {settle} | "
            if not same:
                libs = [r for r in case["results"] if r["max_iter"] is None]
                near = ", ".join(f"{r['solver']} {_ms(r['settling_samples_s'])}" for r in libs)
                lines.append(row + f"none ({near}) | - | - | - | **not at equal settling** |")
                continue
            best = min(same, key=lambda r: r["step_worst_ns"])
            x = best["step_worst_ns"] / own["step_worst_ns"]
            c_own, c_best = _cg(cg, case, own), _cg(cg, case, best)
            ins = "-"
            if c_own and c_best:
                x_ins = c_best["max"] / c_own["max"]
                ins = f"{_k(c_own['max'])} / {_k(c_best['max'])} ({x_ins:.1f}x)"
            names = ", ".join(r["solver"] for r in same)
            lines.append(
                row + f"{names} | {best['solver']} {_us(best['step_worst_ns'])} | **{x:.1f}x** | "
                f"{ins} | {'met' if x >= 5 else '**not met**'} |"
            )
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
    ap.add_argument(
        "--callgrind", type=Path, help="per-step counts (callgrind_libs.sh, callgrind_admm.sh)"
    )
    args = ap.parse_args()
    doc = json.loads(args.file.read_text())
    names = [c for c in args.cases.split(",") if c]
    cg = json.loads(args.callgrind.read_text()) if args.callgrind else None
    if args.admm:
        cg = cg or {}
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
                print(table(case, doc, cg))
                print()
    print(summary([c for c in doc["cases"] if not names or c["case"] in names], cg))


if __name__ == "__main__":
    main()
