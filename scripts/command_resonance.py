"""The planned command governor's settling on stages with a lightly damped mode: the stage of
``tests/test_study.py::test_a_stage_with_a_resonance_goes_through_the_same_path`` (the 14 kg
rigid body with a collocated 150 Hz mode, zeta 0.05, modal gain 0.3, PID 10 Hz) and its
neighbours in frequency, damping and gain (docs/beyond.md section 8, "The resonance stage").

For each stage and budget it prints the ratio of the settling time to the time-optimal bound
(100 N impulse, |u| <= 6 N, 600 samples). Usage: ``python scripts/command_resonance.py
[--budgets 60,10] [--rt-work] [--legacy-design] [--design '{"late_weight": 3e6}']``
(``--rt-work``: also the real-time setting with its work budget,
:func:`refgov.command.rt_work_budget`; about 1 min CPU per design).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from refgov import command as cg
from refgov.metrics import evaluate
from refgov.models import Controller, Plant, build_closed_loop
from refgov.optimal import time_optimal_settling

#: (frequency [Hz], damping ratio, modal gain) of the mode; the first is the test's stage.
STAGES = [
    (150.0, 0.05, 0.3),
    (140.0, 0.05, 0.3),
    (160.0, 0.05, 0.3),
    (150.0, 0.03, 0.3),
    (150.0, 0.08, 0.3),
    (150.0, 0.05, 0.2),
    (150.0, 0.05, 0.4),
    (100.0, 0.05, 0.3),
    (200.0, 0.05, 0.3),
]


def resonance_loop(f_hz: float, zeta: float, gain: float, mass: float = 14.0, ts: float = 1e-3):
    """P(s) = 1/(M s^2) + gain/(s^2 + 2 zeta w s + w^2) under the paper's PID (10 Hz poles)."""
    wr = 2 * np.pi * f_hz
    num = np.polyadd([1.0, 2 * zeta * wr, wr**2], [gain * mass, 0.0, 0.0])
    den = np.polymul([mass, 0.0, 0.0], [1.0, 2 * zeta * wr, wr**2])
    plant = Plant.from_transfer_function(num, den, ts)
    return build_closed_loop(plant, Controller.pid(mass, 10, ts))


def main() -> None:
    """Prints one line per stage: the bound [ms] and the ratio at each budget."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budgets", default=f"60,{cg.RT_MAX_ITER}", help="Newton iteration budgets")
    ap.add_argument("--legacy-design", action="store_true", help="refgov.command.LEGACY_DESIGN")
    ap.add_argument(
        "--rt-work",
        action="store_true",
        help="also the real-time setting: rt_max_iter and refgov.command.rt_work_budget",
    )
    ap.add_argument("--design", default="{}", help="design keywords as JSON")
    args = ap.parse_args()
    kw = {**(cg.LEGACY_DESIGN if args.legacy_design else {}), **json.loads(args.design)}
    budgets = [int(b) for b in args.budgets.split(",")]
    w = np.zeros(600)
    w[0] = 100.0
    for f_hz, zeta, gain in STAGES:
        cl = resonance_loop(f_hz, zeta, gain)
        p = cl.plant
        bound = time_optimal_settling(p.ap, p.bp, p.cp, 100.0, 6.0, ts=p.ts)
        design = cg.design_command_governor(cl, 6.0, **kw)
        line = f"{f_hz:5.0f} Hz zeta {zeta:.2f} gain {gain:.1f}  bound {bound * 1e3:6.2f} ms:"
        runs = [(f"{b} it.", {"max_iter": b}) for b in budgets]
        if args.rt_work:
            rt = cg.rt_setting(design)
            runs.append((f"{rt['max_iter']} it. + work {rt['work_budget']}", rt))
        for label, run in runs:
            tr = cg.simulate_rust(cl, design, w, **run)
            s = evaluate(p, {k: np.asarray(v) for k, v in tr.items()}, w).settling_s
            line += f"  {label} " + ("never" if s is None else f"{s / bound:.3f}")
        print(line, flush=True)


if __name__ == "__main__":
    main()
