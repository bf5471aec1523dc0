"""The ``refgov`` console script.

Subcommands are registered in :data:`SUBCOMMANDS` as ``(name, add_parser)`` pairs; an entry's
``add_parser`` is a callable or a lazily imported ``"module:function"`` string. It receives
the ``subparsers`` object, adds its parser (use :class:`Parser` via ``parser_class``, already
set) and sets ``func`` to a callable ``(args) -> int``. Adding a subcommand is one line, e.g.
``("rt", "refgov.rt:add_parser")``.

Errors in parameters print one line naming the parameter and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn, cast

__all__ = [
    "SUBCOMMANDS",
    "Parser",
    "add_model_flags",
    "add_reproduce_parser",
    "design_error",
    "main",
    "study_params",
]


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are a single line (no usage dump), exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _flag(param: str) -> str:
    return "--" + param.replace("_", "-")


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2


# ---------------------------------------------------------------------------------------------
# refgov reproduce


def _kappa(text: str) -> int | str:
    if text == "auto":
        return "auto"
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be 'auto' or an integer >= 0, got {text!r}"
        ) from None
    if k < 0:
        raise argparse.ArgumentTypeError(f"must be 'auto' or an integer >= 0, got {text!r}")
    return k


def add_model_flags(p: argparse.ArgumentParser) -> None:
    """The model and design flags of ``refgov reproduce`` (shared with ``refgov design``);
    they map one to one onto :class:`refgov.study.StudyParams` fields."""
    p.add_argument("--mass", type=float, default=14.0, help="stage mass M [kg] (14)")
    p.add_argument(
        "--pole-hz", type=float, default=10.0, help="PID design pole frequency f [Hz] (10)"
    )
    p.add_argument("--ts", type=float, default=1e-3, help="sample period [s] (0.001)")
    p.add_argument(
        "--impulse", type=float, default=100.0, help="disturbance force in sample 0 [N] (100)"
    )
    p.add_argument(
        "--u-lim",
        type=_u_lim,
        default=6.0,
        help="controller output limit |u| <= U [N] (6), or --u-lim=U_MIN,U_MAX (asymmetric)",
    )
    p.add_argument("--horizon", type=int, default=3, help="MPC prediction horizon [samples] (3)")
    p.add_argument("--beta", type=float, default=10.0, help="rbar = -beta r_opt (10)")
    p.add_argument(
        "--kappa", type=_kappa, default="auto", help="admissible-set depth: auto or integer"
    )
    p.add_argument("--tol", type=float, default=1e-6, help="settling band on |r* - y| [m] (1e-6)")


def study_params(args: argparse.Namespace) -> Any:
    """The validated :class:`refgov.study.StudyParams` of the flags of :func:`add_model_flags`
    plus ``--duration`` (raises :class:`refgov.models.ParameterError`)."""
    from refgov.study import StudyParams

    u_lim, u_min = split_u_lim(args.u_lim)
    return StudyParams(
        mass=args.mass,
        pole_hz=args.pole_hz,
        ts=args.ts,
        impulse=args.impulse,
        u_lim=u_lim,
        horizon=args.horizon,
        beta=args.beta,
        kappa=args.kappa,
        tol=args.tol,
        duration=args.duration,
        stroke=getattr(args, "stroke", None),
        v_max=getattr(args, "v_max", None),
        du_max=getattr(args, "du_max", None),
        impulse_width=getattr(args, "impulse_width", None),
        u_min=u_min,
    ).validate()


def design_error(prog: str, err: Exception) -> int:
    """A one-line message (exit 2) for an error raised while designing from the model flags:
    :class:`refgov.models.ParameterError` and the Rust core's ``ValueError`` name the flag."""
    from refgov.admissible import AdmissibleSetError
    from refgov.models import ParameterError
    from refgov.study import StudyParams

    if isinstance(err, ParameterError):
        param = "u_lim" if err.param == "u_min" else err.param
        return _fail(prog, f"{_flag(param)}: {str(err).split(': ', 1)[-1]}")
    if isinstance(err, AdmissibleSetError):
        return _fail(prog, f"--kappa: {str(err).split(': ', 1)[-1]}")
    msg = str(err).splitlines()[0] if str(err) else type(err).__name__
    name, sep, rest = msg.partition(": ")
    if sep and name in StudyParams.__dataclass_fields__:
        msg = f"{_flag(name)}: {rest}"
    return _fail(prog, msg)


