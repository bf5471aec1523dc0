"""The paper's experiment, emulated (docs/realtime.md): the settling table of the four
methods (and the command governor) on stage variants, and Fig. 7 / Fig. 8 style figures.

``python -m refgov.rt DIR`` writes them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from refgov.admissible import AdmissibleSet
from refgov.models import ClosedLoop
from refgov.rt.methods import COMMAND_METHODS, _command_design, design
from refgov.rt.runner import impulse_train, run
from refgov.rt.summary import _jsonable, settling_samples
from refgov.stage import StageParams

#: The paper's experimental settling times [s] (Table I methods, section IV-B).
PAPER_EXPERIMENT: dict[str, float] = {
    "conventional1": 0.198,
    "proposed1": 0.0171,
    "conventional2": 0.167,
    "proposed2": 0.112,
}

TABLE_METHODS: tuple[str, ...] = ("conventional1", "proposed1", "conventional2", "proposed2")

#: Extra columns of the experiment table (not in the paper): the planned command governor with
#: the real-time budget.
TABLE_EXTRA: tuple[str, ...] = ("command_rt",)


def _command_sim_settling(
    cl: ClosedLoop, rows: AdmissibleSet, u_lim: float, n: int
) -> dict[str, float | None]:
    """The command governor (real-time budget) in ``refgov.command.simulate_rust`` (true
    state, no loop): encoder-style settling [s] and max |u| [N]."""
    from refgov.command import rt_setting, simulate_rust

    w = impulse_train(n, 100.0)
    design = _command_design(cl, u_lim, rows)
    tr = simulate_rust(cl, design, w, **rt_setting(design))
    return {
        "settling_s": settling_samples(tr["y"], cl.plant.ts),
        "max_abs_u": float(np.max(np.abs(tr["u"]))),
    }


def command_on_stages(duration: float = 1.0, u_lim: float = 6.0) -> dict[str, Any]:
    """The planned command governor (issue 6) in the 1 ms loop, as fast as possible, after a
    100 N, 1 ms impulse, on the ideal stage (lag-compensated and position-difference
    velocity), the ideal stage with the 1 nm encoder, and the emulated experiment's stage
    (:meth:`StageParams.experiment`, with the position-difference and the lag-compensated
    velocity), for the real-time budget (``command_rt``) and the
    default 60 iterations (``command``); Proposed 2 alongside.

    Returns ``{"time_optimal_s": bound [s], "stages": {label: {method: control summary +
    ratio_to_bound, budget_samples, max_iterations}}}``; settling as in the experiment table
    (encoder samples, 1 um band), the bound from :func:`refgov.optimal.time_optimal_settling`
    on the nominal plant.
    """
    from refgov.optimal import time_optimal_settling

    cl, _ = design(u_lim=u_lim)
    p = cl.plant
    bound = time_optimal_settling(p.ap, p.bp, p.cp, 100.0, u_lim, ts=p.ts)
    exp = StageParams.experiment()
    stages = [
        ("ideal stage, lag-compensated velocity", StageParams.ideal(), "compensated"),
        ("ideal stage, position-difference velocity", StageParams.ideal(), "difference"),
        ("ideal stage + 1 nm encoder", exp.only("quantization"), "difference"),
        ("emulated experiment (all)", exp, "difference"),
        ("emulated experiment (all), lag-compensated velocity", exp, "compensated"),
    ]
    out: dict[str, Any] = {}
    for label, st, vel in stages:
        row: dict[str, Any] = {}
        for m in (*COMMAND_METHODS, "proposed2"):
            res = run(m, st, duration=duration, velocity=vel, u_lim=u_lim)
            c = dict(res.control)
            s = c["settling_s"]
            c["ratio_to_bound"] = None if s is None else s / bound
            if m in COMMAND_METHODS:
                c.pop("fallback_samples")
                c["budget_samples"] = int(np.sum(res.trace["status"] == 1))
                c["max_iterations"] = int(np.nanmax(res.trace["alpha"]))
            row[m] = c
        out[label] = row
    return {"time_optimal_s": bound, "stages": out}


def experiment_table(duration: float = 3.0) -> list[dict[str, Any]]:
    """Settling times [s] (encoder samples) of the four methods, one row per stage variant:
    the simulation with the true state (what the paper's simulation assumes), the loop on the
    ideal stage with a lag-compensated velocity, the loop with the position-difference
    velocity (what the controller can see), each non-ideality of
    :meth:`StageParams.experiment` alone on top of that, and all of them together."""
    from refgov.stage import NONIDEALITIES
    from refgov.study import run_study

    study = run_study(variants=False, beyond=False)
    cl, aset = design()
    cg = _command_sim_settling(cl, aset, 6.0, int(round(duration / 1e-3)))
    rows = [
        {
            "stage": "simulation: true state, no loop (refgov.study)",
            **{m: study.methods[m].extra["settling_sample_resolution_s"] for m in TABLE_METHODS},
            **{f"{m}_max_abs_u": study.methods[m].metrics.max_abs_u for m in TABLE_METHODS},
            "command_rt": cg["settling_s"],
            "command_rt_max_abs_u": cg["max_abs_u"],
        }
    ]
    exp = StageParams.experiment()
    variants: list[tuple[str, StageParams, str]] = [
        ("ideal stage, lag-compensated velocity", StageParams.ideal(), "compensated"),
        ("ideal stage, position-difference velocity", StageParams.ideal(), "difference"),
    ]
    for name in NONIDEALITIES:
        variants.append((f"+ {name} only", exp.only(name), "difference"))
    variants.append(("emulated experiment (all)", exp, "difference"))
    for label, st, vel in variants:
        row: dict[str, Any] = {"stage": label}
        for m in TABLE_METHODS + TABLE_EXTRA:
            c = run(m, st, duration=duration, velocity=vel).control
            row[m] = c["settling_s"]
            row[f"{m}_max_abs_u"] = c["max_abs_u"]
        rows.append(row)
    return rows


def experiment_figures(outdir: Path, duration: float = 0.3) -> list[Path]:
    """Fig. 7 / Fig. 8 style figures of the emulated experiment: reference, position, error
    and controller output of Conventional 1 vs Proposed 1, and Conventional 2 vs Proposed 2."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    exp = StageParams.experiment()
    paths = []
    for fig_no, pair in ((7, ("conventional1", "proposed1")), (8, ("conventional2", "proposed2"))):
        fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
        for method, col in zip(pair, ("C1", "C0"), strict=True):
            res = run(method, exp, duration=duration)
            tr = res.trace
            t = np.arange(tr["y"].size) * 1e-3 * 1e3
            s = res.control["settling_s"]
            lab = f"{method} (settling {_ms(s)} ms)"
            axes[0, 0].plot(t, tr["r"] * 1e6, color=col, label=lab)
            axes[0, 1].plot(t, tr["y"] * 1e6, color=col, label=lab)
            axes[1, 0].plot(t, -tr["y"] * 1e6, color=col, label=lab)
            axes[1, 1].plot(t, tr["u"], color=col, label=lab)
        axes[0, 0].set_ylabel("(a) reference r [um]")
        axes[0, 1].set_ylabel("(b) encoder position y [um]")
        axes[1, 0].set_ylabel("(c) error r* - y [um] (band +-1 um)")
        axes[1, 0].set_ylim(-5, 5)
        for v in (-1, 1):
            axes[1, 0].axhline(v, color="k", lw=0.6, ls=":")
        axes[1, 1].set_ylabel("(d) controller output u [N]")
        if fig_no == 8:
            for v in (-6, 6):
                axes[1, 1].axhline(v, color="k", lw=0.6, ls=":")
        else:
            axes[1, 1].set_yscale("symlog", linthresh=10)
        for ax in axes.ravel():
            ax.set_xlabel("time [ms]")
            ax.grid(True, alpha=0.3)
        axes[0, 1].legend(fontsize=8)
        fig.suptitle(
            f"Emulated experiment, Fig. {fig_no} style: 100 N for 1 ms, 1 ms loop in Rust, "
            "non-ideal stage"
        )
        fig.tight_layout()
        p = outdir / f"rt_fig{fig_no}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    return paths


def _ms(v: float | None) -> str:
    return "not settled" if v is None else f"{v * 1e3:.1f}"


def _experiment_main(argv: list[str]) -> int:
    outdir = Path(argv[0]) if argv else Path("rt_experiment")
    outdir.mkdir(parents=True, exist_ok=True)
    table = experiment_table()
    cols = TABLE_METHODS + TABLE_EXTRA
    head = "| stage | " + " | ".join(cols) + " |"
    print(head)
    print("|" + "---|" * (len(cols) + 1))
    for row in table:
        cells = [_ms(row[m]) for m in cols]
        print(f"| {row['stage']} | " + " | ".join(cells) + " |")
    paper = [f"{PAPER_EXPERIMENT[m] * 1e3:.1f}" for m in TABLE_METHODS] + ["-"] * len(TABLE_EXTRA)
    print("| paper, experiment | " + " | ".join(paper) + " |")
    (outdir / "rt_experiment.json").write_text(json.dumps(_jsonable(table), indent=1) + "\n")
    for p in experiment_figures(outdir):
        print(f"wrote {p}")
    return 0
