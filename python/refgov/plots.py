"""Figures in the style of the paper's Fig. 3 and Fig. 5 (matplotlib, Agg backend).

Fig. 3: Conventional 1 vs Proposed 1; Fig. 5: Conventional 2 vs Proposed 2. Panels: (a) the
reference applied to the loop [um], (b) the position error ``r* - y`` [um] on the continuous
time axis (intersample path), with the settling band, (c) the controller output [N] (ZOH
stairs) with the limit, (d, Fig. 5 only) alpha of Proposed 2. Fig. 5 also marks the
time-optimal bound (and the error of one input that reaches it, thin grey) in panel (b).
:func:`figure_beyond` compares Proposed 2, the planned command governor and the bound.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from refgov.metrics import intersample_error  # noqa: E402
from refgov.study import MethodResult, Study  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["figure3", "figure5", "figure_beyond", "save_figures"]

_STYLE = {
    "conventional": {"color": "tab:blue", "ls": "-", "lw": 1.2},
    "proposed": {"color": "tab:red", "ls": "-", "lw": 1.3},
}


def _error_path(study: Study, res: MethodResult) -> tuple[np.ndarray, np.ndarray]:
    plant = study.loop.plant
    xp = np.asarray(res.trace["x"])[:, : plant.n]
    force = np.asarray(res.trace["u"]) + study.w
    return intersample_error(plant, xp, force, 0.0, sub=20)


def _stairs(ax: Axes, t_ms: np.ndarray, v: np.ndarray, ts_ms: float, **kw: Any) -> None:
    ax.stairs(v, np.append(t_ms, t_ms[-1] + ts_ms), baseline=None, **kw)


def _label(res: MethodResult) -> str:
    s = res.metrics.settling_s
    settle = "not settled" if s is None else f"{s * 1e3:.1f} ms"
    return f"{res.label.split(' (')[0]} (settling {settle})"


_BOUND_STYLE: dict[str, Any] = {"color": "0.45", "lw": 0.9, "ls": "--"}


def _witness_error(study: Study, n_show: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Intersample error path of the bound's witness over ``n_show`` samples."""
    tr = study.bound_trace(n_show)
    if tr is None:
        return None
    return intersample_error(study.loop.plant, tr["x"], tr["u"] + tr["w"], 0.0, sub=20)


def _draw_bound(study: Study, ax: Axes, n_show: int, path: bool = True) -> None:
    """The bound on an error panel: a vertical marker at its settling time and (``path``) the
    error of one input that reaches it, thin grey."""
    b = study.time_optimal_s
    if b is None:
        return
    if path:
        # A study with a bound has its witness.
        te, e = cast(tuple[np.ndarray, np.ndarray], _witness_error(study, n_show))
        ax.plot(
            te * 1e3, e * 1e6, color="0.55", lw=0.8, zorder=1, label="an input at the bound (LP)"
        )
    ax.axvline(
        b * 1e3, **_BOUND_STYLE, label=f"time-optimal bound, |u| <= u_lim ({b * 1e3:.1f} ms)"
    )


