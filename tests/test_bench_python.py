"""pytest-benchmark comparison of the Rust core called from Python against pure NumPy.

CI runs these with ``--benchmark-disable`` (each benchmarked function runs once), so they are
quick; ``pytest tests/test_bench_python.py --benchmark-enable`` gives the timings. No test
asserts a wall-clock time: the assertions check that both sides compute the same thing, so a
benchmark of a wrong implementation fails. ``benches/python/python_compare.py`` prints the ratios.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benches" / "python"))

import python_compare as pc  # noqa: E402

pytest.importorskip("refgov._core")


@pytest.fixture(scope="module")
def inp() -> pc.Inputs:
    """The paper's loop, rows and impulse-response states (benches/data/paper.json)."""
    return pc.inputs()


@pytest.fixture(scope="module")
def states(inp: pc.Inputs) -> list[np.ndarray]:
    """Every 10th state, one (4,) array each: enough for parity, quick with benchmarks off."""
    return [np.array(x) for x in inp.states[::10]]


def test_step_rust(benchmark, inp: pc.Inputs, states: list[np.ndarray]) -> None:
    """Governor.step from Python over the states (same references as the NumPy step)."""
    gov = pc.rust_governor(inp)
    benchmark(pc.step_all, gov.step, states)
    gov.reset(0.0)
    twin = pc.numpy_governor(inp)
    for x in states:
        r = gov.step(x, 0.0).r
        assert r == pytest.approx(twin.step(x, 0.0), rel=1e-9, abs=1e-15)


def test_step_numpy(benchmark, inp: pc.Inputs, states: list[np.ndarray]) -> None:
    """The NumPy step (vectorized over rows) over the same states."""
    gov = pc.numpy_governor(inp)
    benchmark(pc.step_all, gov.step, states)
    # The trajectory states include the governed part, where the governor is admissible.
    r = [gov.step(x, 0.0) for x in states]
    assert np.all(np.isfinite(r))


def test_simulate_rust(benchmark, inp: pc.Inputs) -> None:
    """The 3000-sample governed impulse response in one batched Rust call."""
    gov = pc.rust_governor(inp)
    out = benchmark(pc.rust_simulate, inp, gov)
    assert out["u"].shape == (pc.SIM_SAMPLES,)
    # The governor keeps |u| <= 6 N without clipping (paper, Proposed 2).
    assert np.abs(out["u"]).max() <= 6.0 + 1e-9


def test_simulate_numpy(benchmark, inp: pc.Inputs) -> None:
    """The same simulation as a Python loop over the NumPy step; it must match Rust."""
    gov = pc.numpy_governor(inp)
    out = benchmark(pc.numpy_simulate, inp, gov)
    ref = pc.rust_simulate(inp, pc.rust_governor(inp))
    np.testing.assert_allclose(out["r"], ref["r"], rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(out["u"], ref["u"], rtol=1e-7, atol=1e-9)
