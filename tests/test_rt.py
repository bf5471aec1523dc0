"""The real-time loop and the simulated stage from Python (fast; no wall-clock asserts)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from refgov._core import run_loop, simulate
from refgov.cli import main
from refgov.design import build_governor
from refgov.rt import (
    control_summary,
    design,
    impulse_train,
    python_loop,
    run,
    settling_samples,
)
from refgov.stage import NONIDEALITIES, StageParams

TS = 1e-3


@pytest.fixture(scope="module")
def loop_and_rows():
    return design()


def _blocks(cl):
    k = cl.controller
    return k.ac, k.bc, k.cc, k.dc


def test_ideal_stage_with_exact_estimate_matches_the_sampled_closed_loop(loop_and_rows, ideal_loop):
    """All non-idealities off: the loop on the stage equals the ZOH model to 1e-12 m."""
    cl, rows = loop_and_rows
    n = 500
    w = np.zeros(n)
    r_star = np.full(n, 2e-6)  # a reference step: no disturbance the estimate cannot know
    for gov_rows in (None, rows):
        want = simulate(
            **cl.sim_blocks(), w=w, r_star=r_star, governor=build_governor(cl, gov_rows)
        )
        got = ideal_loop(cl, w, governor=build_governor(cl, gov_rows), r_star=r_star)
        assert np.max(np.abs(got["y"] - want["y"])) < 1e-12
        assert np.max(np.abs(got["r"] - want["r"])) < 1e-12
        assert np.max(np.abs(got["pos_true"] - want["x"][:, 0])) < 1e-12
        assert np.max(np.abs(got["vel_true"] - want["x"][:, 1])) < 1e-12
        assert np.max(np.abs(want["y"])) > 1e-6


def test_impulse_through_the_software_path_equals_plant_input_disturbance(loop_and_rows):
    cl, _ = loop_and_rows
    w = impulse_train(400, 100.0)
    want = simulate(**cl.sim_blocks(), w=w)
    got = run_loop(StageParams.ideal().as_dict(), *_blocks(cl), w)
    assert np.max(np.abs(got["y"] - want["y"])) < 1e-12
    assert np.max(np.abs(got["u"] - want["u"])) < 1e-6
    # The plain position difference lags the true velocity (the governor sees the estimate).
    assert np.max(np.abs(got["v_est"][5:] - got["vel_true"][5:])) > 1e-6


def test_run_loop_returns_every_signal_with_its_type(loop_and_rows):
    cl, rows = loop_and_rows
    out = run_loop(
        StageParams.experiment().as_dict(),
        *_blocks(cl),
        impulse_train(300),
        governor=build_governor(cl, rows),
    )
    for key in ("y", "v_est", "r", "alpha", "r_opt", "u_cmd", "u", "w", "pos_true", "vel_true"):
        assert out[key].dtype == np.float64 and out[key].shape == (300,), key
    for key in ("status", "executed"):
        assert out[key].dtype == np.uint8
    for key in ("latency_ns", "compute_ns"):
        assert out[key].dtype == np.int64
    assert np.all(out["executed"] == 1)
    assert np.all(out["latency_ns"] == 0)  # fast mode
    t = out["timing"]
    assert t["cycles"] == t["periods"] == 300 and t["misses"] == 0
    assert set(t["wake_latency_ns"]) >= {"min", "median", "p99", "p999", "max"}
    assert t["compute_ns"]["min"] > 0
    assert out["rt"]["sched_fifo"]["status"] == "not_requested"
    # 1 nm encoder: every reading is a whole count.
    counts = out["y"] / 1e-9
    assert np.allclose(counts, np.round(counts), atol=1e-6)


def test_bad_stage_and_loop_arguments_name_themselves(loop_and_rows):
    cl, _ = loop_and_rows
    w = np.zeros(10)
    with pytest.raises(ValueError, match='stage: unknown parameter "mas"'):
        run_loop({"mas": 14.0}, *_blocks(cl), w)
    with pytest.raises(ValueError, match="^mass"):
        run_loop({"mass": -1.0}, *_blocks(cl), w)
    with pytest.raises(ValueError, match="^delay"):
        run_loop({"delay": 2.0}, *_blocks(cl), w)
    with pytest.raises(ValueError, match="^r_star"):
        run_loop({}, *_blocks(cl), w, r_star=np.zeros(3))
    with pytest.raises(ValueError, match="^spin"):
        run_loop({}, *_blocks(cl), w, spin=-1.0)
    with pytest.raises(ValueError, match="^governor"):
        gov = build_governor(cl, None)
        run_loop({}, *_blocks(cl), w, governor=gov, est_map=np.array([[1.0, 0.0]]))


def test_short_realtime_run_reports_structure_not_timing(loop_and_rows):
    res = run("proposed2", StageParams.experiment(), duration=0.2, realtime=True, spin=50e-6)
    t = res.timing
    assert t["periods"] == 200
    assert t["cycles"] + t["misses"] == 200
    assert t["wake_latency_ns"]["count"] == t["cycles"]
    assert t["wake_latency_ns"]["min"] >= 0  # the spin never wakes before the deadline
    assert t["wake_latency_ns"]["median"] <= t["wake_latency_ns"]["p999"]
    ran = res.trace["executed"] == 1
    assert np.all(res.trace["latency_ns"][ran] >= 0)
    assert np.all(res.trace["latency_ns"][~ran] == -1)
    assert np.all(np.isnan(res.trace["y"][~ran]))
    for g in res.rt.values():
        assert g["status"] in ("granted", "refused", "not_requested")
    assert res.rt["timer_slack"]["status"] != "not_requested"


def test_python_baseline_without_sleeping_equals_the_rust_loop(loop_and_rows):
    base = python_loop(0.4, realtime=False, keep_trace=True, every=None)
    stage = replace(StageParams.ideal(), resolution=1e-9)
    res = run("proposed2", stage, duration=0.4)
    assert np.max(np.abs(base["trace"]["y"] - res.trace["y"])) < 1e-15
    assert np.max(np.abs(base["trace"]["u"] - res.trace["u"])) < 1e-9
    assert base["misses"] == 0 and base["cycles"] == 400


def test_the_four_methods_on_the_emulated_experiment():
    stage = StageParams.experiment()
    c1 = run("conventional1", stage).control
    p1 = run("proposed1", stage).control
    c2 = run("conventional2", stage).control
    p2 = run("proposed2", stage).control
    for c in (c1, p1, c2, p2):
        assert c["settling_s"] is not None
    assert p1["settling_s"] < p2["settling_s"] < c2["settling_s"]
    assert p1["settling_s"] < c1["settling_s"]
    # Proposed 2 keeps |u| <= 6 N with no clipping in the loop; Conventional 2 is clipped.
    assert p2["samples_above_limit"] == 0 and p2["max_abs_u"] <= 6.0 * (1 + 1e-9)
    assert c2["max_abs_u"] == pytest.approx(6.0)
    assert p1["max_abs_u_over_limit"] > 10


def test_one_sample_delay_breaks_the_mpc_reference():
    stage = replace(StageParams.ideal(), delay=1.0)
    assert run("proposed1", stage).control["settling_s"] is None
    assert run("conventional1", stage).control["settling_s"] is not None


def test_fast_run_covers_60_simulated_seconds():
    res = run("proposed2", StageParams.experiment(), duration=60.0, every=1.0)
    assert res.timing["cycles"] == 60000
    assert res.control["impulses"] == 60
    assert res.control["settled_impulses"] == 60
    assert res.control["samples_above_limit"] == 0


def test_settling_helpers():
    y = np.array([5e-6, 2e-6, 1e-6, 0.5e-6, 0.0, 0.0])
    assert settling_samples(y, TS) == pytest.approx(3e-3)
    assert settling_samples(np.zeros(4), TS) == 0.0
    assert settling_samples(np.array([0.0, 2e-6]), TS) is None
    assert settling_samples(np.array([2e-6, np.nan, 0.0]), TS) == pytest.approx(2e-3)
    w = impulse_train(10, 5.0, every=4, first=1)
    assert list(np.nonzero(w)[0]) == [1, 5, 9] and w[1] == 5.0
    trace = {
        "y": np.concatenate([y, y]),
        "pos_true": np.concatenate([y, y]),
        "u": np.array([7.0] + [0.0] * 11),
        "status": np.zeros(12, dtype=np.uint8),
    }
    c = control_summary(trace, TS, every=6)
    assert c["impulses"] == 2 and c["settling_max_s"] == pytest.approx(3e-3)
    assert c["samples_above_limit"] == 1 and c["max_abs_u_over_limit"] == pytest.approx(7 / 6)


def test_stage_params_helpers():
    exp = StageParams.experiment()
    only = exp.only("delay", "quantization")
    assert only.delay == exp.delay and only.resolution == exp.resolution
    assert only.viscous == 0.0 and only.flex_hz == 0.0
    assert exp.with_mass_mismatch(-0.3).mass == pytest.approx(9.8)
    with pytest.raises(ValueError, match="names"):
        exp.only("wind")
    assert set(NONIDEALITIES) >= {"friction", "delay", "flex", "noise"}
    assert json.dumps(exp.describe())


def test_cli_rt_writes_the_json(tmp_path, capsys):
    out = tmp_path / "rt.json"
    status = main(
        [
            "rt",
            "--seconds",
            "0.2",
            "--python-seconds",
            "0.1",
            "--every",
            "0.1",
            "--fifo",
            "0",
            "--no-mlock",
            "--no-pin",
            "--dma-latency-us",
            "-1",
            "--json",
            str(out),
        ]
    )
    assert status == 0
    data = json.loads(out.read_text())
    for key in ("wake_latency_ns", "compute_ns"):
        assert set(data[key]) >= {"median", "p99", "p999", "max"}
    assert data["cycles"] + data["misses"] == 200
    assert {"settling_s", "max_abs_u"} <= set(data["control"])
    assert set(data["python_loop"]["wake_latency_ns"]) >= {"median", "p99", "p999", "max"}
    assert data["python_loop"]["periods"] == 100
    assert data["rt_settings"]["sched_fifo"]["status"] == "not_requested"
    assert "wake-up latency" in capsys.readouterr().out


def test_cli_rt_rejects_a_bad_length(capsys):
    assert main(["rt", "--seconds", "-1"]) == 2
    assert "--seconds" in capsys.readouterr().err


def test_refused_settings_are_reported_and_the_loop_still_runs(loop_and_rows):
    cl, _ = loop_and_rows
    out = run_loop(
        StageParams.ideal().as_dict(),
        *_blocks(cl),
        np.zeros(20),
        realtime=True,
        fifo_priority=100,
        cpu=100_000,
    )
    assert out["rt"]["sched_fifo"]["status"] == "refused"
    assert "1..=99" in out["rt"]["sched_fifo"]["detail"]
    assert out["rt"]["cpu_affinity"]["status"] == "refused"
    assert out["rt"]["mlockall"]["status"] == "not_requested"
    assert out["timing"]["cycles"] + out["timing"]["misses"] == 20


def test_realtime_and_fast_runs_compute_the_same_control():
    """Timing changes nothing but timing: a real-time run without misses equals the fast run
    bit for bit (a run that did miss a period is compared up to its first miss)."""
    stage = StageParams.experiment()
    fast = run("proposed2", stage, duration=0.3)
    live = run("proposed2", stage, duration=0.3, realtime=True, spin=100e-6)
    ran = live.trace["executed"] == 1
    first_miss = int(np.argmin(ran)) if not np.all(ran) else ran.size
    assert first_miss > 0 or live.timing["misses"] > 0
    for key in ("y", "u", "r", "pos_true"):
        assert np.array_equal(live.trace[key][:first_miss], fast.trace[key][:first_miss]), key
