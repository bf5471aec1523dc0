"""LinuxCNC's pid against refgov's model of it, in a real halrun (issue 10).

Random command/feedback sequences go into several pid channels (different gains and options)
through ``streamer``; ``pid.N.output``, ``errorI``, ``commandD`` and ``commandDD`` come back
through ``f64bits`` + ``sampler`` as exact doubles. The twin :class:`refgov.linuxcnc.PidEmulator`
must match bit for bit, the linear :func:`refgov.linuxcnc.linuxcnc_pid` to 1e-12 relative.
Skipped (with the reason) where LinuxCNC is not installed.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from refgov.linuxcnc import (
    STAGE_PID,
    HalStage,
    PidEmulator,
    PidParams,
    controller_from_params,
    halrun_env,
    join_bits,
    linuxcnc_loop,
    linuxcnc_pid,
    place_pid,
    read_sampler,
    simulate_exact,
    stage_pid,
    state_layout,
)
from refgov.models import ParameterError

# One HAL session at a time: under pytest-xdist both LinuxCNC files run on one worker.
pytestmark = pytest.mark.xdist_group("linuxcnc")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "linuxcnc"
HAVE_HALRUN = shutil.which("halrun") is not None and shutil.which("halcompile") is not None
needs_halrun = pytest.mark.skipif(
    not HAVE_HALRUN,
    reason="LinuxCNC (halrun, halcompile) is not installed: apt-get install linuxcnc-uspace "
    "linuxcnc-uspace-dev (.ci/run does)",
)

#: The channels identified in one halrun: every gain, feedforward and option pid.c has.
CHANNELS: list[PidParams] = [
    STAGE_PID,
    replace(STAGE_PID, error_previous_target=True),
    PidParams(
        pgain=5.1e4, igain=7.3e5, dgain=900.0, ff0=0.37, ff1=21.0, ff2=0.051, ff3=3.3e-5,
        error_previous_target=True,
    ),
    PidParams(pgain=5.1e4, igain=7.3e5, dgain=900.0, ff1=21.0, ff2=0.051,
              error_previous_target=False),
    replace(STAGE_PID, maxoutput=6.0),
    PidParams(
        pgain=9.0e4, igain=2.0e6, dgain=1500.0, ff1=3.0, ff2=0.02, ff3=1e-5, bias=0.25,
        deadband=2e-6, maxerror=2.5e-4, maxerror_i=3e-8, maxerror_d=0.4, maxcmd_d=0.3,
        maxcmd_dd=400.0, maxcmd_ddd=5e5, maxoutput=40.0, error_previous_target=True,
    ),
]  # fmt: skip
LOGGED = ("output", "errorI", "commandD", "commandDD")


def inputs(n: int, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Random command and feedback [m]: smooth wander, white noise and a few steps (which
    drive the limits and the clipping channel's anti-windup)."""
    rng = np.random.default_rng(seed)
    cmd = np.cumsum(rng.normal(0.0, 2e-6, n)) + rng.normal(0.0, 3e-6, n)
    fb = np.cumsum(rng.normal(0.0, 2e-6, n)) + rng.normal(0.0, 3e-6, n)
    for k in rng.integers(10, n - 10, 6):
        cmd[k:] += rng.normal(0.0, 1e-4)
    return cmd, fb


