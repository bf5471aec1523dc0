"""The classic scalar reference governor (``target="r_star", rbar="previous"``) on a worked
example computed by hand, through the whole offline path (admissible set, build_governor).

Plant ``x+ = 0.8 x + 0.2 u``, ``y = x`` (unit DC gain, Ts = 1 s), P controller
``u = 1.5 (r - y)``: closed loop ``x+ = 0.5 x + 0.3 r``, ``x_ss = 0.6 r``, ``u_ss = 0.6 r``,
constraint ``|u| <= 1``.

Admissible set. Holding r, ``u_i = 0.5^i u_0 + (1 - 0.5^i) u_ss``: a convex combination of the
i = 0 row and the steady-state row, so once the steady-state row is tightened to
``|0.6 r| <= 1 - eps`` every i >= 1 row is implied. Gilbert-Tan: kappa = 0, rows
``h = [-1.5, 1.5, 0, 0]``, ``g = [1.5, -1.5, 0.6, -0.6]``, ``m = [1, 1, 1 - eps, 1 - eps]``.

Governor. From ``x_0 = 0``, ``v_{-1} = 0`` toward ``r* = 2`` (not admissible: ``u_ss = 1.2``):
the largest kappa puts u on its limit, ``v_k = x_k + 2/3``, so
``x_{k+1} = 0.5 x_k + 0.3 (x_k + 2/3) = 0.8 x_k + 0.2``, i.e. ``x_k = 1 - 0.8^k``,
``v_k = 5/3 - 0.8^k``; ``kappa_0 = (2/3) / 2 = 1/3`` and, for k >= 1,
``kappa_k = (v_k - v_{k-1}) / (r* - v_{k-1}) = 0.2 0.8^(k-1) / (1/3 + 0.8^(k-1))``
(0.15, 0.141176..., ...). The u row stops binding when ``5/3 - 0.8^k > (1 - eps) / 0.6``, i.e.
``0.8^k < eps / 0.6``: for eps = 1e-3 from k = 29 on, where ``v = 0.999 / 0.6 = 1.665`` and
kappa = 0 afterwards; the loop settles at ``x = u = 0.6 v = 1 - eps``.
"""

from __future__ import annotations

import numpy as np
import pytest

import refgov._core as core
from refgov.admissible import admissible_set
from refgov.design import build_governor
from refgov.models import Controller, Plant, build_closed_loop, paper_loop

from reference_step import ReferenceGovernor

EPS = 1e-3
R_STAR = 2.0


def one_state_loop():
    plant = Plant.from_discrete([[0.8]], [0.2], [1.0], ts=1.0)
    p_controller = Controller(ac=np.zeros((0, 0)), bc=np.zeros(0), cc=np.zeros(0), dc=1.5, ts=1.0)
    return build_closed_loop(plant, p_controller)


