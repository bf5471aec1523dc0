"""The command governor at a 0.1 ms sample period (docs/beyond.md, "At 0.1 ms"): the design
counted in samples (its horizon of ``HORIZON_S / DESIGN_TS`` samples lasts a tenth as long at
10 kHz) beside the time-based one (``time_based=True``: the same horizon in time, in blocks),
each with 60 Newton iterations and the real-time budget, on the paper's stage with the
100 N x 1 ms disturbance as 10 samples and |u| <= 6 N.

Prints one line per run (settling [ms], ratio to the time-optimal bound, peak |u|, samples over
the limit, samples after the disturbance whose applied plan is not certified for all future
samples, most Newton iterations) and writes the figure.

Usage: ``python scripts/command_10khz.py [--png docs/img/beyond_command_10khz.png]
[--samples 5000] [--budgets 60,10]`` (about 20 s CPU: the terminal set's LPs and the bound).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from refgov import command as cg
from refgov.metrics import evaluate
from refgov.models import paper_loop
from refgov.optimal import OptimalResult, time_optimal

ROOT = Path(__file__).resolve().parents[1]
TS = 1e-4  # s
IMPULSE_N = 100.0
IMPULSE_SAMPLES = 10  # 1 ms
U_LIM_N = 6.0


def main() -> None:
    """Runs the four settings, prints the table and writes the figure."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", type=Path, default=ROOT / "docs" / "img" / "beyond_command_10khz.png")
    ap.add_argument("--samples", type=int, default=5000, help="samples simulated (0.1 ms each)")
    ap.add_argument(
        "--budgets",
        default=f"60,{cg.rt_max_iter(TS)}",
        help="Newton iteration budgets, comma list (default 60 and refgov.command.rt_max_iter)",
    )
    args = ap.parse_args()
    budgets = [int(v) for v in args.budgets.split(",")]
    cl = paper_loop(ts=TS)
    p = cl.plant
    w = np.zeros(args.samples)
    w[:IMPULSE_SAMPLES] = IMPULSE_N
    opt = time_optimal(p.ap, p.bp, p.cp, w[:IMPULSE_SAMPLES], U_LIM_N, ts=TS)
    bound = opt.settling_s
    print(f"time-optimal bound {bound * 1e3:.2f} ms")
    runs: dict[str, dict[str, np.ndarray]] = {}
    n_h = round(cg.HORIZON_S / cg.DESIGN_TS)
    for label, time_based in (
        (f"{n_h} samples ({n_h * TS * 1e3:.1f} ms)", False),
        (f"time-based, {cg.HORIZON_S * 1e3:.0f} ms", True),
    ):
        t0 = time.process_time()
        design = cg.design_command_governor(cl, U_LIM_N, time_based=time_based)
        t_design = time.process_time() - t0
        print(
            f"{label}: nz {design.nz}, {design.a.shape[0]} rows, horizon "
            f"{sum(design.blocks)} samples, {design.info['terminal_rows']} terminal rows, "
            f"design {t_design:.1f} s CPU"
        )
        for budget in budgets:
            tr = cg.simulate_rust(cl, design, w, max_iter=budget)
            met = evaluate(p, tr, w)
            s = met.settling_s
            u = np.asarray(tr["u"])
            over = int(np.sum(np.abs(u) > U_LIM_N * (1 + 1e-9)))
            guarantee = np.asarray(tr["guarantee"])
            uncert = int(np.sum(guarantee[IMPULSE_SAMPLES:] != 0))  # 0: all_future
            ratio = "-" if s is None else f"{s / bound:.3f}"
            settle = "not settled" if s is None else f"{s * 1e3:.2f} ms"
            print(
                f"  {budget:>2} it.: settling {settle} ({ratio} x bound), max |u| "
                f"{met.max_abs_u:.4f} N, {over} samples over, {uncert} uncertified after the "
                f"disturbance, iterations max {int(np.max(tr['iterations']))}"
            )
            runs[f"{label}, {budget} it. ({settle})"] = tr
    plot(args.png, opt, runs, w)
    print(f"wrote {args.png}")


def plot(
    path: Path, opt: OptimalResult, runs: dict[str, dict[str, np.ndarray]], w: np.ndarray
) -> None:
    """Error and controller output of every run beside the time-optimal witness."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = min(len(w), int(round(0.08 / TS)))
    t = np.arange(shown) * TS * 1e3
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    uo = np.zeros(shown)
    n_o = min(shown, len(opt.u))
    uo[:n_o] = opt.u[:n_o]
    yo = np.full(shown, opt.y[-1])
    n_y = min(shown, len(opt.y))
    yo[:n_y] = opt.y[:n_y]
    label = f"time-optimal bound ({opt.settling_s * 1e3:.1f} ms)"
    ax1.plot(t, -yo * 1e6, "k--", lw=1, label=label)
    ax2.step(t, uo, "k--", lw=1, where="post", label=label)
    for name, tr in runs.items():
        ax1.plot(t, -np.asarray(tr["y"])[:shown] * 1e6, lw=1.1, label=name)
        ax2.step(t, np.asarray(tr["u"])[:shown], lw=1.1, where="post", label=name)
    ax1.axhspan(-1, 1, color="0.85", lw=0)
    ax1.set_ylabel("error r* - y [um]")
    ax1.set_ylim(-70, 10)
    ax1.legend(fontsize=7, loc="lower right")
    ax2.set_ylabel("controller output u [N]")
    ax2.set_xlabel("time after the disturbance starts [ms]")
    ax2.set_ylim(-1.2 * U_LIM_N, 1.2 * U_LIM_N)
    ax1.set_title(
        "Ts = 0.1 ms: 100 N for 1 ms (10 samples), |u| <= 6 N, rigid body 14 kg, PID 10 Hz",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
