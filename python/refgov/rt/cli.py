"""``refgov rt``: the loop in real time, its timing, the machine's floor measured in the same
run, faults, and the plain-Python baseline. ``refgov rt --design FILE`` runs a design bundle in
the standalone runner ``target/release/refgov-rt`` (no Python in the loop's process) and writes
the same report."""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from refgov.cli import _u_lim, add_limit_flags, split_u_lim
from refgov.rt.methods import METHODS, limits
from refgov.rt.pyloop import python_loop
from refgov.rt.runner import run
from refgov.rt.summary import _jsonable
from refgov.stage import StageParams


def add_parser(subparsers: Any) -> None:
    """``refgov rt``: the loop in real time, its timing, and the plain-Python baseline."""
    p = subparsers.add_parser(
        "rt",
        help="run the 1 ms real-time loop (Proposed 2 on the simulated stage) and time it",
        description=(
            "Runs the paper's Proposed 2 in the Rust 1 ms loop against the simulated "
            "linear-motor stage in real time (an impulse every --every s), then the same cycle "
            "as a plain Python loop, and reports wake-up latency, compute time, misses and the "
            "control summary of both. SI units."
        ),
    )
    p.add_argument("--seconds", type=float, default=10.0, help="real-time run length [s] (10)")
    p.add_argument("--json", type=Path, default=None, help="write the summary as JSON here")
    p.add_argument(
        "--method", choices=METHODS, default="proposed2", help="control method (proposed2)"
    )
    p.add_argument(
        "--stage",
        choices=("experiment", "ideal"),
        default="experiment",
        help="simulated stage: the emulated experiment's non-idealities, or ideal",
    )
    p.add_argument("--impulse", type=float, default=100.0, help="impulse force [N] (100)")
    p.add_argument(
        "--u-lim",
        type=_u_lim,
        default=6.0,
        help="controller output limit |u| <= U [N] (6), or --u-lim=U_MIN,U_MAX (asymmetric)",
    )
    add_limit_flags(p)
    p.add_argument("--every", type=float, default=1.0, help="impulse interval [s] (1)")
    p.add_argument(
        "--spin-us", type=float, default=200.0, help="busy-wait before each deadline [us] (200)"
    )
    p.add_argument(
        "--dma-latency-us",
        type=int,
        default=0,
        help="PM QoS request on /dev/cpu_dma_latency during the run [us], -1 = none (0)",
    )
    p.add_argument(
        "--fifo", type=int, default=80, help="SCHED_FIFO priority to request, 0 = none (80)"
    )
    p.add_argument("--no-mlock", action="store_true", help="do not request mlockall")
    p.add_argument(
        "--cpu", type=int, default=None, help="CPU to pin the loop to (default: the last one)"
    )
    p.add_argument("--no-pin", action="store_true", help="do not pin the loop thread")
    p.add_argument(
        "--python-seconds",
        type=float,
        default=None,
        help="length of the plain-Python baseline [s] (default: --seconds; 0 = skip)",
    )
    p.add_argument("--fast", action="store_true", help="also time a 60 s run as fast as possible")
    p.add_argument(
        "--design",
        type=Path,
        default=None,
        help="run this design bundle (refgov design --out FILE) in the standalone runner "
        "target/release/refgov-rt instead of --method",
    )
    p.add_argument(
        "--no-floor", action="store_true", help="do not measure the machine's floor (t_k + T/2)"
    )
    g = p.add_argument_group("faults (each counted in the report; 0 = never)")
    g.add_argument("--lose-frame-every", type=int, default=0, help="repeat the last position")
    g.add_argument("--glitch-every", type=int, default=0, help="a one-read encoder jump")
    g.add_argument(
        "--glitch-counts", type=float, default=65536.0, help="glitch size [counts] (65536)"
    )
    g.add_argument("--nan-every", type=int, default=0, help="a NaN position")
    g.add_argument("--overrun-every", type=int, default=0, help="a cycle that overruns")
    g.add_argument(
        "--overrun-us", type=float, default=2500.0, help="injected overrun length [us] (2500)"
    )
    g.add_argument(
        "--max-jump-m",
        type=float,
        default=None,
        help="reject a measurement further than this from the prediction [m]",
    )
    p.set_defaults(func=_rt_command)


#: Environment variable naming the standalone runner binary (default: the build tree's
#: target/release/refgov-rt, then refgov-rt on PATH).
RUNNER_ENV = "REFGOV_RT"


def runner_binary() -> Path | None:
    """The standalone runner ``refgov-rt``: ``$REFGOV_RT``, the source tree's
    ``target/release/refgov-rt``, or ``refgov-rt`` on PATH (None if none exists)."""
    env = os.environ.get(RUNNER_ENV)
    if env:
        return Path(env)
    tree = Path(__file__).resolve().parents[3] / "target" / "release" / "refgov-rt"
    if tree.is_file():
        return tree
    found = shutil.which("refgov-rt")
    return Path(found) if found else None


