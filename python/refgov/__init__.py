"""refgov: a real-time reference governor for high-precision motion stages.

Offline design (stage and PID models, the admissible set) lives in this package; the per-sample
work (prediction, r_opt, the row scan) and batched closed-loop simulation live in the compiled
Rust core, :mod:`refgov._core`.
"""

from refgov._core import Decision, Governor, simulate

__all__ = ["Decision", "Governor", "simulate"]
__version__ = "0.1.0"