def add_reproduce_parser(subparsers: Any) -> None:
    """``refgov reproduce``: the paper's simulation study, table, figures and JSON."""
    p = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's simulation study (Table I, Fig. 3, Fig. 5)",
        description=(
            "Impulse-disturbance study of the paper (rigid-body stage, PID, MPC reference, "
            "reference governor). Defaults reproduce the paper. SI units."
        ),
    )
    add_model_flags(p)
    p.add_argument("--duration", type=float, default=3.0, help="simulated time [s] (3)")
    add_limit_flags(p)
    p.add_argument(
        "--impulse-width",
        type=float,
        default=None,
        help="the disturbance's duration [s], a whole number of samples (default one sample)",
    )
    p.add_argument("--out", type=Path, default=None, help="directory for the PNG figures")
    p.add_argument("--json", type=Path, default=None, help="write the results as JSON here")
    p.add_argument(
        "--traces",
        type=Path,
        default=None,
        help="write every method's per-sample <method>_u [N] and <method>_r [m] (.npz)",
    )
    p.set_defaults(func=_reproduce)


def _u_lim(text: str) -> float | tuple[float, float]:
    """``U`` or ``U_MIN,U_MAX`` [N]."""
    parts = text.split(",")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number or U_MIN,U_MAX, got {text!r}") from None
    if len(vals) == 1:
        return vals[0]
    if len(vals) == 2:
        return (vals[0], vals[1])
    raise argparse.ArgumentTypeError(f"must be a number or U_MIN,U_MAX, got {text!r}")


def add_limit_flags(p: argparse.ArgumentParser) -> None:
    """``--stroke``, ``--v-max``, ``--du-max`` (off unless given; ``refgov reproduce`` and
    ``refgov rt``); ``--u-lim`` is each command's own."""
    p.add_argument(
        "--stroke",
        type=float,
        default=None,
        help="stroke limit |y - r*| <= S [m], kept between samples too (off)",
    )
    p.add_argument("--v-max", type=float, default=None, help="speed limit |v| <= V [m/s] (off)")
    p.add_argument(
        "--du-max",
        type=float,
        default=None,
        help="force-rate limit |u_k - u_{k-1}| <= D [N per sample] (off)",
    )


def split_u_lim(value: float | tuple[float, float]) -> tuple[float, float | None]:
    """``(u_lim, u_min)`` of a ``--u-lim`` value (u_min None when symmetric)."""
    if isinstance(value, tuple):
        return value[1], value[0]
    return value, None


def _ms(v: float | None) -> str:
    return "not settled" if v is None else f"{v * 1e3:.2f}"


def _num(v: float | None, scale: float = 1.0, fmt: str = ".2f") -> str:
    if v is None or not math.isfinite(v):
        return "diverged"
    x = v * scale
    return f"{x:{fmt}}" if abs(x) < 1e5 else f"{x:.2e}"


