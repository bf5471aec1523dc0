"""The planned command governor's columns of docs/beyond.md's "Other parameter sets" table:
settling [ms] and its ratio to each case's time-optimal bound at 60 Newton iterations and at
the real-time budget (:data:`refgov.command.RT_MAX_ITER`), one line per parameter set.

Usage: ``python scripts/command_param_table.py`` (about 1 min CPU). The other columns of that
table (Proposed 2, the classic scalar governor, the constant command governor) come from
:func:`refgov.command.compare_methods`, which runs every method and takes longer.
"""

from __future__ import annotations

import numpy as np

from refgov import command as cg
from refgov.metrics import evaluate
from refgov.models import paper_loop
from refgov.optimal import time_optimal_settling

#: name: (paper_loop kwargs, impulse [N], u_lim [N])
CASES: dict[str, tuple[dict[str, float], float, float]] = {
    "default": ({}, 100.0, 6.0),
    "impulse 50 N": ({}, 50.0, 6.0),
    "impulse 150 N": ({}, 150.0, 6.0),
    "u_lim 4 N": ({}, 100.0, 4.0),
    "M = 28 kg": ({"mass": 28.0}, 100.0, 6.0),
    "u_lim 10 N": ({}, 100.0, 10.0),
    "M = 7 kg": ({"mass": 7.0}, 100.0, 6.0),
    "PID 5 Hz": ({"pole_hz": 5.0}, 100.0, 6.0),
    "PID 20 Hz": ({"pole_hz": 20.0}, 100.0, 6.0),
}


def row(name: str, samples: int = 600) -> str:
    """One Markdown row: case, bound [ms], settling [ms] (ratio) at 60 iterations, at the
    real-time iteration budget (:func:`refgov.command.rt_max_iter`) and at the real-time
    setting (that budget and the work budget :func:`refgov.command.rt_work_budget`)."""
    kw, impulse, u_lim = CASES[name]
    cl = paper_loop(**kw)
    p = cl.plant
    bound = time_optimal_settling(p.ap, p.bp, p.cp, impulse, u_lim, ts=p.ts)
    design = cg.design_command_governor(cl, u_lim)
    w = np.zeros(samples)
    w[0] = impulse
    cells = []
    rt = cg.rt_setting(design)
    for kw_run in ({"max_iter": 60}, {"max_iter": rt["max_iter"]}, rt):
        tr = {k: np.asarray(v) for k, v in cg.simulate_rust(cl, design, w, **kw_run).items()}
        s = evaluate(p, tr, w).settling_s
        cells.append("-" if s is None else f"{s * 1e3:.2f} ({s / bound:.3f})")
    return f"| {name} | {bound * 1e3:.2f} | " + " | ".join(cells) + " |"


def main() -> None:
    """Prints the rows."""
    print(
        "| case | bound | planned, 60 it | planned, 5 it | planned, 5 it and "
        "rt_work_budget (real time) |"
    )
    print("|---|---|---|---|---|")
    for name in CASES:
        print(row(name), flush=True)


if __name__ == "__main__":
    main()
