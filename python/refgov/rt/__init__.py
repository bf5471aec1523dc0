"""The 1 ms control loop against the simulated stage, from Python (SI units).

The loop runs in Rust (``refgov._core.run_loop``, ``crates/refgov-rt``): each period it reads
the quantized encoder, estimates the velocity by position difference, steps the governor on the
*estimated* closed-loop state ``x = [y, v_est, x_c]``, updates the discrete PID and writes the
force, in real time (absolute ``clock_nanosleep`` deadlines) or as fast as possible in
simulated time. The package's parts:

* :mod:`refgov.rt.methods` - the four methods of the paper's Table I (and the command
  governor) for it (:func:`method_options`, :func:`design`);
* :mod:`refgov.rt.runner` - one run of a method on a stage (:func:`run`, :func:`impulse_train`);
* :mod:`refgov.rt.summary` - evaluation of a run (:func:`control_summary`,
  :func:`timing_summary`, :func:`settling_samples`);
* :mod:`refgov.rt.pyloop` - the baseline a user would write: the same cycle as a plain Python
  loop at 1 ms with ``time.sleep`` to absolute deadlines, timed the same way
  (:func:`python_loop`);
* :mod:`refgov.rt.cli` - the ``refgov rt`` subcommand (:func:`add_parser`);
* :mod:`refgov.rt.experiment` - the paper's experiment, emulated (``python -m refgov.rt DIR``).

Disturbances enter as in the paper's experiment: a software force added to the actuator
command (``w``, N per period).
"""

from __future__ import annotations

from refgov.rt.cli import add_parser
from refgov.rt.experiment import (
    PAPER_EXPERIMENT,
    TABLE_EXTRA,
    TABLE_METHODS,
    command_on_stages,
    experiment_figures,
    experiment_table,
)
from refgov.rt.methods import COMMAND_METHODS, METHODS, design, method_options
from refgov.rt.pyloop import python_loop
from refgov.rt.runner import RunResult, impulse_train, run
from refgov.rt.summary import control_summary, settling_samples, timing_summary

__all__ = [
    "COMMAND_METHODS",
    "METHODS",
    "PAPER_EXPERIMENT",
    "TABLE_EXTRA",
    "TABLE_METHODS",
    "RunResult",
    "add_parser",
    "command_on_stages",
    "control_summary",
    "design",
    "experiment_figures",
    "experiment_table",
    "impulse_train",
    "method_options",
    "python_loop",
    "run",
    "settling_samples",
    "timing_summary",
]
