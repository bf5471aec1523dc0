"""refgov: a real-time reference governor for high-precision motion stages.

Offline design lives in this package (:mod:`refgov.models` stage and PID, :mod:`refgov.admissible`
the admissible-set rows, :mod:`refgov.study` the paper's study, :mod:`refgov.optimal` the
time-optimal bound, :mod:`refgov.command` the planned command governor, :mod:`refgov.rt` the
real-time loop); the per-sample work (prediction, r_opt, the row scan, the command governor's
solve), batched closed-loop simulation and the 1 ms loop live in the compiled Rust core,
:mod:`refgov._core`.
"""

from refgov._core import (
    CommandDecision,
    CommandGovernor,
    Decision,
    Governor,
    run_loop,
    simulate,
    simulate_command,
)
from refgov.deploy import load_design

__all__ = [
    "CommandDecision",
    "CommandGovernor",
    "Decision",
    "Governor",
    "load_design",
    "run_loop",
    "simulate",
    "simulate_command",
]
__version__ = "0.1.0"
