"""Print the solver comparison's table (docs/beyond.md) from benches/results/qp_compare.json.

Usage: ``python benches/python/qp_compare_table.py [FILE]``. One markdown table per case: each
solver's median and worst step [us] (the whole governor step; the worst is the largest per-sample
minimum over the cycles), the library call alone, iterations, closed-loop settling at sample
resolution and its ratio to the bound, unsolved samples, and the agreement with the tight
reference (objective gap, applied force).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "benches" / "results" / "qp_compare.json"


def _us(v: Any) -> str:
    """ns as us with 3 significant figures ("-" when absent)."""
    if v is None or v != v:  # None or NaN
        return "-"
    us = float(v) / 1e3
    return f"{us:.3g}" if us < 1e4 else f"{us:,.0f}"


def _ms(v: Any) -> str:
    return "never" if v is None else f"{1e3 * float(v):.0f}"


def table(case: dict[str, Any]) -> str:
    """The markdown table of one case."""
    bound = case["time_optimal_s"]
    lines = [
        f"**{case['case']}** ({case['limits']}; bound {1e3 * bound:.2f} ms; "
        f"{case['samples']} samples)",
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
    return "\n".join(lines)


def main() -> None:
    """Print every case's table and the run's settings."""
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT
    doc = json.loads(path.read_text())
    print(
        f"(us; {doc['cycles']} cycles per library, {doc['own_cycles']} for the own solver; "
        f"timer {doc['timer_ns']} ns)\n"
    )
    for case in doc["cases"]:
        print(table(case))
        print()


if __name__ == "__main__":
    main()
