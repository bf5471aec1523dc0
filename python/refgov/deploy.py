"""Deploying a designed governor without Python: design bundles, golden vectors, C export.

A *design bundle* is one binary file holding everything a runtime needs to step a governor
(the format is defined once, in Rust: ``refgov_core::bundle``; docs/deploy.md has the byte
layout). This module designs a governor from the study's parameters with the study's own code
(:func:`refgov.study.design_loop`, :func:`refgov.design.governor_kwargs`,
:func:`refgov.command.design_command_governor`), writes it through the Rust writer, and loads
it back:

- :func:`design` -> :class:`Design` (the in-memory governor and its bundle bytes);
- :func:`load_design` -> the same :class:`refgov._core.Governor` / ``CommandGovernor``;
- :func:`read_design` -> what a bundle holds (``refgov inspect``);
- :func:`write_golden` / :func:`read_golden`: states and the decisions the design makes on
  them, for any runtime to check itself against (format in docs/deploy.md);
- :func:`emit_c`: the bundle as a C array (``refgov_design.h`` / ``refgov_design.c``).

CLI: ``refgov design ... --out FILE [--golden FILE] [--emit-c DIR]`` and ``refgov inspect FILE``.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from refgov import _core
from refgov.constraints import Constraints

__all__ = [
    "GOLDEN_MAGIC",
    "GOLDEN_VERSION",
    "Design",
    "add_design_parser",
    "add_inspect_parser",
    "design",
    "emit_c",
    "golden_states",
    "golden_dtype",
    "load_design",
    "loop_blocks",
    "read_design",
    "read_golden",
    "write_golden",
]

#: First eight bytes of a golden-vector file.
GOLDEN_MAGIC = b"RGOVGOLD"
#: Golden-vector format version.
GOLDEN_VERSION = 1
_GOLDEN_HEADER = 40
#: Samples of the governed impulse response, random states and invalid states in a golden file.
GOLDEN_TRACE = 300
GOLDEN_RANDOM = 200
_KIND_CODE = {"scalar": 1, "command": 2}


@dataclass
class Design:
    """A designed governor: the in-memory governor, its bundle and how it was made.

    Attributes:
        kind: ``"scalar"`` (the paper's Proposed 2) or ``"command"``.
        params: the study parameters (SI units) it was designed for.
        loop: the closed loop (:class:`refgov.models.ClosedLoop`).
        governor: the in-memory :class:`refgov._core.Governor` / ``CommandGovernor``.
        bundle: the bundle bytes (write them with :meth:`save`).
        kwargs: constructor arguments of the governor (to build a fresh one).
        info: :func:`refgov._core.read_bundle` of the bundle.
        extra: design facts for the summary (admissible-set depth, rows, ...).
    """

    kind: str
    params: Any
    loop: Any
    governor: Any
    bundle: bytes
    kwargs: dict[str, Any]
    info: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def design_id(self) -> str:
        """The design ID (32 hex digits)."""
        return str(self.info["design_id"])

    def fresh_governor(self) -> Any:
        """A new governor with the design's settings (not yet stepped)."""
        if self.kind == "command":
            return _core.CommandGovernor(**self.kwargs)
        if "x_box" in self.kwargs:
            return _core.GovernorF32(**self.kwargs)
        return _core.Governor(**self.kwargs)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Writes the bundle to ``path`` (parent directories are created)."""
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(self.bundle)
        return out


def _provenance(params: Any, kind: str, extra: dict[str, Any]) -> dict[str, str]:
    import refgov

    prov = {
        "refgov_version": refgov.__version__,
        "governor": kind,
        "mass": repr(float(params.mass)),
        "pole_hz": repr(float(params.pole_hz)),
        "ts": repr(float(params.ts)),
        "impulse": repr(float(params.impulse)),
        "u_lim": repr(float(params.u_lim)),
        "horizon": str(int(params.horizon)),
        "beta": repr(float(params.beta)),
        "kappa": str(params.kappa),
        "tol": repr(float(params.tol)),
        "units": "SI: m, s, N, kg, Hz; x = [x_p, x_c]",
    }
    # The limits beyond |u| <= u_lim live in the rows; say which (and where u_{k-1} is).
    cons = params.constraints()
    if cons != Constraints(u_lim=params.u_lim):
        prov["limits"] = cons.describe()
        for name in ("u_min", "stroke", "v_max", "du_max"):
            v = getattr(params, name)
            if v is not None:
                prov[name] = repr(float(v))
        if cons.du_max is not None:
            prov["u_prev_state"] = "x[n-1] = u_{k-1}, the controller's last state"
    prov.update({k: str(v) for k, v in extra.items()})
    return prov


def loop_blocks(cl: Any) -> dict[str, Any] | None:
    """The loop's blocks a bundle carries (``loop_blocks=`` of the bundle writers): the
    controller ``ac, bc, cc, dc`` and the plant model ``ap, bp, cp`` of ``cl`` (the augmented
    controller with a force-rate limit). None for a controller with feedforward terms, which
    the bundle's blocks do not describe."""
    k, p = cl.controller, cl.plant
    if k.has_feedforward:
        return None
    return {
        "ac": k.ac,
        "bc": k.bc,
        "cc": k.cc,
        "dc": float(k.dc),
        "ap": p.ap,
        "bp": p.bp,
        "cp": p.cp,
    }


def design(
    params: Any | None = None,
    governor: str = "scalar",
    *,
    max_iter: int | None = None,
    precision: Literal["f64", "f32"] = "f64",
    f32_margin: float | None = None,
    f32_travel: float = 0.0,
) -> Design:
    """Designs a governor for ``params`` (:class:`refgov.study.StudyParams`, default the
    paper's) and writes its bundle.

    Args:
        params: model and design parameters (SI units).
        governor: ``"scalar"`` (the paper's Proposed 2: sign-aware alpha, nearest fallback)
            or ``"command"`` (the planned command governor).
        max_iter: Newton iterations per sample of the command governor (default the
            real-time setting: :func:`refgov.command.rt_max_iter` iterations at the design's
            sample period and the work budget per step :func:`refgov.command.rt_work_budget`,
            bundle tag 54; a given ``max_iter`` runs without a work budget); not for
            ``"scalar"``.
        precision: ``"f64"``, or ``"f32"`` (scalar governor only): the rows certified for
            the single-precision step on the state box of :func:`refgov.precision.state_box`
            (docs/precision.md); the in-memory governor is then a ``GovernorF32``.
        f32_margin: the box is this many times the design's largest |x_j| (default
            :data:`refgov.precision.DEFAULT_BOX_MARGIN`); f32 only.
        f32_travel: set points up to this far from 0 [m] inside the box; f32 only.

    Raises:
        refgov.models.ParameterError: a bad parameter (named).
        ValueError: the design or the bundle is refused (the message says why).
    """
    from refgov import command as cg
    from refgov.design import governor_kwargs
    from refgov.models import ParameterError
    from refgov.study import StudyParams, design_loop

    params = (params or StudyParams()).validate()
    if governor not in _KIND_CODE:
        raise ParameterError("governor", f"must be 'scalar' or 'command', got {governor!r}")
    cl, raw, rows = design_loop(params)
    extra: dict[str, Any] = {"kappa_used": raw.kappa, "rows_raw": raw.raw_count}
    if precision not in ("f64", "f32"):
        raise ParameterError("precision", f"must be 'f64' or 'f32', got {precision!r}")
    if precision == "f64" and (f32_margin is not None or f32_travel != 0.0):
        raise ParameterError("f32_margin", "only with precision 'f32'")
    gov: _core.Governor | _core.GovernorF32 | _core.CommandGovernor
    if governor == "scalar":
        if max_iter is not None:
            raise ParameterError("max_iter", "only for the command governor")
        kwargs = governor_kwargs(cl, rows, horizon=params.horizon, beta=params.beta)
        if precision == "f32":
            from refgov import precision as f32

            margin = f32.DEFAULT_BOX_MARGIN if f32_margin is None else f32_margin
            box = f32.state_box(
                cl,
                rows,
                params.impulse,
                margin=margin,
                travel=f32_travel,
                horizon=params.horizon,
                beta=params.beta,
                duration=params.duration,
            )
            kwargs["x_box"] = box
            gov = _core.GovernorF32(**kwargs)
            check = f32.verify_f32(rows, gov)
            if not check["ok"]:
                raise ValueError(
                    f"f32 design: the exact re-check failed on {check['failures']} rows"
                )
            worst = max(f32.tightening_table(rows, gov), key=lambda t: t["max_relative"])
            extra.update(
                {
                    "f32_margin": repr(float(margin)),
                    "f32_travel": repr(float(f32_travel)),
                    "f32_max_tightening": f"{worst['max_tightening']:.3e}",
                    "f32_max_tightening_step": worst["step"],
                    "f32_max_relative_tightening": f"{worst['max_relative']:.3e}",
                }
            )
        else:
            gov = _core.Governor(**kwargs)
        bundle = bytes(
            _core.write_scalar_bundle(
                **kwargs,
                u_lim=params.u_lim,
                ts=cl.ts,
                provenance=_provenance(params, governor, extra),
                precision=precision,
                loop_blocks=loop_blocks(cl),
            )
        )
    else:
        if precision == "f32":
            raise ParameterError(
                "precision",
                "f32 is for the scalar governor only: the command governor's Newton step has "
                "no certified single-precision bound (docs/precision.md)",
            )
        budget = cg.rt_max_iter(cl.ts) if max_iter is None else max_iter
        if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
            raise ParameterError("max_iter", f"must be an integer >= 1, got {budget!r}")
        cons = params.constraints()
        # Every limit of the design (stroke, speed, rate, asymmetric u) is a hinge row of the
        # solve and a row of the certification data, which the bundle carries (tags 33-45), so
        # the deployed governor certifies exactly as the in-memory one.
        limits = params.u_lim if cons == Constraints(u_lim=params.u_lim) else cons
        cmd = cg.design_command_governor(cl, limits, admissible=rows)
        if cmd.check is None:
            raise ValueError("command design: no certification data (certify=False)")
        # The real-time setting (no max_iter given) carries its work budget (tag 54), so the
        # deployed step is bounded by construction as the in-memory one.
        work = cg.rt_work_budget(cmd) if max_iter is None else None
        kwargs = cg.core_governor_kwargs(cmd, max_iter=budget, work_budget=work)
        gov = _core.CommandGovernor(**kwargs)
        extra.update(
            {
                "nz": cmd.nz,
                "blocks": sum(cmd.blocks),
                "max_iter": budget,
                "work_budget": work,
                "certified_outputs": len(cmd.check["dz"]),
                "terminal_rows": len(cmd.check["tm"]),
            }
        )
        bundle = bytes(
            _core.write_command_bundle(
                **kwargs,
                a_loop=cl.a,
                b_loop=cl.b,
                c_loop=cl.c,
                ts=cl.ts,
                provenance=_provenance(params, governor, extra),
                precision=precision,
                loop_blocks=loop_blocks(cl),
            )
        )
    info = dict(_core.read_bundle(bundle))
    return Design(governor, params, cl, gov, bundle, kwargs, info, extra)


def _read_bytes(path: str | os.PathLike[str]) -> bytes:
    return Path(path).read_bytes()


def load_design(path: str | os.PathLike[str]) -> Any:
    """The governor a bundle file holds: a :class:`refgov._core.Governor` or
    ``CommandGovernor``, validated (magic, version, CRC, dimensions, finiteness, limits,
    design ID, stable loop) before it is built; decisions identical bit for bit to the
    governor the design produced in memory.

    Raises:
        OSError: the file cannot be read.
        ValueError: the bundle is bad (the message names what is wrong).
    """
    return _core.load_bundle(_read_bytes(path))


def read_design(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What a bundle file holds (:func:`refgov._core.read_bundle`): kind, precision, version,
    length, crc32c, design_id, spectral_radius, n, rows, nz, horizon, u_lim [N], ts [s],
    options, provenance, sections and arrays. Raises ``ValueError`` for a bad bundle."""
    return dict(_core.read_bundle(_read_bytes(path)))


# ---------------------------------------------------------------------------------------------
# golden vectors


def golden_dtype(n: int) -> np.dtype:
    """One golden record (little-endian, packed): x (n f64), r_star, r, alpha, r_opt (f64),
    status, guarantee (i32); ``8 n + 40`` bytes."""
    return np.dtype(
        [
            ("x", "<f8", (n,)),
            ("r_star", "<f8"),
            ("r", "<f8"),
            ("alpha", "<f8"),
            ("r_opt", "<f8"),
            ("status", "<i4"),
            ("guarantee", "<i4"),
        ]
    )


def golden_states(d: Design, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The states ``x`` (N, n) and references ``r_star`` (N,) of a golden file, in the order
    they are stepped: the first :data:`GOLDEN_TRACE` samples of the governed impulse response
    (``params.impulse`` N in sample 0), :data:`GOLDEN_RANDOM` random states on the response's
    scale (x0.1, x1, x3, some with r_star != 0), then invalid inputs: a NaN entry, +inf,
    -inf, and a finite state with r_star = NaN."""
    p = d.params
    steps = max(GOLDEN_TRACE, 10)
    w = np.zeros(steps)
    w[0] = p.impulse
    if d.kind == "scalar":
        trace = _core.simulate(**d.loop.sim_blocks(), w=w, r_star=0.0, governor=d.governor)
    else:
        trace = _core.simulate_command(
            **d.loop.sim_blocks(), w=w, governor=d.fresh_governor(), r_star=0.0
        )
    xs = np.asarray(trace["x"], dtype=float)[:GOLDEN_TRACE]
    n = xs.shape[1]
    rng = np.random.default_rng(seed)
    scale = np.max(np.abs(xs), axis=0)
    scale = np.where(scale > 0, scale, 1e-6)
    factors = np.array([0.1, 1.0, 3.0])[np.arange(GOLDEN_RANDOM) % 3]
    xr = rng.standard_normal((GOLDEN_RANDOM, n)) * scale * factors[:, None]
    r_rand = np.where(np.arange(GOLDEN_RANDOM) % 4 == 3, rng.uniform(-1e-4, 1e-4, GOLDEN_RANDOM), 0)
    bad = np.repeat(xs[1:2], 4, axis=0)
    bad[0, 0] = np.nan
    bad[1, -1] = np.inf
    bad[2, n // 2] = -np.inf
    x = np.vstack([xs, xr, bad])
    r_star = np.concatenate([np.zeros(len(xs)), r_rand, [0.0, 0.0, 0.0, np.nan]])
    return x, r_star


def write_golden(d: Design, path: str | os.PathLike[str], seed: int = 0) -> dict[str, Any]:
    """Writes golden vectors for design ``d``: the states of :func:`golden_states` and the
    decisions a freshly loaded governor of the bundle makes on them, stepped in order
    (:func:`refgov._core.replay_bundle`, the step behind the C ABI). Format (docs/deploy.md):
    a 40-byte header (magic ``RGOVGOLD``, u32 version, u32 kind, u32 n, u32 count, 16-byte
    design ID) and ``count`` records of :func:`golden_dtype`. Returns a summary dict."""
    x, r_star = golden_states(d, seed)
    dec = _core.replay_bundle(d.bundle, x, r_star)
    n = x.shape[1]
    rec = np.zeros(len(x), dtype=golden_dtype(n))
    rec["x"], rec["r_star"] = x, r_star
    for key in ("r", "alpha", "r_opt", "status", "guarantee"):
        rec[key] = dec[key]
    header = (
        GOLDEN_MAGIC
        + np.array([GOLDEN_VERSION, _KIND_CODE[d.kind], n, len(rec)], dtype="<u4").tobytes()
        + bytes.fromhex(d.design_id)
    )
    assert len(header) == _GOLDEN_HEADER
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(header + rec.tobytes())
    status = np.asarray(dec["status"])
    return {
        "path": out,
        "records": len(rec),
        "bytes": out.stat().st_size,
        "status_counts": {int(s): int(np.sum(status == s)) for s in np.unique(status)},
    }


def read_golden(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Reads a golden file: ``{"kind", "n", "design_id", "records"}`` (records: a structured
    array of :func:`golden_dtype`). Raises ``ValueError`` for a malformed file."""
    data = _read_bytes(path)
    if len(data) < _GOLDEN_HEADER or data[:8] != GOLDEN_MAGIC:
        raise ValueError("not a refgov golden-vector file (bad magic number)")
    version, kind, n, count = np.frombuffer(data[8:24], dtype="<u4")
    if version != GOLDEN_VERSION:
        raise ValueError(f"golden format version {version} is not supported")
    dt = golden_dtype(int(n))
    if len(data) != _GOLDEN_HEADER + int(count) * dt.itemsize:
        raise ValueError("golden file length does not match its header")
    return {
        "kind": {1: "scalar", 2: "command"}.get(int(kind), "?"),
        "n": int(n),
        "design_id": data[24:40].hex(),
        "records": np.frombuffer(data[_GOLDEN_HEADER:], dtype=dt),
    }


# ---------------------------------------------------------------------------------------------
# static C export


def emit_c(d: Design, directory: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Writes ``DIR/refgov_design.h`` and ``DIR/refgov_design.c``: the bundle as
    ``const uint8_t refgov_design_bundle[]`` with ``const size_t refgov_design_bundle_len``,
    and the design ID, kind, precision and dimensions as macros. C99; the array has no
    particular alignment (the bundle reader needs none)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    info = d.info
    b = d.bundle
    macros = [
        ("REFGOV_DESIGN_ID", f'"{d.design_id}"', "design ID (32 lowercase hex digits)"),
        ("REFGOV_DESIGN_KIND", str(_KIND_CODE[d.kind]), "1 scalar governor, 2 command governor"),
        ("REFGOV_DESIGN_PRECISION", "1" if info["precision"] == "f64" else "2", "1 f64, 2 f32"),
        ("REFGOV_DESIGN_N", str(info["n"]), "closed-loop states (state length of a step)"),
        ("REFGOV_DESIGN_ROWS", str(info["rows"]), "admissible-set / hinge rows"),
        ("REFGOV_DESIGN_NZ", str(info["nz"]), "decision variables (command; 0 for scalar)"),
        ("REFGOV_DESIGN_HORIZON", str(info["horizon"]), "prediction horizon (scalar; else 0)"),
        ("REFGOV_DESIGN_BUNDLE_LEN", f"{len(b)}u", "bytes in refgov_design_bundle"),
        ("REFGOV_DESIGN_CRC32C", f"0x{info['crc32c']:08x}u", "CRC-32C stored in the bundle"),
        ("REFGOV_DESIGN_U_LIM", repr(float(info["u_lim"])), "controller output limit [N]"),
        ("REFGOV_DESIGN_TS", repr(float(info["ts"])), "sample period [s]"),
    ]
    width = max(len(m) for m, _, _ in macros)
    lines = [
        "/* Generated by `refgov design --emit-c`; do not edit. The design bundle as a C array",
        " * (format: docs/deploy.md). Open it with",
        " *   refgov_open_in(mem, mem_len, refgov_design_bundle, refgov_design_bundle_len, &g);",
        " * The array has no particular alignment; the bundle reader needs none. */",
        "#ifndef REFGOV_DESIGN_H",
        "#define REFGOV_DESIGN_H",
        "",
        "#include <stddef.h>",
        "#include <stdint.h>",
        "",
    ]
    for name, value, doc in macros:
        lines.append(f"/* {doc} */")
        lines.append(f"#define {name:{width}s} {value}")
    lines += [
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        "extern const uint8_t refgov_design_bundle[REFGOV_DESIGN_BUNDLE_LEN];",
        "extern const size_t refgov_design_bundle_len;",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        "#endif /* REFGOV_DESIGN_H */",
        "",
    ]
    h_path = out / "refgov_design.h"
    h_path.write_text("\n".join(lines))
    body = [
        "/* Generated by `refgov design --emit-c`; do not edit. */",
        '#include "refgov_design.h"',
        "",
        f"/* {d.kind} governor, design ID {d.design_id}, {len(b)} bytes */",
        "const uint8_t refgov_design_bundle[REFGOV_DESIGN_BUNDLE_LEN] = {",
    ]
    for i in range(0, len(b), 12):
        chunk = ", ".join(f"0x{v:02x}" for v in b[i : i + 12])
        body.append(f"    {chunk}{',' if i + 12 < len(b) else ''}")
    body += [
        "};",
        "",
        "const size_t refgov_design_bundle_len = REFGOV_DESIGN_BUNDLE_LEN;",
        "",
    ]
    c_path = out / "refgov_design.c"
    c_path.write_text("\n".join(body))
    return h_path, c_path


# ---------------------------------------------------------------------------------------------
# CLI


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2


def add_design_parser(subparsers: Any) -> None:
    """``refgov design``: design a governor and write its bundle (plus golden vectors, C)."""
    from refgov.cli import add_limit_flags, add_model_flags

    p = subparsers.add_parser(
        "design",
        help="design a governor and write its deployable bundle",
        description=(
            "Designs the governor for the study's model (the flags of refgov reproduce) and "
            "writes a design bundle (docs/deploy.md), optionally golden vectors and a C "
            "export. SI units."
        ),
    )
    add_model_flags(p)
    add_limit_flags(p)
    p.add_argument(
        "--duration", type=float, default=3.0, help="simulated time of the summary [s] (3)"
    )
    p.add_argument(
        "--governor",
        choices=("scalar", "command"),
        default="scalar",
        help="scalar (the paper's Proposed 2, default) or command (planned command governor)",
    )
    p.add_argument(
        "--max-iter",
        type=int,
        default=None,
        help="command governor: Newton iterations per sample (default the real-time budget)",
    )
    p.add_argument(
        "--precision",
        choices=("f64", "f32"),
        default="f64",
        help="f64 (default) or f32: rows certified for a single-precision FPU (scalar only; "
        "docs/precision.md)",
    )
    p.add_argument(
        "--f32-margin",
        type=float,
        default=None,
        help="f32: certified state box = this x the design's largest |x_j| (10)",
    )
    p.add_argument(
        "--f32-travel",
        type=float,
        default=0.0,
        help="f32: set points up to this far from 0 stay inside the box [m] (0)",
    )
    p.add_argument("--out", type=Path, required=True, help="write the bundle here")
    p.add_argument(
        "--golden",
        type=Path,
        default=None,
        help="also write golden vectors (states and this design's decisions) here",
    )
    p.add_argument(
        "--emit-c",
        type=Path,
        default=None,
        metavar="DIR",
        help="also write DIR/refgov_design.h and DIR/refgov_design.c (the bundle as C)",
    )
    p.set_defaults(func=_design_cmd)


def summary(d: Design) -> str:
    """The text ``refgov design`` prints: design ID, what the bundle holds, and the governed
    impulse response's settling time and largest |u| (one Rust simulation)."""
    from refgov.study import _run, _run_traced

    p, info = d.params, d.info
    w = np.zeros(p.steps)
    w[0] = p.impulse
    if d.kind == "scalar":
        res = _run("proposed2", d.loop, w, p, governor=d.governor)
        name = "scalar governor (the paper's Proposed 2)"
        dims = f"{info['rows']} rows (kappa = {d.extra['kappa_used']}), horizon {p.horizon}"
        dims += f", beta {p.beta:g}"
    else:
        trace = _core.simulate_command(
            **d.loop.sim_blocks(), w=w, governor=d.fresh_governor(), r_star=0.0
        )
        res = _run_traced("command", d.loop, w, p, dict(trace))
        name = "planned command governor"
        dims = (
            f"{info['nz']} decision variables, {info['rows']} hinge rows, "
            f"{d.extra['max_iter']} Newton iterations per sample; certified plans "
            f"({_certification(info)})"
        )
    m = res.metrics
    settle = "not settled" if m.settling_s is None else f"settles in {m.settling_s * 1e3:.2f} ms"
    f32_lines = []
    if "f32_max_tightening" in d.extra:
        e = d.extra
        box = ", ".join(f"{v:.3g}" for v in d.kwargs["x_box"])
        f32_lines = [
            f"  f32: rows certified for |x| <= [{box}] ({e['f32_margin']} x the design's "
            f"responses, travel {e['f32_travel']} m); largest tightening "
            f"{e['f32_max_tightening']} N ({e['f32_max_relative_tightening']} of u_lim, "
            f"i = {e['f32_max_tightening_step']}); exact re-check ok"
        ]
    return "\n".join(
        [
            f"refgov design: {name}, {info['precision']}, design ID {d.design_id}",
            f"  loop: M = {p.mass:g} kg, PID poles at {p.pole_hz:g} Hz, Ts = {p.ts * 1e3:g} ms,"
            f" n = {info['n']} states, spectral radius {info['spectral_radius']:.6f}",
            f"  {dims}, u_lim = {p.u_lim:g} N",
            f"  impulse {p.impulse:g} N: {settle} (|r* - y| < {p.tol:g} m), "
            f"max |u| = {m.max_abs_u:.4f} N, {res.extra['samples_over_limit']} samples over "
            "u_lim",
            *f32_lines,
            *_limit_lines(p, res.extra),
            f"  bundle: {info['length']} bytes, CRC-32C {info['crc32c']:08x}",
        ]
    )


def _certification(info: dict[str, Any]) -> str:
    """What a command bundle's certification sections hold, in a few words ("" without)."""
    arrays = info["arrays"]
    if "dz" not in arrays:
        return ""
    lo, hi = arrays["lo"], arrays["hi"]
    p = len(lo)
    return (
        f"{p} constrained output{'s' if p != 1 else ''}, u in [{lo[0]:g}, {hi[0]:g}] N, "
        f"{len(arrays['tg'])} terminal rows, horizon {len(arrays['block_of'])} samples"
    )


def _limit_lines(p: Any, e: dict[str, Any]) -> list[str]:
    """The limits beyond ``|u| <= u_lim`` the rows keep, and the summary run's maxima and
    samples over each (none when only ``|u|`` is limited)."""
    cons = p.constraints()
    if cons == Constraints(u_lim=p.u_lim):
        return []

    def cnt(v: int | None) -> str:
        return "-" if v is None else str(v)

    return [
        f"  limits (in the rows): {cons.describe()}; impulse response: stroke "
        f"{e['max_abs_stroke'] * 1e6:.2f} um (between samples), |v| {e['max_abs_v'] * 1e3:.3f} "
        f"mm/s, |du| {e['max_abs_du']:.3f} N; samples over u / stroke / v / du: "
        f"{cnt(e['samples_over_u_lim'])} / {cnt(e['samples_over_stroke'])} / "
        f"{cnt(e['samples_over_v_max'])} / {cnt(e['samples_over_du_max'])}"
    ]


def _design_cmd(args: argparse.Namespace) -> int:
    from refgov.admissible import AdmissibleSetError
    from refgov.cli import design_error, study_params
    from refgov.models import ParameterError

    prog = "refgov design"
    try:
        params = study_params(args)
        d = design(
            params,
            args.governor,
            max_iter=args.max_iter,
            precision=args.precision,
            f32_margin=args.f32_margin,
            f32_travel=args.f32_travel,
        )
        text = summary(d)
    except (ParameterError, AdmissibleSetError, ValueError) as err:
        if isinstance(err, ParameterError) and err.param in (
            "governor",
            "precision",
            "f32_margin",
            "f32_travel",
        ):
            flag = "--" + err.param.replace("_", "-")
            return _fail(prog, f"{flag}: {str(err).split(': ', 1)[-1]}")
        return design_error(prog, err)
    try:
        d.save(args.out)
    except OSError as err:
        return _fail(prog, f"--out: {err}")
    print(text)
    print(f"wrote {args.out}")
    if args.golden is not None:
        try:
            g = write_golden(d, args.golden)
        except OSError as err:
            return _fail(prog, f"--golden: {err}")
        print(f"wrote {args.golden} ({g['records']} golden records, {g['bytes']} bytes)")
    if args.emit_c is not None:
        try:
            h_path, c_path = emit_c(d, args.emit_c)
        except OSError as err:
            return _fail(prog, f"--emit-c: {err}")
        print(f"wrote {h_path} and {c_path}")
    return 0


def add_inspect_parser(subparsers: Any) -> None:
    """``refgov inspect``: print what a design bundle holds."""
    p = subparsers.add_parser(
        "inspect",
        help="print what a design bundle holds",
        description="Validates a design bundle and prints what it holds (docs/deploy.md).",
    )
    p.add_argument("file", type=Path, help="the bundle")
    p.set_defaults(func=_inspect_cmd)


def format_inspect(info: dict[str, Any]) -> str:
    """The text ``refgov inspect`` prints for :func:`read_design`'s dict."""
    lines = [
        f"design bundle: {info['kind']} governor, {info['precision']}, format version "
        f"{info['version']}, {info['length']} bytes",
        f"  design ID  {info['design_id']}",
        f"  CRC-32C    {info['crc32c']:08x} (valid)",
        f"  dimensions n = {info['n']} states, rows = {info['rows']}, nz = {info['nz']}, "
        f"horizon = {info['horizon']}",
        f"  limits     u_lim = {info['u_lim']:g} N, sample period ts = {info['ts']:g} s",
        f"  closed loop spectral radius {info['spectral_radius']:.9f} (stable)",
        "  options    "
        + ", ".join(f"{k} = {v}" for k, v in info["options"].items() if v is not None),
    ]
    if info["kind"] == "command":
        cert = _certification(info)
        lines.append(
            "  certified  "
            + (
                f"{cert}: every plan checked on the model before it is applied"
                if cert
                else "no (only this sample's |u| <= u_lim is kept; no certification sections)"
            )
        )
    lines.append("  provenance")
    lines += [f"    {k} = {v}" for k, v in info["provenance"].items()]
    lines.append("  sections   name          type   count   min          max")
    for name, ty, count in info["sections"]:
        arr = info["arrays"].get(name)
        if arr is not None and len(arr):
            lo, hi = f"{float(np.min(arr)):<12.5g}", f"{float(np.max(arr)):.5g}"
        else:
            lo, hi = "", ""
        lines.append(f"    {name:14s}{ty:6s} {count:6d}   {lo} {hi}".rstrip())
    return "\n".join(lines)


def _inspect_cmd(args: argparse.Namespace) -> int:
    prog = "refgov inspect"
    try:
        info = read_design(args.file)
    except OSError as err:
        return _fail(prog, f"{args.file}: {err.strerror or err}")
    except ValueError as err:
        return _fail(prog, f"{args.file}: {err}")
    print(format_inspect(info))
    return 0