def floor_ratio(loop: dict[str, Any], floor: dict[str, Any], misses: int) -> dict[str, Any]:
    """Loop over floor, per wake-up latency statistic and for the misses (None where the
    floor's figure is 0 or missing)."""

    def ratio(a: Any, b: Any) -> float | None:
        try:
            r = float(a) / float(b)
        except (TypeError, ValueError, ZeroDivisionError):
            return None
        return r if math.isfinite(r) and float(b) > 0 else None

    wl = loop["wake_latency_ns"]
    fl = floor["wake_latency_ns"]
    keys = ("min", "median", "p99", "p999", "max", "mean")
    return {
        "wake_latency_ns": {k: ratio(wl.get(k), fl.get(k)) for k in keys},
        "misses": ratio(misses, floor["misses"]),
    }


def _steal_ticks() -> dict[str, int]:
    """Steal time per CPU from /proc/stat (ticks): time the hypervisor ran something else
    while this virtual CPU wanted to run."""
    out: dict[str, int] = {}
    try:
        with open("/proc/stat") as f:
            for line in f:
                if line.startswith("cpu"):
                    parts = line.split()
                    if len(parts) > 8:
                        out[parts[0]] = int(parts[8])
    except OSError:
        pass
    return out


def _steal_ms(before: dict[str, int], after: dict[str, int]) -> dict[str, float]:
    tick_ms = 1000.0 / os.sysconf("SC_CLK_TCK")
    return {k: (after[k] - before[k]) * tick_ms for k in after if k in before}


def _fmt_ns(d: dict[str, Any]) -> str:
    return "  ".join(
        f"{k} {d[k] / 1e3:8.2f}" for k in ("min", "median", "p99", "p999", "max") if k in d
    )


def _rt_command(args: argparse.Namespace) -> int:
    prog = "refgov rt"
    for name, value, ok in (
        ("--every", args.every, math.isfinite(args.every) and args.every >= 1e-3),
        ("--impulse", args.impulse, math.isfinite(args.impulse)),
        (
            "--python-seconds",
            args.python_seconds,
            args.python_seconds is None
            or (math.isfinite(args.python_seconds) and args.python_seconds >= 0),
        ),
    ):
        if not ok:
            print(f"{prog}: error: {name}: invalid value {value!r}", file=sys.stderr)
            return 2
    for name, value in (
        ("--lose-frame-every", args.lose_frame_every),
        ("--glitch-every", args.glitch_every),
        ("--nan-every", args.nan_every),
        ("--overrun-every", args.overrun_every),
    ):
        if value < 0:
            print(f"{prog}: error: {name}: must be >= 0, got {value}", file=sys.stderr)
            return 2
    if args.design is not None:
        given = [f for f, v in _limit_flags(args) if v is not None]
        if given:
            msg = f"{given[0]}: not with --design (the bundle's rows hold its design's limits)"
            print(f"{prog}: error: {msg}", file=sys.stderr)
            return 2
        return _rt_design(args, prog)
    try:
        return _rt_run(args, prog)
    except ValueError as err:
        from refgov.models import ParameterError

        if isinstance(err, ParameterError):
            flag = getattr(err, "flag", None) or "--" + err.param.replace("_", "-")
            if err.param == "u_min":
                flag = "--u-lim"
            msg = f"{flag}: {str(err).split(': ', 1)[-1]}"
            print(f"{prog}: error: {msg}", file=sys.stderr)
            return 2
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2


def _limit_flags(args: argparse.Namespace) -> list[tuple[str, Any]]:
    """The limit flags other than the default ``--u-lim`` (None where not given)."""
    u = None if args.u_lim == 6.0 else args.u_lim
    return [
        ("--u-lim", u),
        ("--stroke", args.stroke),
        ("--v-max", args.v_max),
        ("--du-max", args.du_max),
    ]


def _limits_of(args: argparse.Namespace) -> dict[str, Any]:
    """``run`` keywords of the limit flags, checked: a bad value, or a limit no input can keep
    after the impulse (:func:`refgov.constraints.check_feasible`, the least figure named),
    raises :class:`refgov.models.ParameterError`."""
    from refgov.constraints import check_feasible
    from refgov.models import paper_loop

    u_lim, u_min = split_u_lim(args.u_lim)
    kw = {"u_lim": u_lim, "stroke": args.stroke, "v_max": args.v_max, "du_max": args.du_max}
    kw["u_min"] = u_min
    cons = limits(**kw)
    if cons.active() != ["u"] or u_min is not None:
        check_feasible(paper_loop().plant, cons, float(args.impulse))
    return kw


