"""The cost side of the command governor's design (issue 11's 20 us bar): for each candidate
design and iteration budget, the settling against the bound on every case of
``scripts/command_ratios.py`` (11 cases, with the uncertified samples and the largest excess),
and, with ``--latency-bin``, the per-step instruction counts of the design's own governed
100 N impulse response at 1 ms and 0.1 ms (callgrind, one profile per step, the latency
bench's ``paper_command_rt`` / ``paper_command_rt_10khz`` replaying the candidate's export),
beside the data-independent bound of the bounds solver's cost model (:func:`work_bound`).

Usage::

    python scripts/command_design_sweep.py --candidates '{"ones4": {"block_ones": 4}}' \\
        --budgets 5,10 [--cases default,du_max_2N] [--latency-bin BIN] [--out FILE.jsonl]
    python scripts/command_design_sweep.py --table FILE.jsonl   # the Markdown table

``BIN``: the latency benchmark binary (``cargo bench -p refgov-benches --bench latency
--no-run``; ``ls -t target/release/deps/latency-* | grep -v '\\.d$' | head -1``). One line of
JSON per candidate and budget goes to ``--out`` (appended), so a sweep can be resumed and
tabulated later (docs/beyond.md, "A design for the 20 us budget").
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from refgov.work import (  # noqa: F401  (the model's names, as the sweep's users had them)
    FIX_ROUNDS,
    KERNELS_AT,
    MAX_CROSSINGS,
    MAX_PIECES,
    MAX_SWITCHING,
    PATH_EVALS,
    carry_cost,
    is_bound,
    line_fixed_cost,
    line_point_cost,
    mirrored,
    packed_extents,
    shrink_rounds_cost,
    simple_bounds,
    update_cost,
    work_bound,
)

ROOT = Path(__file__).resolve().parents[1]


def _load(path: Path, name: str) -> Any:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


ratios = _load(ROOT / "scripts" / "command_ratios.py", "command_ratios")
export = _load(ROOT / "benches" / "python" / "export_bench_data.py", "export_bench_data")

#: The other stages of tests/test_study.py (``--cases study``): name: (paper_loop kwargs,
#: impulse [N], u_lim [N]); the study asserts 1.2x of each one's bound at both budgets.
STUDY_CASES = {
    "study_mass50": ({"mass": 50.0}, 100.0, 6.0),
    "study_mass3": ({"mass": 3.0}, 100.0, 6.0),
    "study_pid20": ({"pole_hz": 20.0}, 100.0, 6.0),
    "study_pid6": ({"pole_hz": 6.0}, 100.0, 6.0),
    "study_300N": ({}, 300.0, 6.0),
    "study_40N": ({}, 40.0, 6.0),
    "study_-100N": ({}, -100.0, 6.0),
    "study_ulim3": ({}, 100.0, 3.0),
    "study_ulim10": ({}, 100.0, 10.0),
    "study_5kg_20Hz_4N": ({"mass": 5.0, "pole_hz": 20.0}, 100.0, 4.0),
}
for _k, (_loop, _imp, _ul) in STUDY_CASES.items():
    ratios.CASES[_k] = (_loop, _imp, _ul, {}, 1e-3, 1)


def callgrind_steps(bin_path: str, case: str, json_flag: str, json_file: Path, n: int) -> list:
    """Instructions of each of ``n`` replayed steps of ``case`` (one callgrind profile per
    step, ``--dump-after`` the bench's ``callgrind_one_step``)."""
    with tempfile.TemporaryDirectory(prefix="cg-sweep-") as tmp:
        cmd = [
            "valgrind",
            "--tool=callgrind",
            "--toggle-collect=*callgrind_one_step*",
            "--dump-after=latency::callgrind_one_step",
            f"--callgrind-out-file={tmp}/cg.out",
            str(Path(bin_path).resolve()),
            "--callgrind-one",
            str(n),
            "--case",
            case,
            json_flag,
            str(json_file),
        ]
        subprocess.run(cmd, check=True, cwd=ROOT / "benches", capture_output=True)
        counts = []
        for f in Path(tmp).glob("cg.out.*"):
            part = int(f.name.rsplit(".", 1)[1])
            m = re.search(r"^totals:\s+(\d+)", f.read_text(), re.M)
            if m and int(m.group(1)) > 0:
                counts.append((part, int(m.group(1))))
        counts.sort()
        return [c for _, c in counts]


def cost(bin_path: str, design_kw: dict[str, Any], budget: int) -> dict[str, Any]:
    """Per-step callgrind counts of the design's own replay at 1 ms and 0.1 ms (budget
    ``budget``) and the work bound at that size."""
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="sweep-export-") as tmp:
        for key, case, flag, n, kw, cert in (
            ("1khz", "paper_command_rt", "--command-json", 600, {}, 9.6e3),
            (
                "10khz",
                "paper_command_rt_10khz",
                "--command-10khz-json",
                1000,
                {"ts": 1e-4, "impulse_samples": 10, "time_based": True},
                44.7e3,
            ),
        ):
            data = export.command_data(
                n,
                with_check=True,
                design_kw=design_kw,
                budgets={"rt": budget, "full": 60},
                **kw,
            )
            path = Path(tmp) / f"{key}.json"
            path.write_text(json.dumps(data, separators=(",", ":")) + "\n")
            steps = np.asarray(callgrind_steps(bin_path, case, flag, path, n))
            solve_rows = len(data["b0"]) - simple_bounds(data)
            ext = packed_extents(np.asarray(data["a"])[~is_bound(data)])
            bound = work_bound(solve_rows, data["nz"], budget, cert, extents=ext)
            prim = solve_rows - mirrored(data)
            bound6 = work_bound(solve_rows, data["nz"], budget, cert, primaries=prim)
            out[key] = {
                "nz": data["nz"],
                "rows": data["rows"],
                "solve_rows": solve_rows,
                "steps": len(steps),
                "median": float(np.median(steps)) if len(steps) else None,
                "worst": int(steps.max()) if len(steps) else None,
                "worst_sample": int(steps.argmax()) if len(steps) else None,
                "bound": bound["bound"],
                "primaries": prim,
                "bound_pass6": bound6["bound"],
            }
    return out


