"""The standalone runner ``target/release/refgov-rt`` (built by scripts/test.sh): no Python in
its process, the same report as ``refgov rt``, the same decisions as the Python-driven loop,
the floor and the faults, one-line errors."""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from refgov import _core
from refgov.cli import main
from refgov.command import RT_MAX_ITER, core_governor_kwargs, rt_work_budget
from refgov.deploy import loop_blocks
from refgov.design import governor_kwargs
from refgov.rt import design, run
from refgov.rt.cli import runner_binary
from refgov.rt.methods import _command_design
from refgov.stage import StageParams


@pytest.fixture(scope="module")
def exe() -> Path:
    path = runner_binary()
    assert path is not None and path.is_file(), (
        "target/release/refgov-rt is not built: cargo build --release -p refgov-rt"
    )
    return path


@pytest.fixture(scope="module")
def bundles(tmp_path_factory) -> dict[str, Path]:
    """The paper's Proposed 2 and the command governor (real-time budget, certified) exactly
    as ``refgov rt --method proposed2 / command_rt`` builds them, as bundles."""
    cl, rows = design()
    out = tmp_path_factory.mktemp("bundles")
    prov = {"mass": "14.0"}
    scalar = _core.write_scalar_bundle(
        **governor_kwargs(cl, rows), u_lim=6.0, ts=cl.ts, provenance=prov
    )
    made = _command_design(cl, 6.0, rows)
    cmd = core_governor_kwargs(made, max_iter=RT_MAX_ITER, work_budget=rt_work_budget(made))
    command = _core.write_command_bundle(
        **cmd, a_loop=cl.a, b_loop=cl.b, c_loop=cl.c, ts=cl.ts, provenance=prov
    )
    paths = {"scalar": out / "scalar.rgb", "command": out / "command.rgb"}
    paths["scalar"].write_bytes(bytes(scalar))
    paths["command"].write_bytes(bytes(command))
    return paths


def _run(exe: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(exe), *args], capture_output=True, text=True, check=False)


def test_the_runner_links_no_python(exe):
    ldd = shutil.which("ldd")
    if ldd is None:
        pytest.skip("ldd not available")
    libs = subprocess.run([ldd, str(exe)], capture_output=True, text=True, check=True).stdout
    assert "libc.so" in libs  # ldd did list the dependencies
    assert "python" not in libs.lower()


def _keys(d: object, prefix: str = "") -> set[str]:
    """Every key path of a JSON object (the contents of the machine-dependent dicts excluded)."""
    if not isinstance(d, dict):
        return set()
    out = set()
    for k, v in d.items():
        out.add(prefix + k)
        if k not in ("steal_ms", "provenance"):
            out |= _keys(v, prefix + k + ".")
    return out


def test_refgov_rt_and_the_runner_write_the_same_report(exe, bundles, tmp_path):
    """Same settings, same design: the same key set, and (one short real-time run each) the
    same values where the machine does not enter."""
    a, b = tmp_path / "python.json", tmp_path / "runner.json"
    common = ["--seconds", "0.3", "--spin-us", "20", "--fifo", "0", "--no-mlock"]
    common += ["--dma-latency-us", "-1", "--no-pin", "--python-seconds", "0"]
    assert main(["rt", *common, "--json", str(a)]) == 0
    assert main(["rt", *common, "--design", str(bundles["scalar"]), "--json", str(b)]) == 0
    ra, rb = json.loads(a.read_text()), json.loads(b.read_text())
    assert _keys(ra) - {"design"} == _keys(rb) - {k for k in _keys(rb) if k.startswith("design")}
    assert ra["design"] is None
    assert rb["design"]["kind"] == "scalar" and len(rb["design"]["id"]) == 32
    assert rb["design"]["model_mass_kg"] == 14.0
    for k in ("stage", "seconds", "period_s", "spin_us", "periods"):
        assert ra[k] == rb[k], k
    assert set(ra["rt_settings"]) == set(rb["rt_settings"])
    assert set(ra["floor"]) == set(rb["floor"])
    assert set(ra["faults"]) == set(rb["faults"])
    assert ra["faults"] == rb["faults"]  # all zero: no faults asked for
    # The floor was measured in both: one instant per executed cycle, sampled or (the cycle's
    # computation still running at it) skipped.
    for r in (ra, rb):
        fl = r["floor"]
        assert fl["samples"] + fl["skipped"] == r["cycles"]
        assert fl["wake_latency_ns"]["count"] == fl["samples"] > 0
    # The control summary's limit figures are machine-independent when nothing was missed.
    if ra["misses"] == 0 and rb["misses"] == 0:
        assert ra["control"] == rb["control"]


