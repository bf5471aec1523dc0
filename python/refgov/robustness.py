"""Robustness of the governor: the paper's future work, on the emulated loop (SI units).

Every case is one run of the Rust loop (``refgov._core.run_loop``, as fast as possible) against
the simulated stage: the controller and governor are designed for the nominal 14 kg model and
see only the 1 nm encoder (velocity by position difference), while the stage may differ.

Sweeps (:func:`default_cases`):

* ``mass``: true mass -30 % .. +30 % of the model's, on the encoder-only stage and on the
  emulated experiment's stage;
* ``impulse``: 25 .. 400 N; for each, the determination index kappa of the admissible set
  (Gilbert-Tan, state independent), the paper's state-based kappa, and the smallest kappa
  whose rows actually keep ``|u| <= u_lim`` over the whole response in the loop
  (``kappa_needed``, with its row count ``2 (kappa + 1)``);
* ``beta`` (``rbar = -beta r_opt``) and ``horizon`` (the MPC prediction horizon i).

Each result has the settling time (encoder samples, 1 um band), ``max|u| / u_lim`` and the
number of samples above the limit. :func:`sweep` takes any :class:`concurrent.futures.Executor`
(default: a process pool), a Dask ``distributed.Client`` or a ``multiprocessing.Pool``-like
object (Ray's ``ray.util.multiprocessing.Pool``) and shows tqdm progress;
:func:`plot` draws the figures of
``docs/robustness.md``. ``python -m refgov.robustness OUTDIR`` runs everything.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from refgov.admissible import admissible_set, kappa_at_state, paper_initial_state
from refgov.rt import design, run
from refgov.stage import StageParams

__all__ = [
    "KAPPA_GRID",
    "Case",
    "default_cases",
    "encoder_stage",
    "plot",
    "run_case",
    "sweep",
]

#: Depths tried when searching the kappa an impulse needs.
KAPPA_GRID: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 12, 15, 20, 25, 30, 40, 50, 60, 75)


def encoder_stage(mass: float = 14.0) -> StageParams:
    """The ideal rigid body seen through the 1 nm encoder only (model error in isolation)."""
    return replace(StageParams.ideal(mass), resolution=1e-9)


@dataclass(frozen=True)
class Case:
    """One robustness run. ``sweep`` names the study, ``value`` its abscissa."""

    sweep: str
    value: float
    method: str = "proposed2"
    stage: StageParams = field(default_factory=encoder_stage)
    stage_name: str = "encoder"
    impulse: float = 100.0
    beta: float = 10.0
    horizon: int = 3
    kappa: int | str = "auto"
    duration: float = 3.0
    u_lim: float = 6.0
    velocity: str = "difference"


def run_case(case: Case) -> dict[str, Any]:
    """Runs one case (a plain function of picklable data, for process pools)."""
    rows = None
    if case.kappa != "auto":
        cl, _ = design(u_lim=case.u_lim)
        rows = admissible_set(cl, case.u_lim, kappa=int(case.kappa), prune_rows=False)[0]
    res = run(
        case.method,
        case.stage,
        duration=case.duration,
        impulse=case.impulse,
        beta=case.beta,
        horizon=case.horizon,
        u_lim=case.u_lim,
        rows=rows,
        velocity=case.velocity,
    )
    c = res.control
    out: dict[str, Any] = {
        "sweep": case.sweep,
        "value": case.value,
        "method": case.method if case.velocity == "difference" else f"{case.method}_compensated",
        "stage": case.stage_name,
        "impulse": case.impulse,
        "beta": case.beta,
        "horizon": case.horizon,
        "kappa": res.info["kappa"],
        "rows": res.info["rows"],
        "mass": case.stage.mass,
        "settling_s": c["settling_s"],
        "max_abs_u_over_limit": c["max_abs_u_over_limit"],
        "samples_above_limit": c["samples_above_limit"],
        "fallback_samples": c["fallback_samples"],
    }
    return out


def default_cases(quick: bool = False) -> list[Case]:
    """The four sweeps (``quick``: a few points each, for tests)."""
    cases: list[Case] = []
    fractions = [-0.3, 0.0, 0.3] if quick else [round(f, 2) for f in np.arange(-0.3, 0.301, 0.05)]
    stages = {"encoder": encoder_stage(), "experiment": StageParams.experiment()}
    for name, st in stages.items():
        for f in fractions:
            for method in ("proposed2", "conventional2", "proposed1"):
                cases.append(
                    Case(
                        "mass",
                        f,
                        method,
                        st.with_mass_mismatch(f),
                        name,
                    )
                )
    impulses = [25.0, 100.0, 400.0] if quick else [25.0, 50.0, 100.0, 150.0, 200.0, 300.0, 400.0]
    grid = (0, 6, 75) if quick else KAPPA_GRID
    for w in impulses:
        for method in ("proposed2", "conventional2"):
            cases.append(Case("impulse", w, method, impulse=w))
        cases.append(Case("impulse", w, impulse=w, velocity="compensated"))
        for k in grid:
            cases.append(Case("impulse_kappa", w, impulse=w, kappa=k))
    betas = [0.1, 10.0, 100.0] if quick else [0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0]
    for b in betas:
        cases.append(Case("beta", b, beta=b))
    for h in [1, 3, 10] if quick else [1, 2, 3, 4, 5, 7, 10, 15, 20]:
        cases.append(Case("horizon", h, horizon=h))
    return cases


class ClientLike(Protocol):
    """A cluster client that hands out an Executor (``dask.distributed.Client``)."""

    def get_executor(self) -> cf.Executor: ...


class PoolLike(Protocol):
    """A ``multiprocessing.Pool``-like object (Ray's ``ray.util.multiprocessing.Pool``):
    ``map(fn, iterable)``; its ``imap`` is used when it has one."""

    def map(
        self, func: Callable[[Case], dict[str, Any]], iterable: Iterable[Case], /
    ) -> Iterable[dict[str, Any]]: ...


def sweep(
    cases: list[Case],
    executor: cf.Executor | ClientLike | PoolLike | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Runs every case on ``executor`` (default: a process pool over all CPUs), in order.

    Any :class:`concurrent.futures.Executor` works (a thread pool, a Dask cluster's
    ``Client(...).get_executor()``); a Dask ``distributed.Client`` itself is used through its
    executor; a pool with ``map`` (``multiprocessing.Pool``, Ray's
    ``ray.util.multiprocessing.Pool``) through its ``imap`` (or ``map``). The caller's executor
    or pool is left open. Progress: a tqdm bar on stderr."""
    own = executor is None
    if executor is not None and not isinstance(executor, cf.Executor):
        if hasattr(executor, "get_executor"):
            executor = executor.get_executor()
        elif hasattr(executor, "map"):
            return _sweep_pool(cases, executor, progress)
        else:
            raise TypeError(
                "executor: expected a concurrent.futures.Executor, a dask.distributed.Client or "
                f"a pool with map (multiprocessing.Pool, ray.util.multiprocessing.Pool), got "
                f"{type(executor).__name__}"
            )
    ex = executor or cf.ProcessPoolExecutor()
    try:
        futures = {ex.submit(run_case, c): i for i, c in enumerate(cases)}
        results: list[dict[str, Any] | None] = [None] * len(cases)
        bar = tqdm(total=len(cases), desc="robustness", unit="case", disable=not progress)
        with bar:
            for fut in cf.as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update(1)
    finally:
        if own:
            ex.shutdown()
    return [r for r in results if r is not None]


def _sweep_pool(cases: list[Case], pool: PoolLike, progress: bool) -> list[dict[str, Any]]:
    """:func:`sweep` on a ``multiprocessing.Pool``-like object: ``imap`` (ordered, lazy, so the
    bar moves as cases finish) when it has one, else ``map``."""
    run = getattr(pool, "imap", pool.map)
    results = []
    with tqdm(total=len(cases), desc="robustness", unit="case", disable=not progress) as bar:
        for r in run(run_case, cases):
            results.append(r)
            bar.update(1)
    return results


def kappa_table(results: list[dict[str, Any]], u_lim: float = 6.0) -> list[dict[str, Any]]:
    """Per impulse: the Gilbert-Tan kappa of the set, the paper's state-based kappa, and the
    kappa the loop needs: the smallest depth from which every deeper grid point settles within
    one sample of the full set (``kappa_needed``, rows ``2 (kappa + 1)``). Violations of the
    limit per depth are reported too (with the ``nearest`` fallback there are none at any
    depth: the current-sample rows depend only on measured quantities)."""
    cl, rows = design(u_lim=u_lim)
    raw = admissible_set(cl, u_lim, kappa=rows.kappa, prune_rows=False)[0]
    ts = cl.ts
    out = []
    for w in sorted({r["value"] for r in results if r["sweep"] == "impulse_kappa"}):
        pts = sorted(
            (r["kappa"], r["settling_s"], r["samples_above_limit"], r["fallback_samples"])
            for r in results
            if r["sweep"] == "impulse_kappa" and r["value"] == w
        )
        ref = pts[-1][1]

        def same(s: float | None, ref: float | None = ref) -> bool:
            if s is None or ref is None:
                return s is None and ref is None
            return abs(s - ref) <= 1.01 * ts

        needed = None
        for i, (k, _, _, _) in enumerate(pts):
            if all(same(p[1]) for p in pts[i:]):
                needed = k
                break
        kp = kappa_at_state(raw, paper_initial_state(cl, w))
        out.append(
            {
                "impulse": w,
                "kappa_gilbert_tan": rows.kappa,
                "rows_gilbert_tan": rows.rows,
                "kappa_paper_state": kp["kappa"],
                "kappa_needed": needed,
                "rows_needed": None if needed is None else 2 * (needed + 1),
                "settling_by_kappa": {int(p[0]): p[1] for p in pts},
                "violations_by_kappa": {int(p[0]): int(p[2]) for p in pts},
                "fallbacks_by_kappa": {int(p[0]): int(p[3]) for p in pts},
            }
        )
    return out


def _series(
    results: list[dict[str, Any]], sweep_name: str, method: str, stage: str = "encoder"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(value, settling [ms], max |u| / limit, samples above the limit) of one sweep's runs of
    ``method`` in ``stage``, by value."""
    pts = sorted(
        (r["value"], r)
        for r in results
        if r["sweep"] == sweep_name and r["method"] == method and r["stage"] == stage
    )
    x = np.array([p[0] for p in pts], dtype=float)
    settle = np.array([np.nan if p[1]["settling_s"] is None else p[1]["settling_s"] for p in pts])
    ratio = np.array([p[1]["max_abs_u_over_limit"] for p in pts])
    above = np.array([p[1]["samples_above_limit"] for p in pts], dtype=float)
    return x, settle * 1e3, ratio, above


def plot(results: list[dict[str, Any]], outdir: Path) -> list[Path]:
    """Figures: mass mismatch, impulse amplitude (with kappa), beta and horizon."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    styles = {"proposed2": ("C0", "Proposed 2 (RG)"), "conventional2": ("C1", "Conventional 2")}
    styles_imp = {
        **styles,
        "proposed2_compensated": ("C4", "Proposed 2, lag-compensated velocity"),
    }
    styles_p1 = {"proposed1": ("C2", "Proposed 1 (MPC, unconstrained)")}

    # Mass mismatch.
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for stage, ls in (("encoder", "-"), ("experiment", "--")):
        for method, (col, lab) in {**styles, **styles_p1}.items():
            x, s, ratio, above = _series(results, "mass", method, stage)
            if x.size == 0:
                continue
            label = f"{lab}, {stage} stage"
            axes[0].plot(x * 100, s, ls, color=col, marker="o", ms=3, label=label)
            axes[1].plot(x * 100, ratio, ls, color=col, marker="o", ms=3, label=label)
            axes[2].plot(x * 100, above, ls, color=col, marker="o", ms=3, label=label)
    axes[0].set_ylabel("settling time [ms]")
    axes[1].set_ylabel("max |u| / u_lim")
    axes[1].set_yscale("log")
    axes[2].set_ylabel("samples with |u| > u_lim")
    axes[2].set_yscale("symlog", linthresh=1)
    for ax in axes:
        ax.set_xlabel("true mass - model mass [% of 14 kg]")
        ax.grid(True, alpha=0.3)
    axes[1].axhline(1.0, color="k", lw=0.8)
    axes[0].legend(fontsize=7)
    fig.suptitle("Mass mismatch (controller and governor designed for 14 kg)")
    fig.tight_layout()
    p = outdir / "robustness_mass.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    # Impulse amplitude.
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for method, (col, lab) in styles_imp.items():
        x, s, ratio, above = _series(results, "impulse", method)
        axes[0].plot(x, s, color=col, marker="o", ms=3, label=lab)
        axes[1].plot(x, ratio, color=col, marker="o", ms=3, label=lab)
    kt = kappa_table(results)
    w = [r["impulse"] for r in kt]
    needed = [np.nan if r["kappa_needed"] is None else r["kappa_needed"] for r in kt]
    axes[2].plot(w, needed, "o-", color="C0", label="kappa needed (settles as with kappa = 75)")
    axes[2].plot(
        w, [r["kappa_paper_state"] for r in kt], "s--", color="C3", label="paper's state kappa"
    )
    axes[2].axhline(kt[0]["kappa_gilbert_tan"], color="k", lw=0.8, label="Gilbert-Tan kappa")
    axes[0].set_ylabel("settling time [ms] (3 s run; missing = not settled)")
    axes[1].set_ylabel("max |u| / u_lim")
    axes[1].axhline(1.0, color="k", lw=0.8)
    axes[2].set_ylabel("kappa (rows = 2 (kappa + 1))")
    for ax in axes:
        ax.set_xlabel("impulse amplitude [N] (1 ms)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Impulse amplitude (encoder-only stage)")
    fig.tight_layout()
    p = outdir / "robustness_impulse.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    # Beta and horizon.
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
    for row, (name, xlabel, logx) in enumerate(
        (("beta", "beta (rbar = -beta r_opt)", True), ("horizon", "horizon i [samples]", False))
    ):
        x, s, ratio, above = _series(results, name, "proposed2")
        axes[row, 0].plot(x, s, "o-", color="C0")
        axes[row, 0].set_ylabel("settling time [ms]")
        axes[row, 1].plot(x, ratio, "o-", color="C0", label="max |u| / u_lim")
        axes[row, 1].plot(x, above, "s--", color="C3", label="samples above limit")
        axes[row, 1].legend(fontsize=7)
        for ax in axes[row]:
            ax.set_xlabel(xlabel)
            ax.grid(True, alpha=0.3)
            if logx:
                ax.set_xscale("log")
    fig.suptitle("Proposed 2: beta and horizon (100 N, encoder-only stage)")
    fig.tight_layout()
    p = outdir / "robustness_beta_horizon.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    return paths


def main(argv: list[str] | None = None) -> int:
    """``python -m refgov.robustness OUTDIR [--quick]``: every sweep, figures and JSON."""
    args = list(sys.argv[1:] if argv is None else argv)
    quick = "--quick" in args
    args = [a for a in args if a != "--quick"]
    outdir = Path(args[0]) if args else Path("robustness")
    results = sweep(default_cases(quick))
    paths = plot(results, outdir)
    data = {"results": results, "kappa": kappa_table(results)}
    (outdir / "robustness.json").write_text(json.dumps(_clean(data), indent=1) + "\n")
    for p in paths:
        print(f"wrote {p}")
    return 0


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


if __name__ == "__main__":
    sys.exit(main())