def table(path: Path) -> str:
    """Markdown table of a sweep's JSON lines."""
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    head = (
        "| candidate | it. | nz | rows (solve) | 1 ms median / worst | 0.1 ms median / worst "
        "| bound 1 ms / 0.1 ms | worst ratio (case) | uncert. | excess |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        rat = r["ratios"]
        worst_case = max(rat, key=lambda c: np.inf if rat[c] is None else rat[c])
        wr = rat.get(worst_case)
        c1, c10 = r.get("cost", {}).get("1khz"), r.get("cost", {}).get("10khz")

        def k(v: float | None) -> str:
            return "-" if v is None else f"{v / 1e3:,.0f} k"

        cst = (
            f"{k(c1['median'])} / {k(c1['worst'])}" if c1 else "-",
            f"{k(c10['median'])} / {k(c10['worst'])}" if c10 else "-",
            f"{k(c1['bound'])} / {k(c10['bound'])}" if c1 and c10 else "-",
        )
        lines.append(
            f"| {r['name']} | {r['budget']} | {r['nz']} | {r['rows']} ({r['solve_rows']}) | "
            f"{cst[0]} | {cst[1]} | {cst[2]} | "
            f"{'not settled' if wr is None else f'{wr:.4f}'} ({worst_case}) | "
            f"{r['uncertified']} | {r['excess']:.1e} |"
        )
    return "\n".join(lines)


def main() -> None:
    """Runs the candidates (or prints the table of a sweep file)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", default='{"default": {}}', help="name: design kw (JSON)")
    ap.add_argument("--budgets", default="10", help="Newton iteration budgets")
    ap.add_argument(
        "--cases",
        default=",".join(k for k in ratios.CASES if k not in STUDY_CASES),
        help="comma list of scripts/command_ratios.py's cases, or 'study' (tests/test_study.py)",
    )
    ap.add_argument("--latency-bin", default=None, help="latency bench binary (callgrind)")
    ap.add_argument("--out", type=Path, default=None, help="JSON lines appended here")
    ap.add_argument("--table", type=Path, default=None, help="print the table of a sweep file")
    args = ap.parse_args()
    if args.table:
        print(table(args.table))
        return
    budgets = [int(b) for b in args.budgets.split(",")]
    if args.cases == "study":
        args.cases = ",".join(STUDY_CASES)
    for name, kw in json.loads(args.candidates).items():
        per_budget: dict[int, dict[str, Any]] = {
            b: {
                "name": name,
                "design": kw,
                "budget": b,
                "ratios": {},
                "uncertified": 0,
                "excess": 0.0,
            }
            for b in budgets
        }
        for case in args.cases.split(","):
            for r in ratios.run_case(case, budgets, kw):
                rec = per_budget[r["budget"]]
                rec["ratios"][case] = r["ratio"]
                rec["uncertified"] += r["uncertified"]
                rec["excess"] = max(rec["excess"], r["excess"])
                if "nz" not in rec or case == "default":
                    rec["nz"], rec["rows"] = r["nz"], r["rows"]
        for b, rec in per_budget.items():
            rec.setdefault("nz", None)
            rec.setdefault("rows", None)
            if args.latency_bin:
                rec["cost"] = cost(args.latency_bin, kw, b)
                rec["solve_rows"] = rec["cost"]["1khz"]["solve_rows"]
            else:
                rec["solve_rows"] = None
            vals = [v for v in rec["ratios"].values()]
            worst = None if any(v is None for v in vals) else max(vals)
            print(
                f"{name} it {b}: nz {rec['nz']} rows {rec['rows']} worst ratio {worst} "
                f"uncert {rec['uncertified']} excess {rec['excess']:.1e} "
                + (
                    f"cost 1k {rec['cost']['1khz']['worst']} 10k {rec['cost']['10khz']['worst']}"
                    f" bound {rec['cost']['1khz']['bound']:.0f}"
                    if "cost" in rec
                    else ""
                )
                + " "
                + " ".join(
                    f"{c}={v if v is None else round(v, 4)}" for c, v in rec["ratios"].items()
                ),
                flush=True,
            )
            if args.out:
                with args.out.open("a") as fh:
                    fh.write(json.dumps(rec) + "\n")


if __name__ == "__main__":
    main()