@pytest.mark.parametrize(("kind", "method"), [("scalar", "proposed2"), ("command", "command_rt")])
def test_the_runner_makes_the_python_loops_decisions(exe, bundles, tmp_path, kind, method):
    """In simulated time (no machine in the figures) the runner's control summary equals the
    Python-driven loop's for the same design, stage and impulses, to the last bit."""
    out = tmp_path / "r.json"
    p = _run(
        exe,
        "--design",
        str(bundles[kind]),
        "--seconds",
        "2",
        "--simulated",
        "--json",
        str(out),
        "--stage",
        "experiment",
    )
    assert p.returncode == 0, p.stderr
    got = json.loads(out.read_text())["control"]
    want = run(method, StageParams.experiment(), duration=2.0, every=1.0).control
    want = json.loads(json.dumps(want, allow_nan=True).replace("NaN", "null"))
    assert got == want
    assert got["samples_above_limit"] == 0


def test_the_runner_runs_the_bundles_controller(exe, bundles, tmp_path):
    """`refgov design` bundles carry the controller and plant blocks (tags 46-52): the runner
    runs that controller, not one reconstructed from the closed loop, and makes the same
    decisions as with the reconstruction on the same design (simulated time, to the bit)."""
    cl, rows = design()
    data = _core.write_scalar_bundle(
        **governor_kwargs(cl, rows),
        u_lim=6.0,
        ts=cl.ts,
        provenance={"mass": "14.0"},
        loop_blocks=loop_blocks(cl),
    )
    info = _core.read_bundle(data)
    assert np.array_equal(
        info["arrays"]["ctrl_ac"].reshape(cl.controller.ac.shape), cl.controller.ac
    )
    with_blocks = tmp_path / "blocks.rgb"
    with_blocks.write_bytes(bytes(data))
    reports = {}
    for name, path in (("bundle", with_blocks), ("reconstructed", bundles["scalar"])):
        out = tmp_path / f"{name}.json"
        args = ["--design", str(path), "--seconds", "1", "--simulated", "--json", str(out)]
        p = _run(exe, *args)
        assert p.returncode == 0, p.stderr
        reports[name] = json.loads(out.read_text())
        assert reports[name]["design"]["controller"] == name
    assert reports["bundle"]["control"] == reports["reconstructed"]["control"]
    assert reports["bundle"]["design"]["model_mass_kg"] == 14.0
    # A plant model the runner's stage cannot be (not a rigid body) is refused, one line.
    blocks = dict(loop_blocks(cl) or {})
    blocks["ap"] = blocks["ap"] * 0.999
    kw = governor_kwargs(cl, rows)
    a = np.block(
        [
            [
                blocks["ap"] - np.outer(blocks["bp"], blocks["cp"]) * blocks["dc"],
                np.outer(blocks["bp"], blocks["cc"]),
            ],
            [-np.outer(blocks["bc"], blocks["cp"]), blocks["ac"]],
        ]
    )
    kw["a"] = a
    odd = tmp_path / "odd.rgb"
    odd.write_bytes(bytes(_core.write_scalar_bundle(**kw, u_lim=6.0, ts=cl.ts, loop_blocks=blocks)))
    p = _run(exe, "--design", str(odd), "--simulated", "--seconds", "0.1")
    assert p.returncode == 2 and "rigid body" in p.stderr, p.stderr


