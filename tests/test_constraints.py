"""The constraint description (refgov.constraints): augmented loop, outputs, least peaks."""

from __future__ import annotations

import numpy as np
import pytest

from refgov._core import simulate
from refgov.constraints import (
    Constraints,
    InfeasibleConstraint,
    augment,
    check_feasible,
    least_peaks,
    outputs,
    trace_quantities,
)
from refgov.models import ParameterError, paper_loop

PAPER = paper_loop()


def test_defaults_are_the_paper() -> None:
    c = Constraints()
    assert c.u_bounds == (-6.0, 6.0) and c.active() == ["u"] and c.is_paper
    assert augment(PAPER, c) is PAPER
    o = outputs(PAPER, c)
    assert o.names == ("u",)
    np.testing.assert_array_equal(o.cz[0], PAPER.l)
    assert o.dz[0] == PAPER.d and o.ez[0] == 0.0


@pytest.mark.parametrize(
    "kw, param",
    [
        ({"u_lim": -1.0}, "u_lim"),
        ({"u_lim": (1.0, 2.0)}, "u_lim"),
        ({"stroke": 0.0}, "stroke"),
        ({"v_max": float("nan")}, "v_max"),
        ({"du_max": "x"}, "du_max"),
    ],
)
def test_bad_limits_name_the_parameter(kw: dict, param: str) -> None:
    with pytest.raises(ParameterError) as err:
        Constraints(**kw)
    assert err.value.param == param


def test_du_needs_the_augmented_loop() -> None:
    with pytest.raises(ParameterError, match="augment"):
        outputs(PAPER, Constraints(du_max=2.0))


def test_augmented_loop_carries_u_prev_through_the_rust_simulation() -> None:
    """The extra controller state is u_{k-1}: the Rust simulation carries it unchanged and the
    outputs' du row equals the measured difference of the applied outputs."""
    cons = Constraints(stroke=72e-6, v_max=7.5e-3, du_max=2.0)
    cl = augment(PAPER, cons)
    assert cl.n == PAPER.n + 1 and cl.extra["u_prev"] == cl.n - 1
    w = np.zeros(300)
    w[0] = 100.0
    a = simulate(**PAPER.sim_blocks(), w=w, r_star=0.0)
    b = simulate(**cl.sim_blocks(), w=w, r_star=0.0)
    np.testing.assert_allclose(b["u"], a["u"], rtol=1e-12, atol=1e-12)
    x = np.asarray(b["x"])
    np.testing.assert_allclose(x[1:, -1], b["u"][:-1], rtol=1e-12, atol=1e-12)
    o = outputs(cl, cons)
    z = o.values(x, np.asarray(b["r"]))
    q = trace_quantities(cl.plant, x[:, :2], b["u"], w)
    np.testing.assert_allclose(z[:, o.names.index("du")], q["du"], atol=1e-9)
    np.testing.assert_allclose(z[:, o.names.index("v")], q["v"], atol=1e-15)
    np.testing.assert_allclose(z[:, o.names.index("stroke")], q["stroke"], atol=1e-15)


def test_stroke_mid_row_bounds_the_parabola() -> None:
    """The Bernstein row is never below the true intersample peak and at most |F| Ts^2/(8 M)
    above it (random states and forces)."""
    cons = Constraints(stroke=72e-6)
    o = outputs(PAPER, cons)
    mid = o.names.index("stroke_mid")
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2000, PAPER.n)) * np.array([5e-5, 5e-3, 1e-5, 1e-5])
    r = rng.normal(size=2000) * 1e-5
    u = x @ PAPER.l + PAPER.d * r
    q = trace_quantities(PAPER.plant, x[:, :2], u, np.zeros(2000))
    b1 = o.values(x, r)[:, mid]
    # The Bernstein hull of each interval: y(0), b1, y(1) (the rigid body's parabola at Ts).
    y1 = x[:, 0] + x[:, 1] * 1e-3 + u * 1e-6 / 28.0
    hull = np.maximum(np.maximum(np.abs(q["stroke"]), np.abs(b1)), np.abs(y1))
    assert np.all(hull >= q["stroke_between"] - 1e-18)
    gap = hull - q["stroke_between"]
    assert np.all(gap <= np.abs(u) * 1e-6 / (8 * 14.0) + 1e-18)
    assert o.stroke_margin == pytest.approx(6.0 * 1e-6 / (8 * 14.0))


def test_least_peaks_match_facts() -> None:
    """FACTS.md: 7.14 mm/s after the impulse; least position peak 63.1 um with full braking,
    70.1 um with 2 N/sample, 80.3 um with 1 N/sample (the certified figures are at most the
    Bernstein margin 0.054 um above)."""
    w = 100.0
    v = least_peaks(PAPER.plant, Constraints(v_max=5e-3), w)["v"]
    assert v.peak == pytest.approx(100.0 * 1e-3 / 14.0, rel=1e-6)
    for du, want in ((None, 63.1e-6), (2.0, 70.1e-6), (1.0, 80.3e-6)):
        lp = least_peaks(PAPER.plant, Constraints(stroke=1e-3, du_max=du), w, names=["stroke"])
        assert want - 0.06e-6 <= lp["stroke"].peak <= want + 0.11e-6, (du, lp["stroke"].peak)


def test_check_feasible_refuses_with_the_figure() -> None:
    with pytest.raises(InfeasibleConstraint) as err:
        check_feasible(PAPER.plant, Constraints(stroke=60e-6), 100.0)
    assert err.value.flag == "--stroke" and err.value.least == pytest.approx(63.1e-6, abs=0.1e-6)
    with pytest.raises(InfeasibleConstraint) as err:
        check_feasible(PAPER.plant, Constraints(v_max=5e-3), 100.0)
    assert err.value.flag == "--v-max" and err.value.least == pytest.approx(7.142857e-3, rel=1e-5)
    peaks = check_feasible(PAPER.plant, Constraints(stroke=72e-6, v_max=7.5e-3, du_max=2.0), 100.0)
    assert all(p.feasible for p in peaks.values())
