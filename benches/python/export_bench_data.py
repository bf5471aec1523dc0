"""Write benches/data/paper.json: the paper's closed loop, its admissible-set rows and states.

The Rust latency benchmark (``cargo bench -p refgov-benches --bench latency``) reads this file.
Contents (SI units): ``a`` (4x4), ``b``, ``c`` of the closed loop ``x+ = A x + B r``, ``y = C x``;
raw rows ``h``, ``g``, ``m`` of ``|u| <= 6 N`` for i = 0..kappa (q = 2 rows per i); the pruned
rows ``h_pruned``, ``g_pruned``, ``m_pruned`` (redundant rows removed, i = 0 rows kept first);
``states``: closed-loop states of the 100 N impulse response, first without a governor (PID,
r = r* = 0) and then with the governor in the loop, concatenated.

Usage: ``python benches/python/export_bench_data.py [--out benches/data/paper.json] [--samples 1000]
[--command-out benches/data/command.json] [--command-10khz-out benches/data/command_10khz.json]
[--what all|paper|command|command_10khz] [--design JSON] [--rt-budget N]``
(``--design``: other keywords of ``refgov.command.design_command_governor`` for the command
exports, for example ``'{"block_ones": 4}'``; ``--rt-budget``: the ``rt`` run's budget, default
the real-time setting at the export's sample period, ``refgov.command.rt_max_iter(ts)``: 5 at
1 ms, 3 at 0.1 ms; docs/beyond.md, "A design for the 20 us budget").
The loop, rows and trajectories come from ``refgov`` (``models``, ``admissible`` and the Rust
``_core.simulate``). Pruning is an exact LP redundancy test in (x, r); for the paper's
kappa = 75 set it removes no row (every row is a facet), so the two paper cases carry the same
152 rows.

``benches/data/command.json`` (``--what command``): the command governor of issue 6 for the same
loop and limit, ``refgov.command.design_command_governor(paper_loop(), 6.0)`` with the default
settings: every argument of the Rust ``CommandGovernor::new`` (``h``, ``fx``, ``fr``, ``a``,
``b0``, ``bx``, ``br``, ``mu``, ``step_of``, ``mu_late``, ``l_row``, ``d``, ``u_lim``, the
warm-start ``shift`` that ``refgov.command.core_governor`` passes and the design's deadline
tolerance ``deadline_tol`` [um]), and for each iteration budget (the real-time
``rt_max_iter(ts)`` and the default 60) the governed 100 N impulse response it produces
itself, in sample order (``states``, ``r``, ``u``, ``iterations``, ``status``), from
``refgov.command.simulate_rust``. Its states depend on the budget (warm starts, deadline search),
so each budget's case replays its own trajectory.

``benches/data/command_10khz.json`` (``--what command_10khz``; not part of ``all``: its design
takes about 10 s of LPs): the same for the paper's stage at a 0.1 ms sample period (the loop of
``refgov reproduce --ts 1e-4``: ``paper_loop(ts=1e-4)``, the PID re-discretized), the 100 N x
1 ms disturbance as 10 samples, the time-based design
(``design_command_governor(cl, 6.0, time_based=True)``: 800 samples in 22 blocks), 1000
samples (100 ms) per budget, and the certification data (``check``: every argument of the Rust
``CheckData``, the terminal set's 1536 rows included), so that the bench times the certified
step ``refgov reproduce`` runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from refgov import _core, admissible, command, models
from refgov.constraints import Constraints

ROOT = Path(__file__).resolve().parents[2]
KAPPA = 75  # FACTS.md: determination index of the constant-reference set for |u| <= 6 N
U_LIM_N = 6.0
IMPULSE_N = 100.0
COMMAND_SAMPLES = 600  # as refgov.command.compare_methods (refgov reproduce)
COMMAND_BUDGETS = {"rt": command.rt_max_iter(1e-3), "full": 60}  # 60: CommandOptions::default()
TS_10KHZ = 1e-4  # s
IMPULSE_SAMPLES_10KHZ = 10  # 100 N for 1 ms
#: The 0.1 ms exports' budgets: the real-time setting at that period (refgov.command.rt_max_iter).
COMMAND_10KHZ_BUDGETS = {"rt": command.rt_max_iter(TS_10KHZ), "full": 60}
COMMAND_10KHZ_SAMPLES = 1000  # 100 ms: settled (the bound is 36.9 ms)


def from_refgov(samples: int) -> dict:
    """Loop, rows and trajectories from ``refgov`` (models, admissible, the Rust core)."""
    cl = models.paper_loop()
    raw, pruned = admissible.admissible_set(cl, U_LIM_N, kappa=KAPPA)
    a, b, c = cl.a, np.ravel(cl.b), np.ravel(cl.c)
    w = np.zeros(samples)
    w[0] = IMPULSE_N
    blocks = cl.sim_blocks()
    free = _core.simulate(**blocks, w=w)
    gov = _core.Governor(a, b, c, raw.h, raw.g, raw.m, current_rows=raw.q)
    governed = _core.simulate(**blocks, w=w, governor=gov)
    return {
        "source": "refgov.models.paper_loop, refgov.admissible.admissible_set(kappa=75), "
        "refgov._core.simulate",
        "a": a,
        "b": b,
        "c": c,
        "h": raw.h,
        "g": raw.g,
        "m": raw.m,
        "pruned_index": np.asarray(pruned.index),
        "h_pruned": pruned.h,
        "g_pruned": pruned.g,
        "m_pruned": pruned.m,
        "free": free,
        "governed": governed,
    }


def command_data(
    samples: int = COMMAND_SAMPLES,
    ts: float = 1e-3,
    impulse_samples: int = 1,
    time_based: bool = False,
    with_check: bool = False,
    design_kw: dict | None = None,
    budgets: dict[str, int] | None = None,
    limits: dict[str, float] | None = None,
    work_budgets: dict[str, int | None] | None = None,
) -> dict:
    """The command governor's design and its own governed impulse responses (SI units), for
    the paper's stage at the sample period ``ts`` [s], the impulse lasting ``impulse_samples``;
    ``with_check``: the certification data too (key ``check``); ``design_kw``: other keywords
    of ``design_command_governor`` (default: none, the default design); ``budgets``: the runs'
    iteration budgets by name (default :data:`COMMAND_BUDGETS`); ``limits``: the other limits
    of :class:`refgov.constraints.Constraints` (``stroke`` [m], ``v_max`` [m/s], ``du_max``
    [N per sample]; default none: ``|u| <= 6 N`` only); ``work_budgets``: the runs' work
    budgets per step by name [instructions] (default: the real-time setting's,
    :func:`refgov.command.rt_work_budget`, for ``rt``, none for the others; a name mapped to
    None: none)."""
    cl = models.paper_loop(ts=ts)
    cons = Constraints(u_lim=U_LIM_N, **limits) if limits else U_LIM_N
    design = command.design_command_governor(
        cl, cons, **{"time_based": time_based, **(design_kw or {})}
    )
    kw = design.core_kwargs()
    # core_governor's warm start: the leading one-sample blocks shift by one sample.
    shift = next((k for k, bl in enumerate(design.blocks) if bl != 1), len(design.blocks))
    w = np.zeros(samples)
    w[:impulse_samples] = IMPULSE_N
    call = "paper_loop()" if ts == 1e-3 else f"paper_loop(ts={ts:g})"
    extra = ", time_based=True" if time_based else ""
    data: dict = {
        "description": (
            "command governor (issue 6) of the paper loop, |u| <= 6 N, default design; per "
            "budget the states of its own governed 100 N impulse response, in order"
            if ts == 1e-3 and impulse_samples == 1 and not time_based
            else f"command governor (issue 6) of the paper loop at Ts = {ts:g} s, |u| <= 6 N, "
            f"{'time-based' if time_based else 'default'} design; per budget the states of its "
            f"own governed response to 100 N for {impulse_samples} samples, in order"
        ),
        "source": f"refgov.command.design_command_governor({call}, 6.0{extra}"
        + (f", Constraints(u_lim=6.0, **{limits!r})" if limits else "")
        + "".join(f", {k}={v!r}" for k, v in (design_kw or {}).items())
        + "), refgov.command.simulate_rust",
        "ts": ts,
        "u_lim": U_LIM_N,
        "impulse": IMPULSE_N,
        "impulse_samples": impulse_samples,
        "samples_per_trajectory": samples,
        "blocks": list(design.blocks),
        "shift": shift,
        "nz": design.nz,
        "rows": int(design.a.shape[0]),
        "info": {
            k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in design.info.items()
        },
    }
    for key in ("h", "fx", "fr", "a", "b0", "bx", "br", "mu", "step_of", "mu_late", "l_row"):
        data[key] = np.asarray(kw[key] if kw[key] is not None else [], dtype=float).tolist()
    data["d"] = float(kw["d"])
    data["deadline_tol"] = float(kw["deadline_tol"])
    # The per-sample algorithm the design is made for and its runs below used (the latency
    # bench replays them with `--solver` set to it).
    data["solver"] = design.solver
    if with_check and design.check is not None:
        data["check"] = {
            k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else float(v))
            for k, v in design.check.items()
        }
    data["budgets"] = {}
    works = dict(work_budgets or {})
    if "rt" not in works:
        works["rt"] = command.rt_work_budget(design)
    for name, max_iter in (budgets or COMMAND_BUDGETS).items():
        work = works.get(name)
        kw = {} if work is None else {"work_budget": work}
        tr = command.simulate_rust(cl, design, w, max_iter=max_iter, **kw)
        data["budgets"][name] = {
            "max_iter": max_iter,
            "work_budget": work,
            "states": np.asarray(tr["x"]).tolist(),
            "r": np.asarray(tr["r"]).tolist(),
            "u": np.asarray(tr["u"]).tolist(),
            "iterations": np.asarray(tr["iterations"]).astype(int).tolist(),
            "status": np.asarray(tr["status"]).astype(int).tolist(),
            "u_peak": float(np.abs(tr["u"]).max()),
        }
        if "guarantee" in tr:
            g = np.asarray(tr["guarantee"]).astype(int)
            data["budgets"][name]["guarantee"] = g.tolist()
    return data


def write_command(out: Path, samples: int = COMMAND_SAMPLES, **kw: object) -> None:
    """Writes the command governor's benchmark data to ``out`` (``kw``: :func:`command_data`)."""
    data = command_data(samples, **kw)  # type: ignore[arg-type]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, separators=(",", ":")) + "\n")
    runs = ", ".join(
        f"{k}: max_iter {v['max_iter']}, work budget {v['work_budget']}, "
        f"{max(v['iterations'])} iterations at most, "
        f"peak |u| {v['u_peak']:.6f} N"
        for k, v in data["budgets"].items()
    )
    print(f"wrote {out}: nz {data['nz']}, {data['rows']} rows, {samples} states per run ({runs})")


