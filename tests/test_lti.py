"""Models from python-control and SciPy (Plant.from_lti, Controller.from_lti) and closed loops
given as matrices (ClosedLoop.from_matrices): the paper's loop made these ways gives the same
admissible set and the same governed response as paper_loop()."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.signal as sig

from refgov.admissible import admissible_set
from refgov.command import design_command_governor, simulate_rust
from refgov.design import build_governor
from refgov.models import (
    ClosedLoop,
    Controller,
    ParameterError,
    Plant,
    build_closed_loop,
    design_pid,
    paper_loop,
)

MASS, POLE_HZ, TS, U_LIM = 14.0, 10.0, 1e-3, 6.0
TOL = 1e-12


def impulse(n: int = 3000) -> np.ndarray:
    w = np.zeros(n)
    w[0] = 100.0
    return w


@pytest.fixture(scope="module")
def paper() -> dict:
    cl = paper_loop(MASS, POLE_HZ, TS)
    _, rows = admissible_set(cl, u_lim=U_LIM)
    out = cl.simulate(impulse(), governor=build_governor(cl, rows))
    return {"cl": cl, "rows": rows, "out": out}


def same_response(out: dict, ref: dict, tol: float = TOL) -> None:
    """Every trace within tol of the reference, relative to the trace's largest magnitude."""
    for key in ("r", "alpha", "r_opt", "u", "y"):
        scale = max(np.max(np.abs(ref[key])), 1e-300)
        err = np.max(np.abs(np.asarray(out[key]) - ref[key])) / scale
        assert err <= tol, (key, err)
    np.testing.assert_array_equal(out["status"], ref["status"])


def test_python_control_tf_of_the_paper_gives_the_paper_loop(paper: dict) -> None:
    """control.tf of P(s) = 1/(M s^2) and of the PID: the same model, the same admissible set
    and the same governed impulse response to 1e-12."""
    d = design_pid(MASS, POLE_HZ)
    plant = Plant.from_lti(control.tf([1.0], [MASS, 0.0, 0.0]), ts=TS)
    pid = Controller.from_lti(control.tf(d.num, d.den), ts=TS, method="tustin")
    cl = build_closed_loop(plant, pid)
    raw, rows = admissible_set(cl, u_lim=U_LIM)
    ref_cl, ref_rows = paper["cl"], paper["rows"]
    # States [position, velocity] (observability canonical form), the PID as tf2ss/Tustin.
    np.testing.assert_allclose(cl.a, ref_cl.a, rtol=TOL, atol=0)
    np.testing.assert_allclose(cl.b, ref_cl.b, rtol=TOL, atol=0)
    assert raw.kappa == 75 and rows.rows == ref_rows.rows == 152
    scale = np.abs(ref_rows.h).max(axis=1, keepdims=True)
    assert np.max(np.abs(rows.h - ref_rows.h) / scale) <= TOL
    np.testing.assert_allclose(rows.g, ref_rows.g, rtol=TOL, atol=0)
    np.testing.assert_array_equal(rows.m, ref_rows.m)
    out = cl.simulate(impulse(), governor=build_governor(cl, rows))
    same_response(out, paper["out"])
    assert np.max(np.abs(out["u"])) <= U_LIM * (1 + 1e-12)


def test_python_control_ss_of_the_paper_is_the_paper_loop(paper: dict) -> None:
    """control.ss with the paper's matrices: the very same rows and response."""
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    plant = Plant.from_lti(control.ss(a, [[0.0], [1.0 / MASS]], [[1.0, 0.0]], 0.0), ts=TS)
    d = design_pid(MASS, POLE_HZ)
    pid = Controller.from_lti(control.ss(control.tf(d.num, d.den)), ts=TS)
    cl = build_closed_loop(plant, pid)
    _, rows = admissible_set(cl, u_lim=U_LIM)
    np.testing.assert_allclose(plant.ap, paper["cl"].plant.ap, rtol=0, atol=0)
    assert rows.rows == paper["rows"].rows
    out = cl.simulate(impulse(), governor=build_governor(cl, rows))
    # control.ss(tf) may pick other controller coordinates: compare the response.
    same_response(out, paper["out"])


def test_scipy_models_every_form(paper: dict) -> None:
    d = design_pid(MASS, POLE_HZ)
    ref = paper["cl"]
    tf = sig.lti([1.0], [MASS, 0.0, 0.0])
    for model in (tf, tf.to_ss(), tf.to_zpk()):
        plant = Plant.from_lti(model, ts=TS)
        cl = build_closed_loop(plant, Controller.pid(MASS, POLE_HZ, TS))
        np.testing.assert_allclose(
            np.sort_complex(cl.poles()), np.sort_complex(ref.poles()), rtol=1e-9
        )
    pid_tf = sig.lti(d.num, d.den)
    pid = Controller.from_lti(pid_tf, ts=TS)
    np.testing.assert_allclose(pid.ac, ref.controller.ac, rtol=TOL, atol=0)
    assert pid.dc == pytest.approx(ref.controller.dc, rel=TOL)
    pid_zpk = Controller.from_lti(pid_tf.to_zpk(), ts=TS)
    cl = build_closed_loop(ref.plant, pid_zpk)
    _, rows = admissible_set(cl, u_lim=U_LIM)
    same_response(cl.simulate(impulse(), governor=build_governor(cl, rows)), paper["out"])
    # A discrete model keeps its own dt (checked against ts when both are given).
    dt = sig.cont2discrete((d.num, d.den), TS, method="bilinear")
    dpid = Controller.from_lti(sig.dlti(dt[0].ravel(), dt[1], dt=TS))
    assert dpid.ts == TS and dpid.dc == pytest.approx(ref.controller.dc, rel=1e-12)
    with pytest.raises(ParameterError, match="^ts:.*differs"):
        Controller.from_lti(sig.dlti(dt[0].ravel(), dt[1], dt=TS), ts=2e-3)


