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

#: Callgrind instructions per call of the bounds solver's kernels on the default design
#: (docs/beyond.md, "The bounds solver's cost model and its fixed caps": R = 162 rows in the
#: solve, nz = 21), with the size each scales with (the worst case: every row active and
#: switching, every cap reached).
KERNELS_AT = {"rows": 162, "nz": 21}

#: The bounds solver's caps per iteration (crates/refgov-core/src/command/newton.rs, the
#: constants of the same names; docs/beyond.md, "The capped iteration and its bound").
FIX_ROUNDS, MAX_PIECES, PATH_EVALS, MAX_SWITCHING = 5, 3, 8, 48
MAX_CROSSINGS = MAX_PIECES - 1


def line_point_cost(n: int) -> float:
    """Instructions of one line evaluation over ``n`` switching rows (``line_point``,
    callgrind, 100 calls each at n = 0, 48 and 160: 92 + 16.3 n)."""
    return 92.0 + 16.3 * n


def update_cost(entries: int) -> float:
    """Instructions of one rank-one update of the packed Newton matrix over ``entries`` entries
    of its triangle (``sync_newton_matrix``'s axpy: 0.4 k for the full 231 at nz 21)."""
    return 40.0 + 1.6 * entries


def line_fixed_cost(rows: int) -> float:
    """Instructions of one classification pass of the path search (``line_fixed``) over
    ``rows`` rows, its worst case (callgrind, 100 calls at 160 rows: every row switching and
    112 of them past the cap, 7.3 k with the test of four rows at a time in front of the
    classification, newton.rs test ``line_fixed_worst_case``; 6.9 k before it)."""
    return 100.0 + 45.0 * rows


