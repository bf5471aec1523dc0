"""The binding: clear errors, invalid input handled, the stub matches, the promise holds."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import numpy as np
import pytest

import refgov._core as core
from refgov.admissible import admissible_set
from refgov.design import build_governor
from refgov.models import design_pid, paper_loop

from systems import random_loop

SYS = random_loop(n=4, kappa=20, seed=1)
ARGS = [SYS[k] for k in "abchgm"]


@pytest.mark.parametrize(
    ("index", "bad", "name"),
    [
        (0, np.zeros((4, 3)), "a"),
        (0, np.full((4, 4), np.nan), "a"),
        (1, np.zeros(3), "b"),
        (2, np.zeros(5), "c"),
        (3, np.zeros((42, 3)), "h"),
        (4, np.zeros(7), "g"),
        (5, np.full(42, np.inf), "m"),
        (1, "text", "b"),
    ],
)
def test_constructor_errors_name_the_argument(index: int, bad: object, name: str) -> None:
    args = list(ARGS)
    args[index] = bad
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        core.Governor(*args)


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"horizon": 0}, "horizon"),
        ({"beta": -1.0}, "beta"),
        ({"beta": float("nan")}, "beta"),
        ({"rbar": "nope"}, "rbar"),
        ({"alpha_rule": "nope"}, "alpha_rule"),
        ({"fallback": "nope"}, "fallback"),
        ({"current_rows": 1000}, "current_rows"),
        ({"weights": np.ones(2)}, "weights"),
        ({"weights": -np.ones(3)}, "weights"),
        ({"r0": float("inf")}, "r0"),
    ],
)
def test_option_errors_name_the_option(kw: dict, name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        core.Governor(*ARGS, **kw)


def test_layouts_and_dtypes_give_the_same_decisions() -> None:
    gov_c = core.Governor(*ARGS)
    gov_f = core.Governor(
        np.asfortranarray(SYS["a"]),
        SYS["b"].tolist(),
        SYS["c"],
        np.asfortranarray(SYS["h"]),
        SYS["g"],
        SYS["m"],
    )
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = rng.standard_normal(8)[::2]  # a strided, non-contiguous view
        d1, d2 = gov_c.step(np.ascontiguousarray(x), 0.1), gov_f.step(x, 0.1)
        assert (d1.r, d1.alpha, d1.status) == (d2.r, d2.alpha, d2.status)
    assert gov_c.step([0.0, 0.0, 0.0, 0.0], 0.0).status == "admissible"


def test_step_shape_error_and_invalid_values() -> None:
    gov = core.Governor(*ARGS)
    with pytest.raises(ValueError, match=r"^x: expected shape \(4,\)"):
        gov.step(np.zeros(3), 0.0)
    good = gov.step(np.full(4, 0.01), 0.0)
    for x, rs in [([np.nan, 0, 0, 0], 0.0), ([0, 0, 0, 0], np.inf), ([1e300, 0, 0, 0], 0.0)]:
        d = gov.step(np.array(x, dtype=float), rs)
        assert d.status == "invalid_input"
        assert d.r == good.r and np.isfinite([d.r, d.alpha, d.r_opt]).all()
    assert gov.last_reference == good.r
    gov.reset(0.25)
    assert gov.step([np.nan] * 4, 0.0).r == 0.25
    with pytest.raises(ValueError, match="^x: contains NaN"):
        gov.interval([np.nan] * 4)


def test_simulate_errors_name_the_argument() -> None:
    blocks = paper_loop().sim_blocks()
    w = np.zeros(10)
    with pytest.raises(ValueError, match="^w: contains NaN"):
        core.simulate(**blocks, w=np.full(10, np.nan))
    with pytest.raises(ValueError, match="^r_star: expected 10"):
        core.simulate(**blocks, w=w, r_star=np.zeros(3))
    with pytest.raises(ValueError, match="^u_sat"):
        core.simulate(**blocks, w=w, u_sat=-1.0)
    bad = dict(blocks, bp=np.zeros(3))
    with pytest.raises(ValueError, match="^bp"):
        core.simulate(**bad, w=w)
    gov = core.Governor(*ARGS)
    with pytest.raises(ValueError, match="^governor"):
        core.simulate(**dict(blocks, ac=np.eye(3), bc=np.ones(3), cc=np.ones(3)), w=w, governor=gov)


def test_stub_matches_module() -> None:
    """Every public name, method and keyword of the compiled module appears in the stub."""
    stub = (Path(core.__file__).parent / "_core.pyi").read_text()
    public = {n for n in dir(core) if not n.startswith("_")}
    stub_names = set(re.findall(r"^(?:class|def) (\w+)", stub, re.M))
    assert public == stub_names, (public, stub_names)
    for cls in (core.Governor, core.Decision):
        members = {n for n in dir(cls) if not n.startswith("_")}
        block = stub.split(f"class {cls.__name__}")[1].split("\nclass ")[0].split("\ndef ")[0]
        declared = set(re.findall(r"def (\w+)\(", block))
        # PyO3's constructor is __new__ (stubtest in scripts/test.sh checks it in full).
        assert members == declared - {"__new__"}, (cls, members, declared)
    for func, block in [
        (core.simulate, stub.split("def simulate(")[1]),
        (core.Governor, stub.split("def __new__(")[1].split(") -> Self")[0]),
    ]:
        params = [p for p in inspect.signature(func).parameters if p not in ("self", "py")]
        for p in params:
            assert re.search(rf"\b{p}:", block), (func, p)


@pytest.mark.parametrize(
    ("mass", "pole_hz", "impulse", "u_lim"),
    [(14.0, 10.0, 100.0, 6.0), (5.0, 20.0, 300.0, 10.0), (30.0, 5.0, 400.0, 3.0)],
)
def test_forward_simulation_never_exceeds_the_limit(
    mass: float, pole_hz: float, impulse: float, u_lim: float
) -> None:
    """The governor's promise, checked on the plant input itself, with no clipping in the loop."""
    cl = paper_loop(mass=mass, pole_hz=pole_hz)
    _, rows = admissible_set(cl, u_lim)
    gov = build_governor(cl, rows)
    w = np.zeros(1500)
    w[0] = impulse
    out = core.simulate(**cl.sim_blocks(), w=w, governor=gov)
    assert np.all(np.abs(out["u"]) <= u_lim * (1 + 1e-9)), np.abs(out["u"]).max()
    assert np.array_equal(out["u"], out["u_cmd"])  # nothing clipped
    assert np.all(out["guarantee"] <= 1)  # never "none"
    # The impulse is far above the limit, so the empty-set fallback must have been used.
    assert np.any(out["status"] == 1)
    assert abs(out["y"][-1]) < 1e-6
    assert design_pid(mass, pole_hz) is not None
