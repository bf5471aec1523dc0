"""The bounds solver's work budget (issue 11, ninth pass): its charges against callgrind.

``check``: replays a latency-bench command case under callgrind with collection on the
solver's iterations only (``--toggle-collect='*bounds_iterations*'``: every instruction the
work budget pays for) and one profile per step, beside the bench's ``--work-log`` (each step's
charged work by kind). Prints, per step, the iterations' instructions against the charged
total (the steps over it: must be 0), and per kind the largest ratio of a step's callgrind
instructions in that kernel to its charge (inclusive, ``callgrind_annotate``).

``fixed``: the step's work outside the iterations (form, the two objective passes, the
deadline, the certification, the warm start): per step the whole step's instructions less
the iterations' at a work budget (``--budget``, default 0: no kernel of the iterations runs)
[instructions], its largest over the replay.

Usage::

    python scripts/command_work_budget.py check --bin BIN --case paper_command_rt \\
        [--budget N] [--command-json FILE] [--steps 600]
    python scripts/command_work_budget.py fixed --bin BIN --case paper_command_rt_10khz

``BIN``: the latency benchmark binary (``cargo bench -p refgov-benches --bench latency
--no-run``; ``ls -t target/release/deps/latency-* | grep -v '\\.d$' | head -1``).
docs/beyond.md, "The work budget (issue 11, ninth pass)".
"""

from __future__ import annotations