def _rt_run(args: argparse.Namespace, prog: str) -> int:
    if not (math.isfinite(args.seconds) and args.seconds >= 0.01):
        print(f"{prog}: error: --seconds: must be >= 0.01, got {args.seconds}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.spin_us) and 0 <= args.spin_us < 1000):
        msg = f"--spin-us: must be in [0, 1000), got {args.spin_us}"
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2
    stage = StageParams.experiment() if args.stage == "experiment" else StageParams.ideal()
    stage = replace(
        stage,
        lost_frame_every=args.lose_frame_every,
        glitch_every=args.glitch_every,
        glitch_counts=args.glitch_counts,
        nonfinite_every=args.nan_every,
    )
    cpu = None if args.no_pin else (args.cpu if args.cpu is not None else (os.cpu_count() or 1) - 1)
    lim = _limits_of(args)
    steal0 = _steal_ticks()
    res = run(
        args.method,
        stage,
        duration=args.seconds,
        impulse=args.impulse,
        every=args.every,
        realtime=True,
        spin=args.spin_us * 1e-6,
        fifo_priority=args.fifo or None,
        lock_memory=not args.no_mlock,
        cpu=cpu,
        cpu_dma_latency=None if args.dma_latency_us < 0 else args.dma_latency_us,
        floor=not args.no_floor,
        max_jump=args.max_jump_m,
        overrun_every=args.overrun_every,
        overrun=args.overrun_us * 1e-6,
        **lim,
    )
    steal = _steal_ms(steal0, _steal_ticks())
    t = res.timing
    report: dict[str, Any] = {
        "method": args.method,
        "stage": args.stage,
        "seconds": args.seconds,
        "period_s": 1e-3,
        "spin_us": args.spin_us,
        "wake_latency_ns": t["wake_latency_ns"],
        "compute_ns": t["compute_ns"],
        "cycles": t["cycles"],
        "periods": t["periods"],
        "misses": t["misses"],
        "overruns": t["overruns"],
        "late_wakeups": t["late_wakeups"],
        "mean_period_ns": t["mean_period_ns"],
        "wall_s": t["wall_s"],
        "rt_settings": res.rt,
        "steal_ms": steal,
        "control": res.control,
        "load_average": list(os.getloadavg()),
        "design": None,
        "floor": t["floor"],
        "floor_ratio": floor_ratio(t, t["floor"], t["misses"]),
        "faults": t["faults"],
    }
    if any(v is not None for _, v in _limit_flags(args)):
        # Only with a limit flag: the default report keeps the standalone runner's key set.
        report["constraints"] = res.info["constraints"]
        report["limits"] = res.info["limits"]
    print(f"Rust loop, {args.seconds:g} s at 1 ms, {args.method} on the {args.stage} stage")
    for name, g in res.rt.items():
        extra = f" ({g['detail']})" if g["detail"] else ""
        print(f"  {name:13s} {g['status']}{extra}")
    print(f"  wake-up latency [us]  {_fmt_ns(t['wake_latency_ns'])}")
    if t["floor"]["samples"]:
        print(f"  floor latency   [us]  {_fmt_ns(t['floor']['wake_latency_ns'])}")
    print(f"  compute time    [us]  {_fmt_ns(t['compute_ns'])}")
    print(
        f"  cycles {t['cycles']} of {t['periods']}, misses {t['misses']} "
        f"(floor {t['floor']['misses']}), "
        f"mean period {t['mean_period_ns']:.1f} ns"
    )
    if steal:
        print(f"  hypervisor steal during the run: {steal.get('cpu', 0.0):.0f} ms (all CPUs)")
    c = res.control
    print(_control_line(c))
    if "limits" in report:
        print(_limits_line(res.info["limits"], limits(**lim).describe()))
    if args.fast:
        t0 = time.perf_counter()
        fast = run(args.method, stage, duration=60.0, impulse=args.impulse, every=args.every, **lim)
        wall = time.perf_counter() - t0
        report["fast_60s"] = {"wall_s": wall, "loop_wall_s": fast.timing["wall_s"]}
        print(f"As fast as possible: 60 s simulated in {fast.timing['wall_s']:.3f} s (loop), ")
        print(f"  {wall:.3f} s including the Python side")
    return _baseline_and_write(args, prog, report)


def _baseline_and_write(args: argparse.Namespace, prog: str, report: dict[str, Any]) -> int:
    """The plain-Python baseline (unless --python-seconds 0) and the JSON file."""
    py_secs = args.seconds if args.python_seconds is None else args.python_seconds
    if py_secs > 0:
        steal0 = _steal_ticks()
        base = python_loop(py_secs, impulse=args.impulse, every=args.every)
        base["steal_ms"] = _steal_ms(steal0, _steal_ticks())
        report["python_loop"] = base
        print(f"Plain Python loop, {py_secs:g} s at 1 ms (time.sleep to absolute deadlines)")
        print(f"  wake-up latency [us]  {_fmt_ns(base['wake_latency_ns'])}")
        print(f"  compute time    [us]  {_fmt_ns(base['compute_ns'])}")
        print(f"  cycles {base['cycles']} of {base['periods']}, misses {base['misses']}")
        print(_control_line(base["control"]))
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(_jsonable(report), indent=2) + "\n")
        except OSError as err:
            print(f"{prog}: error: --json: {err}", file=sys.stderr)
            return 2
        print(f"wrote {args.json}")
    return 0


