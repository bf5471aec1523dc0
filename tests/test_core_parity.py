"""The Rust step agrees with the NumPy twin to 1e-12 relative on 10,000+ random states."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from refgov._core import Governor

from reference_step import ReferenceGovernor
from systems import random_loop

POLICIES = [
    (rbar, target, rule, fallback)
    for (rbar, target), rule, fallback in itertools.product(
        # The paper's governor, its rbar = previous variant, the classic scalar governor.
        [("scaled", "r_opt"), ("previous", "r_opt"), ("previous", "r_star")],
        ["sign_aware", "literal", "positive_only"],
        ["nearest", "hold", "rbar"],
    )
]


def close(a: float, b: float, scale: float) -> bool:
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b), scale)


def on_boundary(ref: ReferenceGovernor, x: np.ndarray, r: float) -> bool:
    ends = [*ref.interval(x)[:2], *ref.interval(x, slice(0, ref.current_rows))[:2]]
    return any(np.isfinite(e) and abs(r - e) <= 1e-9 * max(1.0, abs(e)) for e in ends)


@pytest.mark.parametrize(("rbar", "target", "alpha_rule", "fallback"), POLICIES)
def test_parity_every_policy(rbar: str, target: str, alpha_rule: str, fallback: str) -> None:
    sys_ = random_loop(n=5, kappa=30, seed=42)
    kw = dict(
        horizon=3,
        weights=np.array([1.0, 0.5, 2.0]),
        beta=7.0,
        rbar=rbar,
        target=target,
        alpha_rule=alpha_rule,
        fallback=fallback,
    )
    args = [sys_[k] for k in "abchgm"]
    core = Governor(*args, **kw)
    ref = ReferenceGovernor(*args, **kw)
    rng = np.random.default_rng(7)
    statuses: dict[str, int] = {}
    mismatches = 0
    steps = 10_000
    for k in range(steps):
        scale = [0.01, 0.3, 3.0, 30.0][k % 4]
        x = scale * rng.standard_normal(5)
        r_star = 0.1 * rng.standard_normal()
        prev = ref.last_r
        mag = float(np.max(np.abs(x))) + abs(r_star) + 1e-300
        d = core.step(x, r_star)
        r, alpha, r_opt, status, guarantee = ref.step(x, r_star)
        rbar_ = -kw["beta"] * r_opt if rbar == "scaled" else prev
        delta = (r_opt if target == "r_opt" else r_star) - rbar_
        # alpha = (r - rbar) / delta is as well conditioned as that quotient, no better.
        alpha_scale = (abs(r) + abs(rbar_) + 10 * mag) / abs(delta) if delta else 1.0
        if (status, guarantee) != (d.status, d.guarantee):
            # Only a reference sitting on an interval end (where the literal rules put it) may
            # be classified differently by one rounding; anywhere else the two must agree.
            assert on_boundary(ref, x, r), (k, d, status, guarantee)
            mismatches += 1
        assert close(d.r_opt, r_opt, mag), (k, d.r_opt, r_opt)
        assert close(d.r, r, mag * 10), (k, d.r, r)
        assert close(d.alpha, alpha, max(1.0, alpha_scale)), (k, d.alpha, alpha)
        # Keep the twin's memory identical to the core's so a rounding ulp cannot compound.
        ref.last_r = d.r
        statuses[d.status] = statuses.get(d.status, 0) + 1
    assert statuses.get("invalid_input", 0) == 0
    if alpha_rule == "sign_aware":
        assert statuses.get("admissible", 0) > 0 and statuses.get("fallback", 0) > 0, statuses
    else:
        # Eq. (22) taken literally lands on an interval end at best: mostly inadmissible.
        assert statuses.get("inadmissible", 0) > 0, statuses


def test_parity_invalid_inputs() -> None:
    sys_ = random_loop(n=4, kappa=10, seed=3)
    args = [sys_[k] for k in "abchgm"]
    core, ref = Governor(*args), ReferenceGovernor(*args)
    for x, rs in [(np.full(4, np.nan), 0.0), (np.zeros(4), np.inf), (np.full(4, 1e200), 0.0)]:
        d = core.step(x, rs)
        assert (d.r, d.alpha, d.r_opt, d.status) == ref.step(x, rs)[:4]