def test_the_runner_runs_an_f32_design(exe, bundles, tmp_path):
    """An f32 bundle (`refgov design --precision f32`): the runner steps the single-precision
    governor on certified rows and writes the same JSON as for an f64 design; |u| <= u_lim
    holds on the true stage and every impulse settles."""
    from refgov import deploy

    d = deploy.design(precision="f32")
    path = d.save(tmp_path / "f32.rgb")
    reports = {}
    for name, bundle in (("f32", path), ("f64", bundles["scalar"])):
        out = tmp_path / f"{name}.json"
        p = _run(exe, "--design", str(bundle), "--seconds", "3", "--simulated", "--json", str(out))
        assert p.returncode == 0, p.stderr
        reports[name] = json.loads(out.read_text())
    r32, r64 = reports["f32"], reports["f64"]
    assert r32["design"]["precision"] == "f32" and r32["design"]["id"] == d.design_id
    assert r32["design"]["controller"] == "bundle"
    assert _keys(r32) == _keys(r64)
    c = r32["control"]
    assert c["samples_above_limit"] == 0 and c["max_abs_u"] <= 6.0
    assert c["settled_impulses"] == c["impulses"] == 3
    # The tightening costs little: within 10 % of the f64 design's settling.
    assert c["settling_median_s"] <= 1.1 * r64["control"]["settling_median_s"]


def test_faults_are_counted_and_survived(exe, bundles, tmp_path):
    out = tmp_path / "f.json"
    p = _run(
        exe,
        "--design",
        str(bundles["scalar"]),
        "--seconds",
        "3",
        "--simulated",
        "--lose-frame-every",
        "7",
        "--glitch-every",
        "13",
        "--nan-every",
        "17",
        "--overrun-every",
        "101",
        "--max-jump-m",
        "2e-5",
        "--json",
        str(out),
    )
    assert p.returncode == 0, p.stderr
    r = json.loads(out.read_text())
    f = r["faults"]
    assert f["nonfinite"] == f["rejected_nonfinite"] > 0
    # Every glitch is rejected; with lost frames and overruns in the same run the gate may also
    # reject a real sample whose prediction rests on a lost frame's zero velocity.
    assert f["rejected_jumps"] >= f["glitches"] > 0
    assert f["lost_frames"] > 0
    assert f["injected_overruns"] == r["overruns"] > 0
    # Nothing lost: every period ran or was logged as skipped; the limit held.
    assert r["cycles"] + r["misses"] == r["periods"] == 3000
    assert r["control"]["samples_above_limit"] == 0
    assert r["control"]["settled_impulses"] == r["control"]["impulses"] == 3


def test_python_run_counts_the_same_faults():
    stage = replace(
        StageParams.experiment(), lost_frame_every=7, glitch_every=13, nonfinite_every=17
    )
    res = run("proposed2", stage, duration=1.0, max_jump=2e-5, overrun_every=101)
    f = res.timing["faults"]
    # Every 17th read (one read per executed cycle; the overruns skip periods).
    assert f["nonfinite"] == f["rejected_nonfinite"] == res.timing["cycles"] // 17 > 0
    assert f["rejected_jumps"] >= f["glitches"] > 0
    assert res.control["samples_above_limit"] == 0
    assert np.all(np.isfinite(res.trace["r"][res.trace["executed"] == 1]))


def test_stage_presets_come_from_rust():
    exp = StageParams.experiment()
    assert exp.resolution == 1e-9 and exp.flex_hz == 320.0 and exp.delay == 0.1
    assert StageParams.ideal().as_dict() == {
        **dict(_core.stage_preset("ideal")),
        "initial": (0.0, 0.0),
    }


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--seconds", "1"], "--design"),
        (["--design", "/nonexistent.rgb"], "--design"),
        (["--bogus"], "--bogus"),
        (["--design", "X", "--seconds", "abc"], "--seconds"),
        (["--design", "X", "--velocity", "up"], "--velocity"),
    ],
)
def test_bad_flags_are_one_line_exit_2(exe, args, needle):
    p = _run(exe, *args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("refgov-rt: error:") and needle in lines[0]


def test_a_bad_bundle_is_one_line_exit_2(exe, bundles, tmp_path):
    data = bytearray(bundles["scalar"].read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad = tmp_path / "bad.rgb"
    bad.write_bytes(bytes(data))
    p = _run(exe, "--design", str(bad), "--simulated")
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "design:" in lines[0], p.stderr
    # Through refgov rt: the same one line, exit 2.
    assert main(["rt", "--design", str(bad), "--seconds", "0.1"]) == 2