def format_table(study: Any) -> str:
    """The printed table: every method beside the paper's figures and the time-optimal bound."""
    from refgov.study import BOUND_LABEL, PAPER, StudyParams

    p = study.params
    # The paper's figures only stand beside a run of the paper's own setting.
    paper_fields: tuple[str, ...] = (
        "mass",
        "pole_hz",
        "ts",
        "impulse",
        "u_lim",
        "horizon",
        "beta",
        "tol",
    )
    paper_fields += ("stroke", "v_max", "du_max", "u_min")
    is_paper = all(getattr(p, f) == getattr(StudyParams(), f) for f in paper_fields)
    is_paper = is_paper and p.impulse_samples == 1
    w = 38  # method column
    bw = study.loop.bandwidth_hz()
    lines = [
        f"refgov reproduce: M = {p.mass:g} kg, PID poles at {p.pole_hz:g} Hz "
        f"(-3 dB bandwidth {bw:.1f} Hz), Ts = {p.ts * 1e3:g} ms, impulse {p.impulse:g} N, "
        f"u_lim = {p.u_lim:g} N, horizon {p.horizon}, beta {p.beta:g}",
        f"admissible set: kappa = {study.raw.kappa}"
        f"{' (fixed by --kappa, not tested)' if study.raw.info.get('fixed_kappa') else ''} "
        f"(at the paper's initial state "
        f"A_p^-1 b_p w: {study.kappa_paper['kappa']}), rows {study.raw.raw_count} raw -> "
        f"{study.rows.rows} after pruning",
        "",
        f"{'method':{w}s} {'settling':>11s} {'/ bound':>7s} {'paper sim':>9s} "
        f"{'paper exp':>9s} {'peak |e|':>9s} {'max |u|':>9s}",
        f"{'':{w}s} {'[ms]':>11s} {'[-]':>7s} {'[ms]':>9s} {'[ms]':>9s} {'[um]':>9s} {'[N]':>9s}",
    ]
    bound = study.time_optimal_s
    if bound is not None:
        wit = study.witness_metrics()
        label = (
            BOUND_LABEL
            if study.constraints.active() == ["u"]
            else "time-optimal bound (LP), limits"
        )
        lines.append(
            f"{label:{w}s} {_ms(bound):>11s} {'1' if bound > 0 else '':>7s} "
            f"{'':>9s} {'':>9s} {_num(wit.peak_error_m, 1e6, '.1f'):>9s} "
            f"{_num(wit.max_abs_u):>9s}"
        )
    for key, res in study.methods.items():
        sim, exp = PAPER.get(key, (None, None)) if is_paper else (None, None)
        m = res.metrics
        ratio = study.ratio_to_bound(key)
        lines.append(
            f"{res.label:{w}s} {_ms(m.settling_s):>11s} "
            f"{'' if ratio is None else f'{ratio:.3f}':>7s} "
            f"{'' if sim is None else f'{sim * 1e3:.3g}':>9s} "
            f"{'' if exp is None else f'{exp * 1e3:.3g}':>9s} "
            f"{_num(m.peak_error_m, 1e6, '.1f'):>9s} {_num(m.max_abs_u):>9s}"
        )
    cons = study.constraints
    if cons.active() != ["u"] or not cons.symmetric_u:
        lines += ["", *format_limits(study)]
    prop2 = study.methods["proposed2"]
    lines += [
        "",
        f"Proposed 2: {prop2.extra['samples_over_limit']} samples with |u| > u_lim, "
        f"{prop2.extra['fallback_samples']} fallback samples, no clipping in the loop.",
    ]
    if study.command_note:
        lines.append(study.command_note)
    if "command" in study.methods:
        c, c_rt = study.methods["command"], study.methods["command_rt"]
        lines += [
            f"Planned command governor: {c.extra['samples_over_limit']} samples with "
            f"|u| > u_lim, no clipping, at most {c.extra['max_iterations']} Newton iterations",
            f"  per sample; the RT setting hit its {c_rt.extra['max_iterations']}-iteration "
            f"budget in {c_rt.extra['budget_samples']} samples.",
        ]
    if bound is not None and study.constraints.active() != ["u"]:
        lines += [
            "Bound: no input sequence keeping every limit above settles faster (LP over every "
            "input from sample 1 on,",
            "  the stroke between samples too; peak |e| and max |u| of one witness).",
        ]
    elif bound is not None:
        lines += [
            "Bound: no input sequence with |u| <= u_lim settles faster (LP over every input "
            "from sample 1 on,",
            "  no controller structure; peak |e| and max |u| of one witness). A ratio below 1 "
            "needs |u| > u_lim.",
        ]
    elif study.bound_note:
        lines.append(study.bound_note)
    lines.append("Settling: last instant with |r* - y(t)| >= tol, y(t) evaluated between samples.")
    return "\n".join(lines)


