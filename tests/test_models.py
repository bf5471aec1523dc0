"""Stage models, PID design and closed-loop assembly (refgov.models)."""

from __future__ import annotations

import numpy as np
import pytest

from refgov import simulate
from refgov.models import (
    Controller,
    ParameterError,
    Plant,
    build_closed_loop,
    design_pid,
    paper_loop,
    rigid_body,
)

M, TS, F = 14.0, 1e-3, 10.0


def test_rigid_body_zoh_is_exact() -> None:
    p = rigid_body(M, TS)
    np.testing.assert_allclose(p.ap, [[1.0, TS], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(p.bp, [TS**2 / (2 * M), TS / M], rtol=1e-12)
    np.testing.assert_allclose(p.cp, [1.0, 0.0])
    np.testing.assert_allclose(p.bw, p.bp)
    assert p.mass == M


def test_pid_parallel_form_matches_transfer_function() -> None:
    d = design_pid(M, F)
    w = 2 * np.pi * F
    for s in (1j * 3.0, 0.5 + 40j, 200.0 + 0j, 1j * 1e3):
        c_tf = np.polyval(d.num, s) / np.polyval(d.den, s)
        c_par = d.kp + d.ki / s + d.kd * s / (d.tau * s + 1)
        assert abs(c_tf - c_par) <= 1e-9 * abs(c_tf)
    assert d.tau == pytest.approx(1 / (4 * w))
    assert d.kp > 0 and d.ki > 0 and d.kd > 0
    # All four continuous closed-loop poles at -w (a quadruple root: numerically split ~1e-4).
    np.testing.assert_allclose(d.continuous_poles, -w, rtol=1e-3)


def test_tustin_controller_matches_c_of_s_on_the_unit_circle() -> None:
    k = Controller.pid(M, F, TS)
    d = k.design
    assert d is not None
    for f in (0.5, 10.0, 100.0, 400.0):
        z = np.exp(1j * 2 * np.pi * f * TS)
        cz = k.cc @ np.linalg.solve(z * np.eye(k.n) - k.ac, k.bc) + k.dc
        s = 2 / TS * (z - 1) / (z + 1)
        cs = np.polyval(d.num, s) / np.polyval(d.den, s)
        assert abs(cz - cs) <= 1e-8 * abs(cs)


def test_closed_loop_matrices_match_the_block_update() -> None:
    cl = paper_loop(M, F, TS)
    p, k = cl.plant, cl.controller
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.normal(size=cl.n) * [1e-5, 1e-3, 1e-7, 1e-7]
        r, w = rng.normal() * 1e-5, rng.normal()
        xp, xc = x[: p.n], x[p.n :]
        e = r - p.cp @ xp
        u = k.cc @ xc + k.dc * e
        nxt = np.concatenate([p.ap @ xp + p.bp * (u + w), k.ac @ xc + k.bc * e])
        np.testing.assert_allclose(cl.a @ x + cl.b * r + cl.bw * w, nxt, rtol=1e-12, atol=1e-18)
        assert cl.l @ x + cl.d * r == pytest.approx(u, rel=1e-12)
        assert cl.c @ x == pytest.approx(p.cp @ xp)


def test_closed_loop_agrees_with_the_rust_simulation() -> None:
    cl = paper_loop(M, F, TS)
    w = np.zeros(300)
    w[0] = 100.0
    out = simulate(**cl.sim_blocks(), w=w)
    x = np.zeros(cl.n)
    for k in range(w.size):
        np.testing.assert_allclose(out["x"][k], x, rtol=1e-9, atol=1e-18)
        assert out["u"][k] == pytest.approx(cl.l @ x, rel=1e-9, abs=1e-12)
        x = cl.a @ x + cl.bw * w[k]


def test_poles_and_bandwidth() -> None:
    cl = paper_loop(M, F, TS)
    assert cl.spectral_radius() < 1
    # Poles near exp(-w Ts) (the ZOH / Tustin mapping splits the quadruple pole).
    np.testing.assert_allclose(np.abs(cl.poles_s()), 2 * np.pi * F, rtol=0.5)
    bw = cl.bandwidth_hz()
    assert bw is not None and 24.0 < bw < 28.0  # FACTS.md: -3 dB near 26 Hz
    t = abs(cl.frequency_response(np.array([bw]))[0])
    assert t == pytest.approx(1 / np.sqrt(2), rel=1e-6)
    rep = cl.report()
    assert rep["pid"]["kp_N_per_m"] == pytest.approx(cl.controller.design.kp)
    assert len(rep["poles_z"]) == 4


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"mass": -1.0}, "mass"),
        ({"mass": float("nan")}, "mass"),
        ({"pole_hz": 0.0}, "pole_hz"),
        ({"pole_hz": 600.0}, "pole_hz"),  # above Nyquist
        ({"pole_hz": 300.0}, "pole_hz"),  # below Nyquist but an unstable loop
        ({"ts": float("inf")}, "ts"),
    ],
)
def test_bad_parameters_name_themselves(kwargs: dict, param: str) -> None:
    with pytest.raises(ParameterError) as err:
        paper_loop(**{"mass": M, "pole_hz": F, "ts": TS, **kwargs})
    assert err.value.param == param
    assert param in str(err.value)


def test_general_continuous_plant_goes_through_the_same_path() -> None:
    # Rigid body as a general model: the same discrete plant.
    p = Plant.from_continuous([[0, 1], [0, 0]], [0, 1 / M], [1, 0], TS)
    np.testing.assert_allclose(p.ap, rigid_body(M, TS).ap)
    assert p.mass is None and p.continuous is not None
    # A stage with a lightly damped 300 Hz mode: wr^2 / (M s^2 (s^2 + 2 zeta wr s + wr^2)).
    wr, zr = 2 * np.pi * 300.0, 0.02
    num = [wr**2]
    den = np.polymul([M, 0, 0], [1, 2 * zr * wr, wr**2])
    pr = Plant.from_transfer_function(num, den, TS)
    cl = build_closed_loop(pr, Controller.pid(M, F, TS))
    assert cl.n == 4 + 2 and cl.spectral_radius() < 1
    with pytest.raises(ParameterError):
        Plant.from_transfer_function([1.0, 0.0], [1.0, 1.0], TS)  # not strictly proper


def test_discrete_plant_and_mismatched_sample_periods() -> None:
    rb = rigid_body(M, TS)
    p = Plant.from_discrete(rb.ap, rb.bp, rb.cp, TS)
    cl = build_closed_loop(p, Controller.pid(M, F, TS))
    np.testing.assert_allclose(cl.a, paper_loop(M, F, TS).a)
    with pytest.raises(ParameterError, match="ts"):
        build_closed_loop(p, Controller.pid(M, F, 2 * TS))
    with pytest.raises(ParameterError, match="ap"):
        Plant.from_discrete(np.ones((2, 3)), [1, 1], [1, 0], TS)