def main() -> None:
    """Build the data and write the JSON file(s)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benches" / "data" / "paper.json")
    ap.add_argument("--samples", type=int, default=1000, help="samples per trajectory (1 ms each)")
    ap.add_argument("--command-out", type=Path, default=ROOT / "benches" / "data" / "command.json")
    ap.add_argument("--command-samples", type=int, default=COMMAND_SAMPLES)
    ap.add_argument(
        "--command-10khz-out",
        type=Path,
        default=ROOT / "benches" / "data" / "command_10khz.json",
    )
    ap.add_argument("--what", choices=("all", "paper", "command", "command_10khz"), default="all")
    ap.add_argument(
        "--design",
        default="{}",
        help="other keywords of refgov.command.design_command_governor, as JSON (the command "
        "exports; default: the default design)",
    )
    ap.add_argument(
        "--constraints",
        default="{}",
        help="other limits of the command exports as JSON (refgov.constraints.Constraints: "
        '"stroke" [m], "v_max" [m/s], "du_max" [N per sample]; default none)',
    )
    ap.add_argument(
        "--rt-work-budget",
        default=None,
        help="work budget per step of the 'rt' run [instructions] ('none': none; default "
        "refgov.command.rt_work_budget of the design)",
    )
    ap.add_argument(
        "--rt-budget",
        type=int,
        default=None,
        help="iteration budget of the exports' 'rt' run (default the real-time setting at the "
        "export's sample period, refgov.command.rt_max_iter: 5 at 1 ms, 3 at 0.1 ms)",
    )
    args = ap.parse_args()
    design_kw = json.loads(args.design)
    rt = {} if args.rt_budget is None else {"rt": args.rt_budget}
    budgets = {**COMMAND_BUDGETS, **rt}
    limits = json.loads(args.constraints)
    works: dict[str, int | None] = {}
    if args.rt_work_budget is not None:
        works["rt"] = None if args.rt_work_budget == "none" else int(args.rt_work_budget)

    if args.what == "command_10khz":
        write_command(
            args.command_10khz_out,
            COMMAND_10KHZ_SAMPLES,
            ts=TS_10KHZ,
            impulse_samples=IMPULSE_SAMPLES_10KHZ,
            time_based=True,
            with_check=True,
            design_kw=design_kw,
            budgets={**COMMAND_10KHZ_BUDGETS, **rt},
            limits=limits,
            work_budgets=works,
        )
        return
    if args.what in ("all", "command"):
        # The certified design refgov reproduce runs: the benchmark certifies every plan too.
        write_command(
            args.command_out,
            args.command_samples,
            with_check=True,
            design_kw=design_kw,
            budgets=budgets,
            limits=limits,
            work_budgets=works,
        )
    if args.what == "command":
        return
    src = from_refgov(args.samples)
    free, governed = src.pop("free"), src.pop("governed")
    umax_free = float(np.abs(free["u"]).max())
    umax_gov = float(np.abs(governed["u"]).max())
    states = np.vstack([free["x"], governed["x"]])
    data = {
        "description": "paper closed loop (M = 14 kg, Ts = 1 ms, PID 4 poles at -2 pi 10 rad/s, "
        "Tustin), rows of |u| <= 6 N for i = 0..kappa, states of the 100 N impulse response "
        "without and with the governor",
        "kappa": KAPPA,
        "q": 2,
        "u_lim": U_LIM_N,
        "impulse": IMPULSE_N,
        "horizon": 3,
        "beta": 10.0,
        "samples_per_trajectory": args.samples,
        "u_peak_without_governor": umax_free,
        "u_peak_with_governor": umax_gov,
    }
    for key, val in src.items():
        data[key] = val.tolist() if isinstance(val, np.ndarray) else val
    data["states"] = states.tolist()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, separators=(",", ":")) + "\n")
    print(
        f"wrote {args.out} from {src['source']}: {len(data['g'])} raw rows, "
        f"{len(data['g_pruned'])} pruned, {len(states)} states, "
        f"peak |u| {umax_free:.2f} N free, {umax_gov:.3f} N governed"
    )


if __name__ == "__main__":
    main()