def format_limits(study: Any) -> list[str]:
    """The constrained quantities of every method beside the limits and the least peaks."""
    cons = study.constraints
    w = 38
    lines = [f"limits: {cons.describe()} (the stroke at and between samples)"]
    if study.least_peaks:
        scale = {"u": (1.0, "N"), "stroke": (1e6, "um"), "v": (1e3, "mm/s"), "du": (1.0, "N")}
        figs = [
            f"{k} {v.peak * scale[k][0]:.4g} {scale[k][1]}"
            for k, v in study.least_peaks.items()
            if v.peak is not None
        ]
        lines.append("least achievable peaks after the disturbance (LP): " + ", ".join(figs))
    lines += [
        f"{'method':{w}s} {'max|u|':>8s} {'stroke':>8s} {'max|v|':>8s} {'max|du|':>8s}  "
        "samples over u / stroke / v / du",
        f"{'':{w}s} {'[N]':>8s} {'[um]':>8s} {'[mm/s]':>8s} {'[N]':>8s}",
    ]

    def cnt(v: int | None) -> str:
        return "-" if v is None else str(v)

    for res in study.methods.values():
        e = res.extra
        lines.append(
            f"{res.label:{w}s} {_num(e['max_abs_u']):>8s} "
            f"{_num(e['max_abs_stroke'], 1e6, '.1f'):>8s} {_num(e['max_abs_v'], 1e3):>8s} "
            f"{_num(e['max_abs_du']):>8s}  {cnt(e['samples_over_u_lim'])} / "
            f"{cnt(e['samples_over_stroke'])} / {cnt(e['samples_over_v_max'])} / "
            f"{cnt(e['samples_over_du_max'])}"
        )
    if cons.du_max is not None:
        lo, hi = cons.u_bounds
        rev = math.ceil((hi - lo) / cons.du_max - 1e-9)
        if study.params.horizon < rev:
            # docs/beyond.md section 7: the r_opt target does not see the rate limit; below the
            # force-reversal time it asks for braking too late and the loop may limit-cycle.
            lines += [
                f"note: --horizon {study.params.horizon} is below the force-reversal time "
                f"(u_max - u_min) / du_max = {rev} samples: the MPC target",
                "  cannot see the braking the rate limit needs and Proposed 2 may limit-cycle "
                f"(every limit still kept); use --horizon {rev} or more (docs/beyond.md "
                "section 7)",
            ]
    return lines


def _reproduce(args: argparse.Namespace) -> int:
    from refgov.admissible import AdmissibleSetError
    from refgov.models import ParameterError
    from refgov.study import run_study

    prog = "refgov reproduce"
    try:
        params = study_params(args)
        study = run_study(params)
    except (ParameterError, AdmissibleSetError, ValueError) as err:
        # ValueError from the Rust core: the message names the argument.
        return design_error(prog, err)
    print(format_table(study))
    if args.out is not None:
        from refgov.plots import save_figures

        try:
            paths = save_figures(study, args.out)
        except OSError as err:
            return _fail(prog, f"--out: {err}")
        for path in paths:
            print(f"wrote {path}")
    if args.json is not None:
        try:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(study.to_json(), indent=2, allow_nan=False) + "\n")
        except OSError as err:
            return _fail(prog, f"--json: {err}")
        print(f"wrote {args.json}")
    if args.traces is not None:
        import numpy as np

        try:
            args.traces.parent.mkdir(parents=True, exist_ok=True)
            with args.traces.open("wb") as fh:
                # Any: numpy's stub reads a key "allow_pickle" into the flag.
                np.savez_compressed(fh, **cast(dict[str, Any], study.traces()))
        except OSError as err:
            return _fail(prog, f"--traces: {err}")
        print(f"wrote {args.traces}")
    return 0


# ---------------------------------------------------------------------------------------------
# registry and entry point

AddParser = Callable[[Any], None]

#: ``(name, add_parser)``; add a subcommand with one line here.
SUBCOMMANDS: list[tuple[str, AddParser | str]] = [
    ("reproduce", add_reproduce_parser),
    ("rt", "refgov.rt:add_parser"),
    ("design", "refgov.deploy:add_design_parser"),
    ("inspect", "refgov.deploy:add_inspect_parser"),
]


def _resolve(entry: AddParser | str) -> AddParser:
    if callable(entry):
        return entry
    module, _, attr = entry.partition(":")
    return cast(AddParser, getattr(importlib.import_module(module), attr))


def build_parser() -> Parser:
    """The top-level parser with every registered subcommand."""
    parser = Parser(prog="refgov", description="refgov: reference governor for motion stages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name, entry in SUBCOMMANDS:
        try:
            _resolve(entry)(sub)
        except ImportError as err:  # an optional subcommand whose module is missing
            sub.add_parser(name, help=f"(unavailable: {err})")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Console-script entry point; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, or a one-line usage error (status 2)
        return int(stop.code or 0)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args))
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
