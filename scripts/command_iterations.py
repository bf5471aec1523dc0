"""Where the command governor's penalty solver spends its iterations (docs/beyond.md, "The |u|
rows as exact bounds"): the NumPy twin ``tests/reference_command.py`` (step for step the Rust
algorithm) on the paper's 100 N case, its line search wrapped to log, per iteration, the step
length, the rows whose activity it changed and the row whose kink it stopped at (|u| bound rows,
terminal rows, band rows by weight).

Usage: ``python scripts/command_iterations.py [--budget 10] [--samples 600] [--show 0]``
(about 10 s). Prints the stop counts per row group and weight, the rows changed per iteration,
the samples that hit the budget and, with ``--show K``, the first K samples' iterations.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference_command import NumpyCommandGovernor, simulate_numpy  # noqa: E402

from refgov import command as cg  # noqa: E402
from refgov.metrics import evaluate  # noqa: E402
from refgov.models import paper_loop  # noqa: E402
from refgov.optimal import time_optimal_settling  # noqa: E402


class LoggedGovernor(NumpyCommandGovernor):
    """The twin with a per-iteration log of its line searches."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        dz = self.dz
        single = (dz.a != 0).sum(axis=1) == 1
        const = ~np.any(dz.bx != 0, axis=1) & (dz.br == 0)
        self.group = np.where(single & const, "u", np.where(dz.step_of >= 0, "band", "term"))
        self.log: list[tuple[int, str, list[tuple[float, int, str, float]]]] = []
        self._cur: list[tuple[float, int, str, float]] = []

    def _alpha(self, s: np.ndarray, hz: np.ndarray, d: np.ndarray) -> float:
        alpha = super()._alpha(s, hz, d)
        t = self.dz.a @ d
        with np.errstate(divide="ignore", invalid="ignore"):
            kink = -s / t
        near = np.flatnonzero((kink > 0) & (kink <= alpha * (1 + 1e-9)) & (self.w > 0))
        group, weight = "none", 0.0
        if alpha < 1 and near.size:
            i = near[np.argmin(np.abs(kink[near] - alpha))]
            group, weight = str(self.group[i]), float(self.w[i])
        changed = int(np.sum((s > 0) != (s + alpha * t > 0)))
        self._cur.append((alpha, changed, group, weight))
        return alpha

    def solve(self, x: np.ndarray, r_star: float) -> np.ndarray:
        self._cur = []
        z = super().solve(x, r_star)
        self.log.append((self.iterations, self.status, self._cur))
        return z


def main() -> None:
    """Runs the paper case with the logged twin and prints the summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=cg.RT_MAX_ITER, help="Newton iterations")
    ap.add_argument("--samples", type=int, default=600, help="samples simulated")
    ap.add_argument("--show", type=int, default=0, help="print the first K samples' iterations")
    args = ap.parse_args()
    cl = paper_loop()
    design = cg.design_command_governor(cl, 6.0)
    w = np.zeros(args.samples)
    w[0] = 100.0
    p = cl.plant
    bound = time_optimal_settling(p.ap, p.bp, p.cp, w[:1], 6.0, ts=p.ts)
    gov = LoggedGovernor(design, max_iter=args.budget)
    tr = simulate_numpy(cl, gov, w)
    settling = evaluate(p, tr, w).settling_s
    ratio = "-" if settling is None else f"{settling / bound:.4f}"
    sizes = {g: int(np.sum(gov.group == g)) for g in ("u", "band", "term")}
    print(f"budget {args.budget}: settling / bound {ratio}; rows per group {sizes}")
    hit = [k for k, (_, status, _) in enumerate(gov.log) if status == "budget"]
    print(f"samples at the budget: {len(hit)}: {hit}")
    stops: Counter[tuple[str, str]] = Counter()
    changed, alphas = [], []
    for _, _, cur in gov.log:
        for alpha, ch, group, weight in cur:
            stops[(group, f"{weight:.0e}")] += 1
            changed.append(ch)
            alphas.append(alpha)
    print(
        "line-search stops (row group, weight): "
        + ", ".join(f"{g} {wt}: {n}" for (g, wt), n in stops.most_common())
    )
    ch, al = np.array(changed), np.array(alphas)
    print(
        f"rows changed per iteration: median {np.median(ch):g}, mean {ch.mean():.2f}, "
        f"max {ch.max()}; step < 1 in {np.mean(al < 1):.0%} of the iterations"
    )
    for k in range(min(args.show, len(gov.log))):
        it, status, cur = gov.log[k]
        steps = " ".join(f"{a:.1e}/{c}/{g}" for a, c, g, _ in cur)
        print(f"sample {k}: {it} it. {status}: {steps}")


if __name__ == "__main__":
    main()