import argparse
import re
import subprocess
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The charged kinds (``CommandGovernor::work_charged``'s order) and the kernels callgrind
#: counts for each (``iteration``: the rest of ``bounds_iterations``).
KINDS = ("iteration", "gradient", "sync", "factor", "solve", "path")
KERNELS = {
    "gradient": ("Newton::gradient",),
    "sync": ("Newton::sync_newton_matrix", "Newton::rebuild_newton_matrix"),
    "factor": ("Newton::factor_reduced",),
    "solve": ("Newton::solve_reduced",),
    "path": ("Newton::path_search",),
}


def _run(bin_path: str, case: str, steps: int, toggle: str, extra: list[str], tmp: str) -> None:
    """One callgrind run of ``steps`` replayed steps, one profile per step into ``tmp``."""
    cmd = [
        "valgrind",
        "--tool=callgrind",
        f"--toggle-collect={toggle}",
        "--dump-after=latency::callgrind_one_step",
        f"--callgrind-out-file={tmp}/cg.out",
        str(Path(bin_path).resolve()),
        "--callgrind-one",
        str(steps),
        "--case",
        case,
        *extra,
    ]
    subprocess.run(cmd, check=True, cwd=ROOT / "benches", capture_output=True)


def _profiles(tmp: str) -> list[Path]:
    """The per-step profiles in step order (the last one, after the final dump, dropped)."""
    files = [f for f in Path(tmp).glob("cg.out.*") if f.name.rsplit(".", 1)[1].isdigit()]
    return sorted(files, key=lambda f: int(f.name.rsplit(".", 1)[1]))


def _total(f: Path) -> int:
    m = re.search(r"^totals:\s+(\d+)", f.read_text(), re.M)
    return int(m.group(1)) if m else 0


def _inclusive(f: Path) -> dict[str, int]:
    """Inclusive instructions per kind's kernels in one profile (``callgrind_annotate``)."""
    out = subprocess.run(
        ["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(f)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    got = dict.fromkeys(KERNELS, 0)
    for line in out.splitlines():
        # `file:function [object]`: the function's own frame, inclusive (the entries without
        # an object are its inlined parts, already in it).
        m = re.match(r"\s*([\d,]+)\s+\([^)]*\)\s+([^:\s]*):(\S+)\s+\[", line)
        if not m:
            continue
        ir, fn = int(m.group(1).replace(",", "")), m.group(3)
        for kind, names in KERNELS.items():
            if any(fn.endswith("::" + n) for n in names):
                got[kind] += ir
    return got


def check(
    bin_path: str, case: str, steps: int, budget: int | None, json_args: list[str]
) -> dict[str, float]:
    """Per step: the iterations' instructions against the charged total; per kind: the
    largest ratio of callgrind to charge over the steps. Returns the summary."""
    extra = list(json_args)
    if budget is not None:
        extra += ["--work-budget", str(budget)]
    with tempfile.TemporaryDirectory(prefix="cg-work-") as tmp:
        log = Path(tmp) / "work.log"
        _run(bin_path, case, steps, "*bounds_iterations*", [*extra, "--work-log", str(log)], tmp)
        charged = [[int(v) for v in ln.split()] for ln in log.read_text().splitlines()]
        profiles = _profiles(tmp)[: len(charged)]
        totals = [_total(f) for f in profiles]
        pairs = list(zip(totals, charged, strict=True))
        over = [(k, t, sum(c)) for k, (t, c) in enumerate(pairs) if t > sum(c)]
        ratio = [t / sum(c) for t, c in zip(totals, charged, strict=True) if sum(c) > 0]
        worst_kind = dict.fromkeys(KINDS, 0.0)
        worst_step = dict.fromkeys(KINDS, -1)
        for step, (f, t, c) in enumerate(zip(profiles, totals, charged, strict=True)):
            if t == 0:
                continue
            inc = _inclusive(f)
            inc["iteration"] = t - sum(inc.values())
            # The iteration's kind also pays the free-variable counts charged with `factor`:
            # compare the two together there.
            for kind, cost in zip(KINDS, c, strict=True):
                if cost > 0 and inc[kind] / cost > worst_kind[kind]:
                    worst_kind[kind], worst_step[kind] = inc[kind] / cost, step
    out = {
        "steps": float(len(totals)),
        "steps_over": float(len(over)),
        "worst_ratio": max(ratio, default=0.0),
        "worst_iterations_ir": float(max(totals, default=0)),
        "worst_charged": float(max((sum(c) for c in charged), default=0)),
        **{f"ratio_{k}": v for k, v in worst_kind.items()},
    }
    print(f"{case} (budget {budget if budget is not None else 'none'}): {len(totals)} steps, ")
    print(
        f"  steps whose iterations' instructions exceed their charge: {len(over)} {over[:5]}\n"
        f"  largest callgrind / charged per step {out['worst_ratio']:.3f}, "
        f"worst iterations {out['worst_iterations_ir']:.0f}, worst charged "
        f"{out['worst_charged']:.0f}"
    )
    for k in KINDS:
        print(
            f"  {k:10s} largest callgrind / charge in a step {worst_kind[k]:.3f} "
            f"(step {worst_step[k]})"
        )
    return out


def fixed(bin_path: str, case: str, steps: int, budget: int, json_args: list[str]) -> int:
    """The largest work of a step outside its iterations at work budget ``budget``: the whole
    step's instructions less the iterations' (two callgrind runs of the same replay)
    [instructions]."""
    extra = [*json_args, "--work-budget", str(budget)]
    runs = []
    for toggle in ("*callgrind_one_step*", "*bounds_iterations*"):
        with tempfile.TemporaryDirectory(prefix="cg-fixed-") as tmp:
            _run(bin_path, case, steps, toggle, extra, tmp)
            runs.append([_total(f) for f in _profiles(tmp)][:steps])
    outside = sorted(t - i for t, i in zip(*runs, strict=True))
    print(
        f"{case} (budget {budget}): outside the iterations median {outside[len(outside) // 2]}, "
        f"worst {outside[-1]}; whole step worst {max(runs[0])} instructions"
    )
    return outside[-1]


def main() -> None:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("check", "fixed"))
    ap.add_argument("--bin", required=True, help="latency bench binary")
    ap.add_argument("--case", default="paper_command_rt")
    ap.add_argument("--steps", type=int, default=None, help="default: one cycle")
    ap.add_argument("--budget", type=int, default=None, help="work budget (default: the run's)")
    ap.add_argument("--command-json", default=None)
    ap.add_argument("--command-10khz-json", default=None)
    args = ap.parse_args()
    steps = args.steps or (1000 if "10khz" in args.case else 600)
    json_args: list[str] = []
    if args.command_json:
        json_args += ["--command-json", str(Path(args.command_json).resolve())]
    if args.command_10khz_json:
        json_args += ["--command-10khz-json", str(Path(args.command_10khz_json).resolve())]
    if args.what == "check":
        check(args.bin, args.case, steps, args.budget, json_args)
    else:
        fixed(args.bin, args.case, steps, args.budget or 0, json_args)


if __name__ == "__main__":
    main()