def hand_trajectory(steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_k, v_k, kappa_k) from the closed forms of the module docstring."""
    k = np.arange(steps)
    v_ss = (1.0 - EPS) / 0.6
    k_switch = int(np.ceil(np.log(EPS / 0.6) / np.log(0.8)))  # first k with 0.8^k < eps / 0.6
    assert k_switch == 29
    v = np.where(k < k_switch, 5.0 / 3.0 - 0.8**k, v_ss)
    x = np.zeros(steps)
    for j in range(1, steps):  # x_k = 1 - 0.8^k while u binds; then the loop with v = v_ss
        x[j] = 0.5 * x[j - 1] + 0.3 * v[j - 1]
    assert np.allclose(x[:k_switch], 1.0 - 0.8 ** k[:k_switch], rtol=0, atol=1e-15)
    v_prev = np.concatenate([[0.0], v[:-1]])
    kappa = (v - v_prev) / (R_STAR - v_prev)
    closed = 0.2 * 0.8 ** (k[1:k_switch] - 1.0) / (1.0 / 3.0 + 0.8 ** (k[1:k_switch] - 1.0))
    # The difference quotient loses digits to cancellation (v_k - v_{k-1} ~ 0.8^k): 1e-13 abs.
    np.testing.assert_allclose(kappa[1:k_switch], closed, rtol=0, atol=1e-13)
    kappa[1:k_switch] = closed
    assert kappa[0] == pytest.approx(1.0 / 3.0, rel=1e-15)
    assert np.all(kappa[k_switch + 1 :] == 0.0)
    return x, v, kappa


def test_admissible_set_is_the_hand_computed_one() -> None:
    raw, rows = admissible_set(one_state_loop(), u_lim=1.0, epsilon=EPS)
    assert raw.kappa == 0 and rows.q == 2 and rows.rows == 4
    np.testing.assert_allclose(rows.h.ravel(), [-1.5, 1.5, 0.0, 0.0], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(rows.g, [1.5, -1.5, 0.6, -0.6], rtol=1e-15)
    np.testing.assert_allclose(rows.m, [1.0, 1.0, 1.0 - EPS, 1.0 - EPS], rtol=1e-15)


def test_classic_governor_reproduces_the_worked_example() -> None:
    cl = one_state_loop()
    _, rows = admissible_set(cl, u_lim=1.0, epsilon=EPS)
    gov = build_governor(cl, rows, target="r_star", rbar="previous")
    x_hand, v_hand, kappa_hand = hand_trajectory(60)
    x = 0.0
    for k in range(60):
        d = gov.step(np.array([x]), R_STAR)
        assert d.status == "admissible" and d.guarantee == "all_future", (k, d)
        assert abs(x - x_hand[k]) <= 1e-14, k
        assert abs(d.r - v_hand[k]) <= 1e-14, (k, d.r, v_hand[k])
        assert abs(d.alpha - kappa_hand[k]) <= 1e-12, (k, d.alpha, kappa_hand[k])
        assert abs(1.5 * (d.r - x)) <= 1.0 + 1e-15
        x = 0.5 * x + 0.3 * d.r
    assert x == pytest.approx(1.0 - EPS, abs=1e-9)


def test_classic_governor_in_the_batched_simulation() -> None:
    # The P controller has no states: the simulation takes a (0, 0) controller block.
    cl = one_state_loop()
    _, rows = admissible_set(cl, u_lim=1.0, epsilon=EPS)
    x_hand, v_hand, kappa_hand = hand_trajectory(60)
    out = cl.simulate(
        np.zeros(60),
        r_star=R_STAR,
        governor=build_governor(cl, rows, target="r_star", rbar="previous"),
    )
    np.testing.assert_allclose(out["r"], v_hand, rtol=0, atol=1e-14)
    np.testing.assert_allclose(out["alpha"], kappa_hand, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["x"][:, 0], x_hand, rtol=0, atol=1e-14)
    np.testing.assert_allclose(out["u"], 1.5 * (v_hand - x_hand), rtol=0, atol=1e-14)
    assert np.max(np.abs(out["u"])) <= 1.0 + 1e-15


def test_numpy_twin_reproduces_the_worked_example() -> None:
    cl = one_state_loop()
    _, rows = admissible_set(cl, u_lim=1.0, epsilon=EPS)
    x_hand, v_hand, kappa_hand = hand_trajectory(60)
    h, g, m = rows.governor_rows()
    twin = ReferenceGovernor(
        cl.a, cl.b, cl.c, h, g, m, rbar="previous", target="r_star", current_rows=rows.q
    )
    for k in range(60):
        r, alpha, _, status, _ = twin.step(np.array([x_hand[k]]), R_STAR)
        assert status == "admissible"
        assert abs(r - v_hand[k]) <= 1e-14 and abs(alpha - kappa_hand[k]) <= 1e-12, k


def test_classic_governor_on_the_paper_impulse_keeps_the_limit() -> None:
    cl = paper_loop()
    _, rows = admissible_set(cl, u_lim=6.0)
    w = np.zeros(3000)
    w[0] = 100.0
    out = core.simulate(
        **cl.sim_blocks(), w=w, governor=build_governor(cl, rows, target="r_star", rbar="previous")
    )
    assert np.max(np.abs(out["u"])) <= 6.0 * (1 + 1e-12)
    status = out["status"]
    # Fallback right after the impulse (the set at the disturbed state is empty), then admissible.
    assert status[1] == 1 and np.all(status[200:] == 0)
    assert abs(out["r"][-1]) < 1e-6 and abs(out["y"][-1]) < 1e-6
    assert np.all(np.isfinite(out["r"]))


def test_target_is_validated() -> None:
    cl = one_state_loop()
    _, rows = admissible_set(cl, u_lim=1.0)
    with pytest.raises(ValueError, match="target"):
        build_governor(cl, rows, target="r_max")