def test_zoh_controller_and_static_gain() -> None:
    d = design_pid(MASS, POLE_HZ)
    zoh = Controller.from_lti(control.tf(d.num, d.den), ts=TS, method="zoh")
    a, b, c, dd, _ = sig.cont2discrete(sig.tf2ss(d.num, d.den), TS, method="zoh")
    np.testing.assert_allclose(zoh.ac, a, rtol=TOL)
    p = Controller.from_lti(control.tf([1.5], [1.0]), ts=TS)
    assert p.n == 0 and p.dc == 1.5


def test_bad_models_name_the_argument() -> None:
    mimo = control.ss(np.eye(2) * -1.0, np.eye(2), np.eye(2), np.zeros((2, 2)))
    with pytest.raises(ParameterError, match="^sys: must be SISO"):
        Plant.from_lti(mimo, ts=TS)
    with pytest.raises(ParameterError, match="^sys: must be SISO"):
        Controller.from_lti(sig.StateSpace(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))
    with pytest.raises(ParameterError, match="^sys: is improper"):
        Controller.from_lti(control.tf([1.0, 0.0, 0.0], [1.0, 1.0]), ts=TS)
    with pytest.raises(ParameterError, match="^sys: is improper"):
        Plant.from_lti(sig.lti([1.0, 0.0], [1.0]), ts=TS)
    with pytest.raises(ParameterError, match="^sys: the plant must be strictly proper"):
        Plant.from_lti(control.tf([1.0, 1.0], [1.0, 2.0]), ts=TS)
    with pytest.raises(ParameterError, match="^ts: required"):
        Plant.from_lti(control.tf([1.0], [1.0, 0.0, 0.0]))
    with pytest.raises(ParameterError, match="^method"):
        Controller.from_lti(control.tf([1.0], [1.0, 1.0]), ts=TS, method="euler")
    with pytest.raises(ParameterError, match="^sys: expected a python-control"):
        Plant.from_lti(([1.0], [1.0, 0.0, 0.0]), ts=TS)


def test_closed_loop_from_matrices_is_the_paper_loop(paper: dict) -> None:
    ref = paper["cl"]
    cl = ClosedLoop.from_matrices(ref.a, ref.b, ref.c, ref.l, ref.d, TS, bw=ref.bw)
    raw, rows = admissible_set(cl, u_lim=U_LIM)
    assert raw.kappa == 75 and rows.rows == paper["rows"].rows
    np.testing.assert_allclose(rows.h, paper["rows"].h, rtol=TOL, atol=0)
    np.testing.assert_allclose(rows.g, paper["rows"].g, rtol=TOL, atol=0)
    out = cl.simulate(impulse(), governor=build_governor(cl, rows))
    # The simulation realizes the loop as A - B L / D driven by u = L x + D r: the rounding of
    # that cancellation (|B L / D| >> |A| for the PID's gains) costs a digit against the
    # plant/controller form.
    same_response(out, paper["out"], tol=1e-11)
    classic = cl.simulate(
        impulse(), governor=build_governor(cl, rows, target="r_star", rbar="previous")
    )
    assert np.max(np.abs(classic["u"])) <= U_LIM * (1 + 1e-12)


def test_closed_loop_from_matrices_runs_the_command_governor(paper: dict) -> None:
    ref = paper["cl"]
    cl = ClosedLoop.from_matrices(ref.a, ref.b, ref.c, ref.l, ref.d, TS, bw=ref.bw)
    design = design_command_governor(cl, U_LIM, admissible=paper["rows"])
    out = simulate_rust(cl, design, impulse(600), max_iter=10)
    assert np.all(np.isfinite(out["u"])) and np.max(np.abs(out["u"])) <= U_LIM * (1 + 1e-9)


def test_closed_loop_from_matrices_is_validated() -> None:
    a, b, c, l_ = np.diag([0.5, 0.2]), [1.0, 0.0], [1.0, 0.0], [-1.0, 0.0]
    ClosedLoop.from_matrices(a, b, c, l_, 1.0, TS)
    with pytest.raises(ParameterError, match="^a: must be a nonempty square"):
        ClosedLoop.from_matrices(np.ones((2, 3)), b, c, l_, 1.0, TS)
    with pytest.raises(ParameterError, match="^b: expected 2 entries"):
        ClosedLoop.from_matrices(a, [1.0], c, l_, 1.0, TS)
    with pytest.raises(ParameterError, match="^l: must be finite"):
        ClosedLoop.from_matrices(a, b, c, [np.nan, 0.0], 1.0, TS)
    with pytest.raises(ParameterError, match="^d: must be finite"):
        ClosedLoop.from_matrices(a, b, c, l_, np.inf, TS)
    with pytest.raises(ParameterError, match="^ts"):
        ClosedLoop.from_matrices(a, b, c, l_, 1.0, -1.0)
    with pytest.raises(ParameterError, match="^a: the closed loop is unstable"):
        ClosedLoop.from_matrices(np.diag([1.0, 0.2]), b, c, l_, 1.0, TS)
    no_feedthrough = ClosedLoop.from_matrices(a, b, c, l_, 0.0, TS)
    with pytest.raises(ParameterError, match="^d: a closed loop from matrices needs d != 0"):
        no_feedthrough.sim_blocks()