def packed_extents(a: np.ndarray) -> list[int]:
    """Per row of ``a`` (rows x nz), the entries of the packed triangle its rank-one update
    touches (rows and columns first..last of its nonzero entries: newton.rs ``extent``)."""
    out = []
    for row in np.asarray(a):
        nzi = np.flatnonzero(row)
        if nzi.size == 0:
            out.append(0)
            continue
        first, last = int(nzi[0]), int(nzi[-1])
        out.append((last + 1) * (last + 2) // 2 - first * (first + 1) // 2)
    return out


def _delete_cost(k: int, p: int) -> int:
    """newton.rs ``delete_cost``: deleting position p of a k x k factor (fitted to callgrind)."""
    r = max(k - (p + 1), 0)
    return 50 + 100 * r + 11 * r * r + r * p


def _refactor_cost(first: int, k: int) -> int:
    """newton.rs ``refactor_cost``: factoring rows first..k, gathers included (fitted)."""
    return sum((9 * i * i) // 4 + 47 * i + 86 for i in range(first, k))


def shrink_rounds_cost(nz: int, rounds: int, margin: float = 1.05) -> float:
    """The worst total of ``rounds`` shrinking fixed-set rounds from a factor of size ``nz``
    [instructions]: each removes m >= 1 variables at the factor's front (where both options
    cost most: deletions of r = k - m rows below, or the refactor from row 0), takes the cheaper
    of the two estimates (as ``shrink_factor`` does; ``margin`` for their fit) and solves at the
    new size (forward + backward, 3.9 k at 21, by k^2); a maximum over the removed counts by
    dynamic programming over the factor size (docs/beyond.md, "The fixed-set rounds on one
    factor": 60 k for 7 rounds at nz 21, this recursion 58.6 k with margin 1)."""
    memo: dict[tuple[int, int], float] = {}

    def worst(r: int, k: int) -> float:
        if r == 0 or k == 0:
            return 0.0
        if (r, k) not in memo:
            best = 0.0
            for m in range(1, k + 1):
                n = k - m
                dele = sum(_delete_cost(k - (m - 1 - p), p) for p in range(m))
                cost = margin * min(dele, _refactor_cost(0, n)) + 3.9e3 * (n / 21) ** 2
                best = max(best, cost + worst(r - 1, n))
            memo[(r, k)] = best
        return memo[(r, k)]

    return worst(rounds, nz)


def carry_cost(nz: int) -> float:
    """Instructions of the bounds solver's carried set per iteration, its worst case
    (newton.rs ``next_carry``, its charge ``150 + 20 nz + held (40 + 24 k)`` with ``held`` of
    the ``nz`` variables held at a bound and ``k = nz - held`` free, maximized over ``held``;
    docs/beyond.md, "Fewer fixed-set rounds (issue 11, tenth pass)")."""
    return float(max(150 + 20 * nz + h * (40 + 24 * (nz - h)) for h in range(nz + 1)))


def work_bound(
    rows: int,
    nz: int,
    max_iter: int,
    certify: float = 9.6e3,
    primaries: int | None = None,
    caps: dict[str, int] | None = None,
    extents: list[int] | None = None,
) -> dict[str, float]:
    """The bounds solver's data-independent instruction bound per step [instructions], scaled
    from the per-call figures at the default design's size (:data:`KERNELS_AT`) with each
    kernel's own dimension: ``form + 2 evaluate + certification + max_iter x [gradient + sync +
    rounds + path + MAX_PIECES (line_fixed + 2 line_point) + MAX_CROSSINGS crossings +
    PATH_EVALS line_point + carry]``, every line evaluation over at most ``MAX_SWITCHING`` rows
    (docs/beyond.md, "The capped iteration and its bound (issue 11, eighth pass)").

    ``rows``: rows of the solve (the design's rows less its simple |u| bounds), ``certify``:
    the certification's fixed cost (9.6 k at 1 ms, 44.7 k at 0.1 ms, measured).
    ``primaries``: kept for the sweep files' ``bound_pass6`` (the sixth pass marked itself by
    it; the formula is the same): still one rank-one update per changed row (``rows``: a
    pair's rows share one packed outer product, not the update). The rounds: one
    factorization and solve from scratch (21.7 k at nz 21, by nz^2) and ``FIX_ROUNDS - 1``
    shrinking rounds (:func:`shrink_rounds_cost`). ``caps``: other values of the caps
    (``rounds``, ``pieces``, ``evals``, ``switching``, ``crossings``, and ``updates``, the
    rank-one updates per iteration, ``rows`` in the solver) for the comparison table of
    docs/beyond.md; the solver's own by default. ``extents``: per row of the solve, the packed
    entries its update touches (:func:`packed_extents`, fixed by the design's structure; the
    largest ``updates`` of them are paid); None: the full triangle for every row."""
    del primaries  # the same formula either way (see above)
    c = {
        "rounds": FIX_ROUNDS,
        "pieces": MAX_PIECES,
        "evals": PATH_EVALS,
        "switching": MAX_SWITCHING,
        "crossings": MAX_CROSSINGS,
        "updates": rows,
        **(caps or {}),
    }
    r0, n0 = KERNELS_AT["rows"], KERNELS_AT["nz"]
    rn = (rows * nz) / (r0 * n0)  # one pass over the rows
    sq = (nz**2) / (n0**2)
    rr = rows / r0
    lp = line_point_cost(min(c["switching"], rows))
    full = (nz * (nz + 1)) // 2
    ext = sorted(extents if extents is not None else [full] * rows, reverse=True)
    per_iter = {
        "gradient": 8.9e3 * rn,
        "sync": 5e3 * rr + sum(update_cost(e) for e in ext[: c["updates"]]),
        "rounds": 21.7e3 * sq + shrink_rounds_cost(nz, c["rounds"] - 1),
        "path": 6e3 * rn,
        "pieces": c["pieces"] * (line_fixed_cost(rows) + 2 * lp) + c["crossings"] * 1e3 * rr,
        "evals": c["evals"] * lp,
        "carry": carry_cost(nz),
    }
    fixed = 4.2e3 * rn + 2 * 10.2e3 * (rows * nz + nz * nz) / (r0 * n0 + n0 * n0) + certify
    it = sum(per_iter.values())
    return {"fixed": fixed, "per_iteration": it, "bound": fixed + max_iter * it, **per_iter}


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


def _is_bound(data: dict[str, Any]) -> np.ndarray:
    a, bx, br = np.asarray(data["a"]), np.asarray(data["bx"]), np.asarray(data["br"])
    one = np.sum(a != 0.0, axis=1) == 1
    return one & np.all(bx == 0.0, axis=1) & (br == 0.0)


def simple_bounds(data: dict[str, Any]) -> int:
    """Rows of an export that are simple bounds of one variable (no state or r* term): the
    bounds solver keeps them out of its row passes."""
    return int(np.sum(_is_bound(data)))


def mirrored(data: dict[str, Any]) -> int:
    """Rows of the solve (not simple bounds) whose ``a`` row is the exact negation of an
    earlier one's (the band's pairs; the sixth pass's solver shares their products and
    updates)."""
    a = np.asarray(data["a"])[~_is_bound(data)] + 0.0  # + 0.0: -0.0 as 0.0
    seen: set[bytes] = set()
    count = 0
    for row in a:
        if (0.0 - row).tobytes() in seen:
            count += 1
        seen.add(row.tobytes())
    return count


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
            ext = packed_extents(np.asarray(data["a"])[~_is_bound(data)])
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
