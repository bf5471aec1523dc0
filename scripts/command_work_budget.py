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

``fixed-worst``: drives the paths of the fixed part the replays never take, on purpose, and
measures each part by callgrind against :func:`refgov.work.fixed_bound`'s part. From the
export's ``rt`` run it builds one sequence of states (each step's scenario named): the replay,
kicks (a replayed state, then that state moved by a random vector of 1e-5 to 30 times the
run's per-state scale: the plan certified a sample before fails, the shifted one is checked,
the fallback decides, the terminal groups' bounds fail and the rows are scanned), states far
outside (1 to 1000 times the scale, every sample: no plan held, the fallback and its braking
test), huge valid states (1e149, then a replayed one: the objective at the warm start
overflows and is evaluated again from zero) and invalid ones (1e200, beyond the
input limit; the bench's JSON has no NaN, and a NaN state takes the same test), and replays
it at work budget 0 (no iteration runs: the solver's plan is the warm start) and at the run's
own budget (the real-time setting's, the whole step against ``rt_step_bound``; the replay
long enough for the solve's rebuild of the Newton matrix, after 4096 updates). Per part
(``form``, the objective passes, the two checks, the braking test, the rest of ``choose``, the
rest of the step outside the iterations: the deadline update, the warm start, the solve's
setup and its rebuild of the Newton matrix) the largest inclusive count over every step
against its bound.

Usage::

    python scripts/command_work_budget.py fixed-worst --bin BIN --case paper_command_rt \
        [--command-json FILE] [--steps-per-scenario 40]
    python scripts/command_work_budget.py check --bin BIN --case paper_command_rt \\
        [--budget N] [--command-json FILE] [--steps 600]
    python scripts/command_work_budget.py fixed --bin BIN --case paper_command_rt_10khz

``BIN``: the latency benchmark binary (``cargo bench -p refgov-benches --bench latency
--no-run``; ``ls -t target/release/deps/latency-* | grep -v '\\.d$' | head -1``).
docs/beyond.md, "The work budget (issue 11, ninth pass)".
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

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


def _annotate(f: Path) -> str:
    """``callgrind_annotate``'s inclusive listing of one profile."""
    return subprocess.run(
        ["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(f)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout


def _inclusive(f: Path) -> dict[str, int]:
    """Inclusive instructions per kind's kernels in one profile (``callgrind_annotate``)."""
    out = _annotate(f)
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


#: The fixed part's functions callgrind counts per step (inclusive), by part.
FIXED_FUNCS = {
    "form": ("CommandGovernor::form",),
    "evaluate": ("Newton::evaluate",),
    "choose": ("CommandGovernor::choose",),
    "checks": ("Certifier::check_plan", "Certifier::check_shifted"),
    "check_shifted": ("Certifier::check_shifted",),
    "terminal": ("Certifier::terminal_interval",),
    "brake": ("Certifier::stops_after",),
    "iterations": ("Newton::bounds_iterations",),
}

#: ``fixed-worst``'s scenarios in sequence order: (name, steps as a multiple of
#: ``--steps-per-scenario``).
SCENARIOS = (("replay", 6), ("kick", 2), ("far", 1), ("huge", 1), ("invalid", 1))


def _inclusive_of(f: Path, funcs: dict[str, tuple[str, ...]]) -> dict[str, int]:
    """Inclusive instructions of ``funcs``' functions in one profile, per part (summed)."""
    out = _annotate(f)
    return {part: sum(_largest(out, n) for n in names) for part, names in funcs.items()}


def _largest(annotate: str, name: str) -> int:
    """A function's inclusive count in ``callgrind_annotate --inclusive=yes`` output: the
    largest of its entries. It is listed once per source file its code comes from (its own
    file, and the library files of what was inlined into it: iterators, arithmetic), and once
    more under its own file with the whole of it (an entry that callgrind_annotate prints
    without the object); the whole is the largest."""
    best = 0
    for line in annotate.splitlines():
        m = re.match(r"\s*([\d,]+)\s+\([^)]*\)\s+\S*?:(\S+)(\s|$)", line)
        if m and m.group(2).endswith("::" + name):
            best = max(best, int(m.group(1).replace(",", "")))
    return best


def worst_states(states: np.ndarray, per: int, seed: int = 11) -> tuple[np.ndarray, list[str]]:
    """The ``fixed-worst`` sequence from a run's ``states`` (samples x n): per scenario of
    :data:`SCENARIOS` its states and, per step, the scenario's name."""
    rng = np.random.default_rng(seed)
    n = states.shape[1]
    scale = np.maximum(np.abs(states).max(axis=0), 1e-12)
    seq: list[np.ndarray] = []
    names: list[str] = []
    for name, mult in SCENARIOS:
        k = per * mult
        if name == "replay":
            rows = [states[j % len(states)] for j in range(k)]
        elif name == "kick":
            # A replayed state (its plan certified), then the same state moved: magnitudes
            # log-uniform over 1e-5 .. 30 times the scale, random directions.
            rows = []
            for j in range(k // 2):
                x = states[(7 * j) % len(states)]
                mag = 10.0 ** rng.uniform(-5.0, np.log10(30.0))
                rows += [x, x + mag * scale * rng.standard_normal(n)]
        elif name == "far":
            mags = 10.0 ** rng.uniform(0.0, 3.0, size=(k, 1))
            rows = list(mags * scale * rng.choice([-1.0, 1.0], size=(k, n)))
        elif name == "huge":
            rows = []
            for j in range(k // 2):
                # Within the input limit (1e150): the rows' excesses overflow, so the warm
                # start's objective is not finite and is evaluated again from zero.
                rows += [1e149 * rng.choice([-1.0, 1.0], size=n), states[j]]
        else:  # invalid: beyond the input limit
            rows = [np.full(n, 1e200) * rng.choice([-1.0, 1.0], size=n) for _ in range(k)]
        seq += rows
        names += [name] * len(rows)
    return np.array(seq), names


def fixed_worst(bin_path: str, case: str, export: Path, per: int) -> dict[str, dict[str, float]]:
    """Drives the fixed part's paths (:func:`worst_states`) at work budget 0 and at the
    ``rt`` run's own budget, and prints per part the largest count over every step against
    :func:`refgov.work.fixed_bound`'s part, and the whole step against ``fixed + budget``.
    Returns, per budget, the largest count per part."""
    from refgov.work import design_dims, dims_fixed_bound

    data = json.loads(export.read_text())
    run = data["budgets"]["rt"]
    budget = run.get("work_budget")
    states, names = worst_states(np.asarray(run["states"], dtype=float), per)
    fb = dims_fixed_bound(design_dims(data))
    bound = {
        "form": fb["form"],
        "evaluate": fb["evaluate"],
        "checks": fb["checks"],
        "brake": fb["brake"],
        "choose_rest": fb["copies"],
        "rest": fb["deadline"] + fb["warm_start"] + fb.get("setup", 0.0) + fb.get("rebuild", 0.0),
        "fixed": fb["fixed"],
    }
    out: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="cg-fixed-worst-") as tmp:
        crafted = dict(data)
        crafted["budgets"] = {
            "rt": {
                **run,
                "states": states.tolist(),
                "r": [0.0] * len(states),
                "iterations": [0] * len(states),
                "u": [0.0] * len(states),
                "status": [0] * len(states),
                "guarantee": [0] * len(states),
            }
        }
        path = Path(tmp) / "worst.json"
        path.write_text(json.dumps(crafted))
        json_arg = "--command-10khz-json" if "10khz" in case else "--command-json"
        for b in (0, budget if budget is not None else 4294967295):
            cg = Path(tmp) / f"b{b}"
            cg.mkdir()
            extra = [json_arg, str(path), "--work-budget", str(b)]
            _run(bin_path, case, len(states), "*callgrind_one_step*", extra, str(cg))
            profiles = _profiles(str(cg))[: len(states)]
            worst: dict[str, float] = {}
            where: dict[str, str] = {}
            for step, f in enumerate(profiles):
                inc = _inclusive_of(f, FIXED_FUNCS)
                total = _total(f)
                parts = {
                    "form": inc["form"],
                    "evaluate": inc["evaluate"],
                    "checks": inc["checks"],
                    "brake": inc["brake"],
                    "choose_rest": inc["choose"] - inc["checks"] - inc["brake"],
                    "rest": total
                    - inc["iterations"]
                    - inc["form"]
                    - inc["evaluate"]
                    - inc["choose"],
                    "fixed": total - inc["iterations"],
                    "terminal": inc["terminal"],
                    "check_shifted": inc["check_shifted"],
                    "step": total,
                }
                for k, v in parts.items():
                    if v > worst.get(k, -1):
                        worst[k], where[k] = float(v), f"{names[step]} {step}"
            out[str(b)] = worst
            print(f"{case} {export.name}: {len(profiles)} steps at work budget {b}")
            for k, v in worst.items():
                lim = bound.get(k)
                if k == "step":
                    lim = fb["fixed"] + b
                ratio = f"bound {lim:9.0f}  bound / measured {lim / v:6.2f}" if lim and v else ""
                print(f"  {k:13s} largest {v:9.0f} ({where[k]:12s}) {ratio}")
    return out


def main() -> None:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("check", "fixed", "fixed-worst"))
    ap.add_argument("--bin", required=True, help="latency bench binary")
    ap.add_argument("--case", default="paper_command_rt")
    ap.add_argument("--steps", type=int, default=None, help="default: one cycle")
    ap.add_argument("--budget", type=int, default=None, help="work budget (default: the run's)")
    ap.add_argument("--command-json", default=None)
    ap.add_argument("--command-10khz-json", default=None)
    ap.add_argument(
        "--steps-per-scenario", type=int, default=40, help="fixed-worst: steps per scenario"
    )
    args = ap.parse_args()
    steps = args.steps or (1000 if "10khz" in args.case else 600)
    json_args: list[str] = []
    if args.command_json:
        json_args += ["--command-json", str(Path(args.command_json).resolve())]
    if args.command_10khz_json:
        json_args += ["--command-10khz-json", str(Path(args.command_10khz_json).resolve())]
    if args.what == "fixed-worst":
        export = args.command_10khz_json if "10khz" in args.case else args.command_json
        default = "command_10khz.json" if "10khz" in args.case else "command.json"
        path = Path(export) if export else ROOT / "benches" / "data" / default
        fixed_worst(args.bin, args.case, path, args.steps_per_scenario)
        return
    if args.what == "check":
        check(args.bin, args.case, steps, args.budget, json_args)
    else:
        fixed(args.bin, args.case, steps, args.budget or 0, json_args)


if __name__ == "__main__":
    main()