def run_halrun(hal: Path, env: dict[str, str], timeout: float = 120.0):
    """halrun -f HAL; on a timeout the whole session (rtapi_app, halsampler) is killed and its
    shared memory released with halrun -U, so a failure leaves nothing running."""
    import os
    import signal

    proc = subprocess.Popen(
        ["halrun", "-f", str(hal)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True,
    )  # fmt: skip
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        subprocess.run(["halrun", "-U"], env=env, capture_output=True, timeout=60, check=False)
        raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def ensure_f64bits() -> None:
    """Installs the example's f64bits module into LinuxCNC's module folder (root)."""
    subprocess.run(["make", "-s", "-C", str(EXAMPLE), "f64bits"], check=True)


def identification_hal(n: int, data: Path, out: Path) -> str:
    """One sampler FIFO per pid channel (a FIFO holds at most 20 pins), gated off once the
    streamer runs dry so each FIFO holds exactly n samples."""
    ch = len(CHANNELS)
    per = 2 * len(LOGGED)
    lines = [
        "loadrt threads name1=servo period1=1000000",
        f"loadrt streamer depth={n + 16} cfg=ff",
        "loadrt not names=stream-valid",
        f"loadrt pid num_chan={ch} debug=1",
        f"loadrt f64bits count={ch * len(LOGGED)}",
        f"loadrt sampler depth={','.join([str(n + 16)] * ch)} cfg={','.join(['u' * per] * ch)}",
        "addf streamer.0 servo",
        "addf stream-valid servo",
        "net stream-empty streamer.0.empty => stream-valid.in",
        "net stream-valid stream-valid.out => "
        + " ".join(f"sampler.{c}.enable" for c in range(ch)),
    ]
    for c, p in enumerate(CHANNELS):
        lines.append(f"addf pid.{c}.do-pid-calcs servo")
        lines += p.hal_setp(f"pid.{c}")
        lines.append(f"setp pid.{c}.enable 1")
    lines.append(f"net cmd streamer.0.pin.0 => {' '.join(f'pid.{c}.command' for c in range(ch))}")
    lines.append(f"net fb streamer.0.pin.1 => {' '.join(f'pid.{c}.feedback' for c in range(ch))}")
    j = 0
    for c in range(ch):
        for i, name in enumerate(LOGGED):
            lines += [
                f"addf f64bits.{j} servo",
                f"net c{c}{name} pid.{c}.{name} => f64bits.{j}.in",
                f"net c{c}{name}-hi f64bits.{j}.hi => sampler.{c}.pin.{2 * i}",
                f"net c{c}{name}-lo f64bits.{j}.lo => sampler.{c}.pin.{2 * i + 1}",
            ]
            j += 1
    lines += [f"addf sampler.{c} servo" for c in range(ch)]
    lines += [f"loadusr -w halstreamer {data}", "start"]
    lines += [f"loadusr -w halsampler -c {c} -n {n} {out}.{c}" for c in range(ch)]
    lines.append("stop")
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def halrun_pid(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    if not HAVE_HALRUN:
        pytest.skip("LinuxCNC (halrun) is not installed")
    ensure_f64bits()
    n = 600
    tmp = tmp_path_factory.mktemp("pid_id")
    cmd, fb = inputs(n)
    data = tmp / "in.txt"
    data.write_text("".join(f"{float(c)!r} {float(f)!r}\n" for c, f in zip(cmd, fb, strict=True)))
    out = tmp / "out.txt"
    hal = tmp / "id.hal"
    hal.write_text(identification_hal(n, data, out))
    env = halrun_env()
    proc = run_halrun(hal, env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    res: dict[str, np.ndarray] = {"cmd": cmd, "fb": fb}
    for c in range(len(CHANNELS)):
        raw = read_sampler(f"{out}.{c}", 2 * len(LOGGED))
        assert raw.shape[0] == n
        vals = join_bits(raw[:, 0::2], raw[:, 1::2])
        for i, name in enumerate(LOGGED):
            res[f"{c}.{name}"] = vals[:, i]
    return res


@needs_halrun
@pytest.mark.parametrize("c", range(len(CHANNELS)))
def test_emulator_bit_exact(halrun_pid: dict[str, np.ndarray], c: int) -> None:
    emu = PidEmulator(CHANNELS[c])
    got = {name: [] for name in LOGGED}
    for r, y in zip(halrun_pid["cmd"], halrun_pid["fb"], strict=True):
        emu.step(r, y)
        got["output"].append(emu.output)
        got["errorI"].append(emu.error_i)
        got["commandD"].append(emu.cmd_d)
        got["commandDD"].append(emu.cmd_dd)
    for name in LOGGED:
        hal = halrun_pid[f"{c}.{name}"]
        mine = np.array(got[name])
        bad = np.nonzero(hal.view(np.uint64) != mine.view(np.uint64))[0]
        assert bad.size == 0, (
            f"channel {c} {name}: first mismatch at sample {bad[0]}: halrun {hal[bad[0]]!r}, "
            f"emulator {mine[bad[0]]!r}"
        )


def run_linear(k, cmd: np.ndarray, fb: np.ndarray) -> np.ndarray:
    """The linear controller fed the same r and y (x_c from 0, as the pid starts)."""
    xc = np.zeros(k.n)
    bf = np.zeros(k.n) if k.bf is None else k.bf
    out = np.empty(cmd.size)
    for i, (r, y) in enumerate(zip(cmd, fb, strict=True)):
        e = r - y
        out[i] = k.cc @ xc + k.dc * e + k.df * r
        xc = k.ac @ xc + k.bc * e + bf * r
    return out


@needs_halrun
@pytest.mark.parametrize("c", [0, 1, 2, 3])
def test_linear_model_matches(halrun_pid: dict[str, np.ndarray], c: int) -> None:
    p = CHANNELS[c]
    k = linuxcnc_pid(
        pgain=p.pgain, igain=p.igain, dgain=p.dgain, ff0=p.ff0, ff1=p.ff1, ff2=p.ff2,
        ff3=p.ff3, ts=p.periodfp, error_previous_target=p.error_previous_target,
    )  # fmt: skip
    hal = halrun_pid[f"{c}.output"]
    model = run_linear(k, halrun_pid["cmd"], halrun_pid["fb"])
    scale = np.max(np.abs(hal))
    assert scale > 1.0
    err = np.max(np.abs(model - hal))
    assert err <= 1e-12 * scale, f"channel {c}: max |model - halrun| = {err:.3e} N of {scale:.3g}"


@needs_halrun
def test_clipping_channel_clips(halrun_pid: dict[str, np.ndarray]) -> None:
    """The 6 N channel really saturated (so its anti-windup path was identified)."""
    assert np.sum(np.abs(halrun_pid["4.output"]) == 6.0) > 20


def test_linear_model_equals_emulator_without_limits() -> None:
    """Both refgov forms of the pid agree on random input (no halrun needed)."""
    cmd, fb = inputs(400, seed=3)
    for p in CHANNELS[:4]:
        emu = PidEmulator(p)
        direct = np.array([emu.step(r, y) for r, y in zip(cmd, fb, strict=True)])
        lin = run_linear(controller_from_params(p), cmd, fb)
        assert np.max(np.abs(direct - lin)) <= 1e-12 * np.max(np.abs(direct))


def test_state_layout_and_shadow_state() -> None:
    """The emulator's state in the governor's layout is the linear controller's state."""
    cmd, fb = inputs(200, seed=5)
    for p in CHANNELS[:4]:
        k = controller_from_params(p)
        assert k.n == len(state_layout(p))
        emu = PidEmulator(p)
        xc = np.zeros(k.n)
        bf = np.zeros(k.n) if k.bf is None else k.bf
        shadow, linear = [], []
        for r, y in zip(cmd, fb, strict=True):
            emu.step(r, y)
            xc = k.ac @ xc + k.bc * (r - y) + bf * r
            shadow.append(emu.state())
            linear.append(xc.copy())
        shadow_a, linear_a = np.array(shadow), np.array(linear)
        # Per state, relative to its range: the derivative states are differences times 1/T
        # (or 1/T^2), so their rounding is relative to the inputs, not to themselves.
        scale = np.max(np.abs(shadow_a), axis=0)
        assert np.all(np.max(np.abs(shadow_a - linear_a), axis=0) <= 1e-9 * scale)


def test_bad_options_are_refused() -> None:
    with pytest.raises(ParameterError, match="bias"):
        linuxcnc_pid(pgain=1.0, bias=0.1)
    with pytest.raises(ParameterError, match="deadband"):
        linuxcnc_pid(pgain=1.0, deadband=1e-6)
    with pytest.raises(ParameterError, match="derivative"):
        linuxcnc_pid(pgain=1.0, derivative="filtered")
    with pytest.raises(ParameterError, match="ts"):
        linuxcnc_pid(pgain=1.0, ts=1.00000000003e-3)
    with pytest.raises(ParameterError, match="maxoutput"):
        PidParams(maxoutput=-1.0).validate()


def test_stage_gains_place_poles_near_10_hz() -> None:
    g = place_pid(14.0, 10.0, 1e-3)
    z0 = np.exp(-2 * np.pi * 10 * 1e-3)
    exact = PidParams(
        pgain=g["pgain"], igain=g["igain"], dgain=g["dgain"], error_previous_target=False
    )
    poles = np.sort(np.abs(linuxcnc_loop(exact).poles()))
    assert np.allclose(poles[1:], z0, atol=1e-4)  # triple pole (a numerically split cluster)
    assert abs(poles[0] - g["z4"]) < 1e-9
    assert stage_pid() == STAGE_PID
    hz = np.abs(linuxcnc_loop(STAGE_PID).poles_s()) / (2 * np.pi)
    assert np.sum(np.abs(hz - 10.0) < 0.2) == 3


def test_hal_files_hold_the_stage_pid() -> None:
    """examples/linuxcnc/stage.hal sets the same gains as refgov.linuxcnc.STAGE_PID."""
    text = (EXAMPLE / "stage.hal").read_text()
    setp = dict(re.findall(r"^setp\s+pid\.0\.(\S+)\s+(\S+)", text, flags=re.M))
    assert float(setp["Pgain"]) == STAGE_PID.pgain
    assert float(setp["Igain"]) == STAGE_PID.igain
    assert float(setp["Dgain"]) == STAGE_PID.dgain
    assert int(setp["error-previous-target"]) == 0


def test_hal_stage_is_zoh_exact() -> None:
    """The HAL block chain's position update equals the ZOH rigid body to rounding."""
    cl = linuxcnc_loop(STAGE_PID)
    ap, bp = cl.plant.ap, cl.plant.bp
    rng = np.random.default_rng(1)
    st = HalStage()
    x = np.zeros(2)
    for f in rng.normal(0.0, 10.0, 500):
        st.step(f)
        x = ap @ x + bp * f
        assert np.allclose([st.position, st.velocity], x, rtol=1e-12, atol=1e-18)


def test_exact_simulation_matches_refgov_simulation() -> None:
    """refgov's own closed loop (linear, ZOH) and the HAL-order exact loop agree (conv1)."""
    from refgov import simulate

    w = np.zeros(1500)
    w[0] = 100.0
    cl = linuxcnc_loop(STAGE_PID)
    tr = simulate(**cl.sim_blocks(), w=w, r_star=0.0)
    ex = simulate_exact(STAGE_PID, w)
    assert np.allclose(ex["u"], tr["u"], rtol=0, atol=1e-9 * np.max(np.abs(tr["u"])))
    assert np.allclose(ex["x"], tr["x"], rtol=0, atol=1e-12)