def _figure(
    study: Study, keys: tuple[str, str], t_end: float, title: str, with_alpha: bool
) -> Figure:
    ts = study.params.ts
    n_show = min(study.params.steps, int(round(t_end / ts)))
    rows = 4 if with_alpha else 3
    fig, axes = plt.subplots(rows, 1, figsize=(7.0, 2.0 * rows + 0.6), sharex=True)
    t_ms = np.arange(n_show) * ts * 1e3
    ulim = study.params.u_lim
    for key, style in zip(keys, ("conventional", "proposed"), strict=True):
        res = study.methods[key]
        st = _STYLE[style]
        lab = _label(res)
        _stairs(axes[0], t_ms, np.asarray(res.trace["r"])[:n_show] * 1e6, ts * 1e3, **st, label=lab)
        te, e = _error_path(study, res)
        sel = te < n_show * ts
        axes[1].plot(te[sel] * 1e3, e[sel] * 1e6, **st, label=lab)
        _stairs(axes[2], t_ms, np.asarray(res.trace["u"])[:n_show], ts * 1e3, **st, label=lab)
        s = res.metrics.settling_s
        if s is not None and s < t_end:
            axes[1].axvline(s * 1e3, color=st["color"], lw=0.8, ls=":")
        if with_alpha and style == "proposed":
            a = np.asarray(res.trace["alpha"])[:n_show]
            fb = np.asarray(res.trace["status"])[:n_show] != 0
            axes[3].plot(t_ms, a, color=st["color"], lw=1.0, marker=".", ms=2.5, label="alpha")
            if np.any(fb):
                axes[3].plot(
                    t_ms[fb],
                    a[fb],
                    "o",
                    mfc="none",
                    color="k",
                    ms=4.5,
                    label="fallback (no admissible alpha)",
                )
    if keys[1] == "proposed2":
        _draw_bound(study, axes[1], n_show)
    tol_um = study.params.tol * 1e6
    axes[1].axhspan(-tol_um, tol_um, color="0.85", zorder=0, label=f"+-{tol_um:g} um band")
    limited = keys[1] != "proposed1"
    lim_kw = {"color": "k", "lw": 0.8, "ls": "-."}
    if limited or max(abs(study.methods[k].metrics.max_abs_u) for k in keys) > ulim:
        axes[2].axhline(ulim, **lim_kw, label=f"u_lim = +-{ulim:g} N")
        axes[2].axhline(-ulim, **lim_kw)
    axes[0].set_ylabel("(a) reference r\n[um]")
    axes[1].set_ylabel("(b) position error\nr* - y [um]")
    axes[2].set_ylabel("(c) controller\noutput u [N]")
    for i, ax in enumerate(axes):
        ax.grid(True, lw=0.4, alpha=0.6)
        # Panel (c): keep the legend off the limit lines.
        ax.legend(loc="center right" if i == 2 else "best", fontsize=7, framealpha=0.85)
    if with_alpha:
        axes[3].set_ylabel("(d) alpha [-]")
        a = np.asarray(study.methods[keys[1]].trace["alpha"])[:n_show]
        pad = 0.1 * max(float(np.ptp(a)), 0.1)
        axes[3].set_ylim(float(np.min(a)) - pad, float(np.max(a)) + pad)
        axes[3].axhline(1.0, color="0.5", lw=0.6)
    axes[-1].set_xlabel("time [ms] (impulse at 0)")
    axes[-1].set_xlim(0, t_end * 1e3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def figure3(study: Study, t_end: float = 0.25) -> Figure:
    """Fig. 3: Conventional 1 vs Proposed 1 (no constraint)."""
    p = study.params
    title = (
        f"Fig. 3 - impulse {p.impulse:g} N, M = {p.mass:g} kg, PID poles {p.pole_hz:g} Hz, "
        f"horizon {p.horizon}"
    )
    return _figure(study, ("conventional1", "proposed1"), t_end, title, with_alpha=False)


def figure5(study: Study, t_end: float = 0.25) -> Figure:
    """Fig. 5: Conventional 2 (clipping) vs Proposed 2 (governor, no clipping)."""
    p = study.params
    title = (
        f"Fig. 5 - u_lim = {p.u_lim:g} N, beta = {p.beta:g}, kappa = {study.raw.kappa}, "
        f"{study.rows.rows} rows"
    )
    return _figure(study, ("conventional2", "proposed2"), t_end, title, with_alpha=True)


def figure_beyond(study: Study, t_end: float | None = None) -> Figure:
    """Proposed 2 vs the planned command governor vs the time-optimal bound (issue 6).

    Panels: (a) reference, (b) position error, (c) the same error near the band, (d)
    controller output with the limit. The bound is drawn as one input sequence that reaches it
    (the LP's least-effort witness; not a governor, so it has no reference) and a vertical
    marker at the bound's settling time.
    """
    p = study.params
    ts = p.ts
    keys = [k for k in ("proposed2", "command") if k in study.methods]
    if t_end is None:
        times = [study.methods[k].metrics.settling_s for k in keys] + [study.time_optimal_s]
        longest = max([v for v in times if v is not None] + [0.0])
        t_end = float(min(p.duration, max(0.1, 1.2 * longest)))
    n_show = min(p.steps, int(round(t_end / ts)))
    t_ms = np.arange(n_show) * ts * 1e3
    fig, axes = plt.subplots(4, 1, figsize=(7.0, 8.6), sharex=True)
    styles = {
        "proposed2": {"color": "tab:red", "ls": "-", "lw": 1.2},
        "command": {"color": "tab:green", "ls": "-", "lw": 1.3},
    }
    b = study.time_optimal_s
    if b is not None:
        # A study with a bound has its witness.
        tr = cast(dict[str, np.ndarray], study.bound_trace(n_show))
        te, e = cast(tuple[np.ndarray, np.ndarray], _witness_error(study, n_show))
        lab = f"time-optimal bound ({b * 1e3:.1f} ms): an input that reaches it (LP)"
        wit = {"color": "0.3", "lw": 1.0, "ls": "--"}
        # The witness is a plant input, not a governor: it has no reference (panel a).
        axes[1].plot(te * 1e3, e * 1e6, **wit, label=lab)
        axes[2].plot(te * 1e3, e * 1e6, **wit)
        _stairs(axes[3], t_ms, tr["u"], ts * 1e3, **wit)
        for ax in axes[1:3]:
            ax.axvline(b * 1e3, color="0.3", lw=0.8, ls=":")
    for key in keys:
        res = study.methods[key]
        st = styles[key]
        ratio = study.ratio_to_bound(key)
        lab = _label(res).replace(")", "" if ratio is None else f", {ratio:.3f} x bound)")
        _stairs(axes[0], t_ms, np.asarray(res.trace["r"])[:n_show] * 1e6, ts * 1e3, **st, label=lab)
        te, e = _error_path(study, res)
        sel = te < n_show * ts
        axes[1].plot(te[sel] * 1e3, e[sel] * 1e6, **st, label=lab)
        axes[2].plot(te[sel] * 1e3, e[sel] * 1e6, **st, label=lab)
        _stairs(axes[3], t_ms, np.asarray(res.trace["u"])[:n_show], ts * 1e3, **st, label=lab)
        s = res.metrics.settling_s
        if s is not None and s < t_end:
            for ax in axes[1:3]:
                ax.axvline(s * 1e3, color=st["color"], lw=0.8, ls=":")
    tol_um = p.tol * 1e6
    for ax in axes[1:3]:
        ax.axhspan(-tol_um, tol_um, color="0.85", zorder=0, label=f"+-{tol_um:g} um band")
    axes[2].set_ylim(-5 * tol_um, 5 * tol_um)
    lim_kw = {"color": "k", "lw": 0.8, "ls": "-."}
    axes[3].axhline(p.u_lim, **lim_kw, label=f"u_lim = +-{p.u_lim:g} N")
    axes[3].axhline(-p.u_lim, **lim_kw)
    axes[3].set_ylim(-1.35 * p.u_lim, 1.35 * p.u_lim)
    axes[0].set_ylabel("(a) reference r\n[um]")
    axes[1].set_ylabel("(b) position error\nr* - y [um]")
    axes[2].set_ylabel(f"(c) error near the\nband [um] (+-{5 * tol_um:g})")
    axes[3].set_ylabel("(d) controller\noutput u [N]")
    # One legend for the runs, in the empty lower right of panel (b); (c), (d) name only the
    # band and the limit, so that no legend covers the saturated stretches of u.
    axes[1].legend(loc="lower right", fontsize=7, framealpha=0.9)
    for ax, word, loc in ((axes[2], "band", "lower right"), (axes[3], "u_lim", "center left")):
        handles, labels = ax.get_legend_handles_labels()
        keep = [i for i, lab in enumerate(labels) if word in lab][:1]
        ax.legend(
            [handles[i] for i in keep],
            [labels[i] for i in keep],
            loc=loc,
            fontsize=7,
            framealpha=0.9,
        )
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
    axes[-1].set_xlabel("time [ms] (impulse at 0)")
    axes[-1].set_xlim(0, t_end * 1e3)
    fig.suptitle(
        "Beyond the paper: Proposed 2, planned command governor, time-optimal bound\n"
        f"impulse {p.impulse:g} N, M = {p.mass:g} kg, PID poles {p.pole_hz:g} Hz, "
        f"u_lim = {p.u_lim:g} N",
        fontsize=9.5,
    )
    fig.tight_layout()
    return fig


def save_figures(study: Study, out_dir: str | Path, dpi: int = 130) -> list[Path]:
    """Writes ``fig3_conv1_vs_prop1.png``, ``fig5_conv2_vs_prop2.png`` and (when the study has
    the command governor) ``fig_beyond.png``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_end = _t_end(study)
    paths = []
    figs: list[tuple[str, Callable[[Study, float], Figure]]] = [
        ("fig3_conv1_vs_prop1.png", figure3),
        ("fig5_conv2_vs_prop2.png", figure5),
    ]
    if "command" in study.methods:
        figs.append(("fig_beyond.png", lambda st, _t: figure_beyond(st)))
    for name, fn in figs:
        fig = fn(study, t_end)
        path = out / name
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        paths.append(path)
    return paths


def _t_end(study: Study) -> float:
    """A window that shows every compared method settling (at least 250 ms)."""
    s = [
        study.methods[k].metrics.settling_s
        for k in ("conventional1", "proposed1", "conventional2", "proposed2")
        if k in study.methods
    ]
    longest = max([v for v in s if v is not None] + [0.0])
    return float(min(study.params.duration, max(0.25, 1.25 * longest)))