def _runner_argv(args: argparse.Namespace, json_out: Path) -> list[str]:
    """The standalone runner's flags for these ``refgov rt`` arguments."""
    argv = ["--design", str(args.design), "--seconds", repr(args.seconds), "--json", str(json_out)]
    argv += ["--stage", args.stage, "--impulse", repr(args.impulse), "--every", repr(args.every)]
    argv += ["--spin-us", repr(args.spin_us), "--dma-latency-us", str(args.dma_latency_us)]
    argv += ["--fifo", str(args.fifo)]
    if args.no_mlock:
        argv.append("--no-mlock")
    if args.no_pin:
        argv.append("--no-pin")
    elif args.cpu is not None:
        argv += ["--cpu", str(args.cpu)]
    if args.no_floor:
        argv.append("--no-floor")
    if args.fast:
        argv.append("--fast")
    argv += ["--lose-frame-every", str(args.lose_frame_every)]
    argv += ["--glitch-every", str(args.glitch_every), "--glitch-counts", repr(args.glitch_counts)]
    argv += ["--nan-every", str(args.nan_every), "--overrun-every", str(args.overrun_every)]
    argv += ["--overrun-us", repr(args.overrun_us)]
    if args.max_jump_m is not None:
        argv += ["--max-jump-m", repr(args.max_jump_m)]
    return argv


def _rt_design(args: argparse.Namespace, prog: str) -> int:
    """``refgov rt --design FILE``: the standalone runner, then the Python baseline."""
    exe = runner_binary()
    if exe is None or not exe.is_file():
        msg = "--design: the standalone runner is not built (cargo build --release -p refgov-rt)"
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "runner.json"
        proc = subprocess.run(
            [str(exe), *_runner_argv(args, out)], capture_output=True, text=True, check=False
        )
        if proc.returncode != 0:
            lines = proc.stderr.strip().splitlines() or ["the runner failed"]
            print(f"{prog}: error: {lines[-1].removeprefix('refgov-rt: error: ')}", file=sys.stderr)
            return 2
        for line in proc.stdout.splitlines():
            if not line.startswith("wrote "):
                print(line)
        report = json.loads(out.read_text())
    return _baseline_and_write(args, prog, report)


def _control_line(c: dict[str, Any]) -> str:
    def ms(v: float | None) -> str:
        return "not settled" if v is None else f"{v * 1e3:.1f} ms"

    return (
        f"  settling of the true position: first impulse {ms(c['settling_true_s'])}, "
        f"median {ms(c.get('settling_true_median_s', c['settling_true_s']))}; encoder samples "
        f"(skipped periods unsettled): median {ms(c.get('settling_median_s', c['settling_s']))}"
        f"; max |u| {c['max_abs_u']:.3f} N, samples above limit {c['samples_above_limit']}"
    )


def _limits_line(e: dict[str, Any], described: str) -> str:
    """The run's constrained quantities (true stage: the stroke between samples too) and the
    samples over each active limit ("-" for an inactive one)."""

    def cnt(v: int | None) -> str:
        return "-" if v is None else str(v)

    def num(v: float | None, scale: float, unit: str) -> str:
        return "diverged" if v is None or not math.isfinite(v) else f"{v * scale:.3f} {unit}"

    return (
        f"  limits {described}: max |u| {num(e['max_abs_u'], 1.0, 'N')}, stroke "
        f"{num(e['max_abs_stroke'], 1e6, 'um')}, |v| {num(e['max_abs_v'], 1e3, 'mm/s')}, "
        f"|du| {num(e['max_abs_du'], 1.0, 'N')}; samples over u / stroke / v / du: "
        f"{cnt(e['samples_over_u_lim'])} / {cnt(e['samples_over_stroke'])} / "
        f"{cnt(e['samples_over_v_max'])} / {cnt(e['samples_over_du_max'])}"
    )


def _ms(v: float | None) -> str:
    return "not settled" if v is None else f"{v * 1e3:.1f}"
