"""LinuxCNC's ``pid`` HAL component as a refgov controller, and the LinuxCNC example's model.

refgov designs a governor for a closed loop ``x = [x_p, x_c]``; in a LinuxCNC machine the
controller is LinuxCNC's own ``pid`` (``src/hal/components/pid.c``, LinuxCNC 2.9). This module
gives it to the design in two forms, both identified against the real component in ``halrun``
(``tests/test_linuxcnc.py``):

* :class:`PidEmulator`: a step-by-step twin of ``calc_pid`` that does the same floating-point
  operations in the same order (so its output equals ``pid.N.output`` bit for bit), including
  every limit, the deadband and the anti-windup LinuxCNC applies when ``maxoutput`` clips (the
  integrator holds while the clipped output and the error have the same sign);
* :func:`linuxcnc_pid`: the linear :class:`refgov.models.Controller` of the same equations
  (valid while no limit is active), the form the admissible set and the governor need.

LinuxCNC's difference equations, per servo period ``T`` (``period_ns * 1e-9``) with the
derivative pins unconnected (numeric derivatives, the only derivative mode modeled here)::

    e      = (error_previous_target ? r[k-1] : r[k]) - y[k]
    I     += e T                              (held while clipping in the error's direction)
    D      = (r[k] - r[k-1]) / T - (y[k] - y[k-1]) / T       (no low-pass filter)
    c1     = (r[k] - r[k-1]) / T,  c2 = (c1 - c1[k-1]) / T,  c3 = (c2 - c2[k-1]) / T
    u      = bias + Pgain e + Igain I + Dgain D + FF0 r + FF1 c1 + FF2 c2 + FF3 c3

The controller state (:func:`state_layout`) is ``[errorI, prev_error]`` (``prev_error =
r[k-1] - y[k-1]``) for a plain PID (no FF1..FF3, ``error-previous-target`` off), else
``[errorI, prev_cmd, prev_fb]`` plus ``commandD`` (FF2 or FF3) and ``commandDD`` (FF3). The
HAL component ``refgov`` (``examples/linuxcnc/``) assembles exactly this vector from the
``pid.N.errorI``/``commandD``/``commandDD`` pins and the values it saw the period before.

The example's stage (:func:`stage_pid`, :func:`hal_stage_step`) is the paper's 14 kg rigid body
built from HAL ``scale``/``integ``/``sum2`` blocks, ZOH-exact because the position integrator
is fed the mean of the old and new velocity.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from refgov.models import ClosedLoop, Controller, ParameterError, build_closed_loop, rigid_body

__all__ = [
    "PidEmulator",
    "PidParams",
    "STAGE_PID",
    "HalStage",
    "hal_stage_step",
    "linuxcnc_loop",
    "linuxcnc_pid",
    "place_pid",
    "simulate_exact",
    "stage_pid",
    "state_layout",
    "with_limit",
    "controller_from_params",
    "halrun_env",
    "join_bits",
    "read_sampler",
]

#: The options refgov's linear model does not cover unless they are 0 (no limit / no deadband).
_LIMITS = ("deadband", "maxerror", "maxerror_d", "maxcmd_d", "maxcmd_dd", "maxcmd_ddd")


@dataclass(frozen=True)
class PidParams:
    """The gains and options of one LinuxCNC ``pid`` channel (HAL pin names in brackets).

    Units for refgov's position loop: r and y in m, output in N. Gains: ``pgain`` [N/m]
    (``Pgain``), ``igain`` [N/(m s)] (``Igain``), ``dgain`` [N s/m] (``Dgain``), ``ff0`` [N/m],
    ``ff1`` [N s/m], ``ff2`` [N s^2/m], ``ff3`` [N s^3/m] (``FF0``..``FF3``), ``bias`` [N].
    Limits (0 = none, as in LinuxCNC): ``maxerror`` [m], ``maxerror_i`` [m s] (``maxerrorI``),
    ``maxerror_d`` [m/s], ``maxcmd_d``, ``maxcmd_dd``, ``maxcmd_ddd``, ``maxoutput`` [N],
    ``deadband`` [m]. ``error_previous_target`` is the pin of that name (LinuxCNC's default is
    TRUE: the error uses the previous period's command). ``period_ns``: servo period [ns].
    LinuxCNC's defaults are ``Pgain = 1`` and everything else 0.
    """

    pgain: float = 1.0
    igain: float = 0.0
    dgain: float = 0.0
    ff0: float = 0.0
    ff1: float = 0.0
    ff2: float = 0.0
    ff3: float = 0.0
    bias: float = 0.0
    deadband: float = 0.0
    maxerror: float = 0.0
    maxerror_i: float = 0.0
    maxerror_d: float = 0.0
    maxcmd_d: float = 0.0
    maxcmd_dd: float = 0.0
    maxcmd_ddd: float = 0.0
    maxoutput: float = 0.0
    error_previous_target: bool = True
    period_ns: int = 1_000_000

    def validate(self) -> PidParams:
        """Checks every value is finite and the limits nonnegative; returns self."""
        for name, value in asdict(self).items():
            if name in ("error_previous_target", "period_ns"):
                continue
            if not math.isfinite(float(value)):
                raise ParameterError(name, f"must be finite, got {value!r}")
            if (name.startswith("max") or name == "deadband") and value < 0:
                raise ParameterError(name, f"must be >= 0 (0 = no limit), got {value!r}")
        if int(self.period_ns) != self.period_ns or self.period_ns <= 0:
            raise ParameterError("period_ns", f"must be a positive integer, got {self.period_ns}")
        return self

    @property
    def periodfp(self) -> float:
        """The period [s] exactly as pid.c computes it (``period * 0.000000001``)."""
        return float(self.period_ns) * 0.000000001

    @property
    def periodrecip(self) -> float:
        """``1.0 / periodfp`` as pid.c computes it [1/s]."""
        return 1.0 / self.periodfp

    def hal_setp(self, prefix: str = "pid.0") -> list[str]:
        """``setp`` lines for a HAL file (values printed exactly, ``repr``)."""
        pins = {
            "Pgain": self.pgain,
            "Igain": self.igain,
            "Dgain": self.dgain,
            "FF0": self.ff0,
            "FF1": self.ff1,
            "FF2": self.ff2,
            "FF3": self.ff3,
            "bias": self.bias,
            "deadband": self.deadband,
            "maxerror": self.maxerror,
            "maxerrorI": self.maxerror_i,
            "maxerrorD": self.maxerror_d,
            "maxcmdD": self.maxcmd_d,
            "maxcmdDD": self.maxcmd_dd,
            "maxcmdDDD": self.maxcmd_ddd,
            "maxoutput": self.maxoutput,
        }
        lines = [f"setp {prefix}.{k} {float(v)!r}" for k, v in pins.items()]
        lines.append(f"setp {prefix}.error-previous-target {int(bool(self.error_previous_target))}")
        return lines


def _clamp(value: float, limit: float) -> float:
    """pid.c's ``if (limit != 0) { if (v > limit) v = limit; else if (v < -limit) ... }``."""
    if limit != 0.0:
        if value > limit:
            return limit
        if value < -limit:
            return -limit
    return value


@dataclass
class PidEmulator:
    """Bit-exact twin of LinuxCNC 2.9's ``calc_pid`` (enabled, not in autotune, numeric
    derivatives, ``index-enable`` low); attributes mirror its state and debug pins."""

    params: PidParams
    error_i: float = 0.0
    error_d: float = 0.0
    prev_cmd: float = 0.0
    prev_fb: float = 0.0
    cmd_d: float = 0.0
    cmd_dd: float = 0.0
    cmd_ddd: float = 0.0
    limit_state: float = 0.0
    error: float = 0.0
    output: float = 0.0
    saturated: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def step(self, command: float, feedback: float) -> float:
        """One call of ``pid.N.do-pid-calcs`` with these pin values; returns ``output`` [N]."""
        p = self.params
        periodfp = p.periodfp
        periodrecip = p.periodrecip
        command = float(command)
        feedback = float(feedback)
        tmp1 = (self.prev_cmd if p.error_previous_target else command) - feedback
        self.error = tmp1
        tmp1 = _clamp(tmp1, p.maxerror)
        if tmp1 > p.deadband:
            tmp1 -= p.deadband
        elif tmp1 < -p.deadband:
            tmp1 += p.deadband
        else:
            tmp1 = 0.0
        if tmp1 * self.limit_state <= 0.0:
            self.error_i += tmp1 * periodfp
        self.error_i = _clamp(self.error_i, p.maxerror_i)
        commandv = (command - self.prev_cmd) * periodrecip
        feedbackv = (feedback - self.prev_fb) * periodrecip
        self.error_d = _clamp(commandv - feedbackv, p.maxerror_d)
        tmp2 = self.cmd_d
        self.cmd_d = _clamp(commandv, p.maxcmd_d)
        self.prev_cmd = command
        self.prev_fb = feedback
        tmp3 = self.cmd_dd
        self.cmd_dd = _clamp((self.cmd_d - tmp2) * periodrecip, p.maxcmd_dd)
        self.cmd_ddd = _clamp((self.cmd_dd - tmp3) * periodrecip, p.maxcmd_ddd)
        out = p.bias + p.pgain * tmp1 + p.igain * self.error_i + p.dgain * self.error_d
        out += command * p.ff0 + self.cmd_d * p.ff1 + self.cmd_dd * p.ff2 + self.cmd_ddd * p.ff3
        if p.maxoutput != 0.0:
            if out > p.maxoutput:
                out = p.maxoutput
                self.limit_state = 1.0
            elif out < -p.maxoutput:
                out = -p.maxoutput
                self.limit_state = -1.0
            else:
                self.limit_state = 0.0
        self.output = out
        self.saturated = self.limit_state != 0.0
        return out

    def state(self) -> np.ndarray:
        """The controller state in the layout of :func:`state_layout` (after the last step)."""
        names = state_layout(self.params)
        values = {
            "errorI": self.error_i,
            "prev_error": self.prev_cmd - self.prev_fb,
            "prev_cmd": self.prev_cmd,
            "prev_fb": self.prev_fb,
            "commandD": self.cmd_d,
            "commandDD": self.cmd_dd,
        }
        return np.array([values[n] for n in names])


def state_layout(p: PidParams) -> tuple[str, ...]:
    """Names of the controller states of :func:`linuxcnc_pid` (the governor's x after the
    stage's position and velocity), smallest layout that holds the pid's memory."""
    if not p.error_previous_target and p.ff1 == 0.0 and p.ff2 == 0.0 and p.ff3 == 0.0:
        return ("errorI", "prev_error")
    names = ["errorI", "prev_cmd", "prev_fb"]
    if p.ff2 != 0.0 or p.ff3 != 0.0:
        names.append("commandD")
    if p.ff3 != 0.0:
        names.append("commandDD")
    return tuple(names)


def _full_maps(
    p: PidParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Linear maps of one step on the full state s = [I, pc, pf, d1, d2] and inputs r, y:
    ``s+ = Ms s + mr r + my y``, ``u = ns s + nr r + ny y`` (no limits, no bias)."""
    t, rr = p.periodfp, p.periodrecip
    # Each quantity as a row over [I, pc, pf, d1, d2, r, y].
    eye = np.eye(7)
    i_, pc, pf, d1, d2, r, y = eye
    e = (pc if p.error_previous_target else r) - y
    i_next = i_ + t * e
    c1 = rr * (r - pc)
    c2 = rr * (c1 - d1)
    c3 = rr * (c2 - d2)
    err_d = rr * (r - pc) - rr * (y - pf)
    u = p.pgain * e + p.igain * i_next + p.dgain * err_d + p.ff0 * r + p.ff1 * c1
    u = u + p.ff2 * c2 + p.ff3 * c3
    nxt = np.vstack([i_next, r, y, c1, c2])
    return nxt[:, :5], nxt[:, 5], nxt[:, 6], u[:5], float(u[5]), float(u[6])


def linuxcnc_pid(
    pgain: float = 1.0,
    igain: float = 0.0,
    dgain: float = 0.0,
    ff0: float = 0.0,
    ff1: float = 0.0,
    ff2: float = 0.0,
    ff3: float = 0.0,
    bias: float = 0.0,
    maxerror_i: float = 0.0,
    ts: float = 1e-3,
    error_previous_target: bool = False,
    derivative: str = "difference",
    **limits: float,
) -> Controller:
    """LinuxCNC's ``pid`` as a linear :class:`~refgov.models.Controller` (``ts`` [s]).

    ``derivative="difference"`` is pid.c's numeric derivative (``command-deriv`` and
    ``feedback-deriv`` unconnected), the only mode modeled. ``maxerror_i`` [m s] is LinuxCNC's
    integrator clamp: the linear model holds while ``|errorI| < maxerror_i`` (0: no clamp;
    :func:`simulate_exact` applies it). ``bias`` must be 0 (a constant output offset is a
    disturbance, not part of a linear loop). ``maxoutput`` may be given (the governor is what
    keeps it from ever acting); the other limits must be 0.

    Raises:
        ParameterError: naming the option the linear model cannot represent.
    """
    if derivative != "difference":
        raise ParameterError(
            "derivative",
            f"only 'difference' (numeric pid derivatives) is modeled, got {derivative!r}",
        )
    if bias != 0.0:
        raise ParameterError("bias", "must be 0 for the linear model (it is an output offset)")
    period_ns = round(float(ts) * 1e9)
    if period_ns <= 0 or abs(period_ns * 1e-9 - ts) > 1e-12 * ts:
        raise ParameterError("ts", f"must be a whole number of nanoseconds, got {ts!r}")
    maxoutput = float(limits.pop("maxoutput", 0.0))
    for name, value in limits.items():
        if name not in _LIMITS:
            raise ParameterError(name, "unknown pid option")
        if value != 0.0:
            raise ParameterError(name, "must be 0 for the linear model (a nonlinearity)")
    p = PidParams(
        pgain=pgain,
        igain=igain,
        dgain=dgain,
        ff0=ff0,
        ff1=ff1,
        ff2=ff2,
        ff3=ff3,
        maxerror_i=maxerror_i,
        maxoutput=maxoutput,
        error_previous_target=error_previous_target,
        period_ns=period_ns,
    ).validate()
    return controller_from_params(p)


def controller_from_params(p: PidParams) -> Controller:
    """The linear controller of ``p`` in the layout :func:`state_layout` (limits ignored)."""
    ms, mr, my, ns, nr, ny = _full_maps(p)
    names = state_layout(p)
    full = ("errorI", "prev_cmd", "prev_fb", "commandD", "commandDD")
    if names == ("errorI", "prev_error"):
        # prev_error = prev_cmd - prev_fb; embedding [I, pe] -> [I, pe, 0, 0, 0] is exact here
        # because only pc - pf enters (checked: the pf column equals minus the pc column).
        emb = np.zeros((5, 2))
        emb[0, 0] = 1.0
        emb[1, 1] = 1.0
        proj = np.zeros((2, 5))
        proj[0, 0] = 1.0
        proj[1, 1] = 1.0
        proj[1, 2] = -1.0
    else:
        idx = [full.index(n) for n in names]
        emb = np.eye(5)[:, idx]
        proj = np.eye(5)[idx, :]
    ac = proj @ ms @ emb
    m_r, m_y = proj @ mr, proj @ my
    cc = ns @ emb
    # x_c+ = ac x_c + m_r r + m_y y = ac x_c + bc e + bf r with e = r - y.
    bc = -m_y
    bf = m_r + m_y
    dc = -ny
    df = nr + ny
    return Controller(
        ac=ac,
        bc=bc,
        cc=cc,
        dc=float(dc),
        ts=p.periodfp,
        bf=bf if np.any(bf != 0.0) else None,
        df=float(df),
    )


def linuxcnc_loop(pid: PidParams | None = None, mass: float = 14.0) -> ClosedLoop:
    """The rigid body ``1/(M s^2)`` (ZOH) under LinuxCNC's pid: ``x = [pos, vel, x_c]``."""
    p = (pid or STAGE_PID).validate()
    k = controller_from_params(p)
    return build_closed_loop(rigid_body(mass, p.periodfp), k)


def place_pid(mass: float = 14.0, pole_hz: float = 10.0, ts: float = 1e-3) -> dict[str, float]:
    """Pgain, Igain, Dgain putting three of the four discrete closed-loop poles of the rigid
    body under LinuxCNC's pid exactly at ``z0 = exp(-2 pi pole_hz ts)``.

    The closed loop ``z (z-1)^3 + T^2/(2M) (z+1) (P z (z-1) + I T z^2 + D/T (z-1)^2)`` is
    linear in (P, I, D) and ``(z - z0)^3 (z - z4)`` is linear in the fourth pole z4, so the
    four coefficient equations are one 4x4 linear system. Returns the gains and z4.
    """
    t = float(ts)
    k = t * t / (2.0 * mass)
    z0 = math.exp(-2.0 * math.pi * pole_hz * t)
    base = np.polymul([1.0, 0.0], np.polymul([1.0, -1.0], np.polymul([1.0, -1.0], [1.0, -1.0])))
    zp1 = np.array([1.0, 1.0])
    cols = [
        k * np.polymul(zp1, [1.0, -1.0, 0.0]),  # P z (z - 1)
        k * np.polymul(zp1, [t, 0.0, 0.0]),  # I T z^2
        k * np.polymul(zp1, np.array([1.0, -2.0, 1.0]) / t),  # D/T (z - 1)^2
    ]
    cube = np.polymul([1.0, -z0], np.polymul([1.0, -z0], [1.0, -z0]))
    target_const = np.polymul(cube, [1.0, 0.0])  # (z-z0)^3 z
    target_z4 = -np.concatenate([[0.0], cube])  # -(z-z0)^3 z4
    # base + P c0 + I c1 + D c2 = target_const + z4 target_z4, coefficients of z^3..z^0.
    a = np.zeros((4, 4))
    for j, c in enumerate(cols):
        a[:, j] = np.concatenate([np.zeros(5 - c.size), c])[1:]
    a[:, 3] = -target_z4[1:]
    rhs = (target_const - base)[1:]
    pgain, igain, dgain, z4 = np.linalg.solve(a, rhs)
    return {"pgain": float(pgain), "igain": float(igain), "dgain": float(dgain), "z4": float(z4)}


def stage_pid(mass: float = 14.0, pole_hz: float = 10.0, ts: float = 1e-3) -> PidParams:
    """:func:`place_pid`'s gains (rounded to 7 significant digits, the values a HAL file
    holds), plain PID: no FF, ``error-previous-target`` off, no limits."""
    g = place_pid(mass, pole_hz, ts)

    def r7(v: float) -> float:
        return float(f"{v:.7g}")

    return PidParams(
        pgain=r7(g["pgain"]),
        igain=r7(g["igain"]),
        dgain=r7(g["dgain"]),
        error_previous_target=False,
        period_ns=round(ts * 1e9),
    )


#: The example's pid (examples/linuxcnc/stage.hal holds the same numbers; a test checks).
STAGE_PID = PidParams(
    pgain=136647.3,
    igain=2854559.0,
    dgain=2254.196,
    error_previous_target=False,
)


@dataclass
class HalStage:
    """The rigid body as the example's HAL blocks compute it (``stage.hal``), bit for bit:
    ``scale`` (F/M), ``scale`` (v/2), ``integ`` (v), ``sum2`` (v_old/2 + v_new/2), ``integ``
    (position). The mean velocity makes the position update ``p + T v + T^2 F/(2M)``: ZOH."""

    mass: float = 14.0
    period_ns: int = 1_000_000
    position: float = 0.0
    velocity: float = 0.0

    def step(self, force: float) -> None:
        """Applies ``force`` [N] over one period (the order of the HAL thread)."""
        fperiod = float(self.period_ns) * 1e-9
        acc = force * (1.0 / self.mass) + 0.0
        half = self.velocity * 0.5 + 0.0
        self.velocity = self.velocity + acc * fperiod
        vmid = half * 1.0 + self.velocity * 0.5 + 0.0
        self.position = self.position + vmid * fperiod


def hal_stage_step(stage: HalStage, force: float) -> tuple[float, float]:
    """One period of :class:`HalStage`; returns ``(position, velocity)`` after it."""
    stage.step(force)
    return stage.position, stage.velocity


def simulate_exact(
    pid: PidParams,
    w: np.ndarray,
    *,
    mass: float = 14.0,
    r_star: float = 0.0,
    governor: Any | None = None,
) -> dict[str, np.ndarray]:
    """The example's loop in the HAL thread's order, with LinuxCNC's pid (every limit and its
    anti-windup) and the HAL stage, sample k: stage state x_k, ``r_k`` (the governor's step on
    ``[pos, vel, pid state]``, or r*), ``u_k = pid(r_k, pos_k)``, force ``u_k + w_k``.

    Returns arrays ``x`` (N, 2 + n_c: stage state and pid state at the start of each sample),
    ``r``, ``u``, ``y``, ``saturated`` (bool), and for a governor ``status``/``guarantee``.
    """
    pid = pid.validate()
    w = np.asarray(w, dtype=float)
    n = w.size
    emu = PidEmulator(pid)
    stage = HalStage(mass=mass, period_ns=pid.period_ns)
    n_c = len(state_layout(pid))
    x = np.zeros((n, 2 + n_c))
    r = np.zeros(n)
    u = np.zeros(n)
    y = np.zeros(n)
    sat = np.zeros(n, dtype=bool)
    status = np.zeros(n, dtype=np.int32)
    guarantee = np.zeros(n, dtype=np.int32)
    for k in range(n):
        xk = np.concatenate([[stage.position, stage.velocity], emu.state()])
        x[k] = xk
        if governor is not None:
            d = governor.step(xk, r_star)
            r[k] = d.r
            status[k] = int(_code(d, "status"))
            guarantee[k] = int(_code(d, "guarantee"))
        else:
            r[k] = r_star
        y[k] = stage.position
        u[k] = emu.step(r[k], stage.position)
        sat[k] = emu.saturated
        # sum2 (force): in0 * gain0 + in1 * gain1 + offset, gains 1, offset 0.
        stage.step(u[k] * 1.0 + w[k] * 1.0 + 0.0)
    out = {"x": x, "r": r, "u": u, "y": y, "saturated": sat}
    if governor is not None:
        out["status"] = status
        out["guarantee"] = guarantee
    return out


_STATUS = {"admissible": 0, "fallback": 1, "invalid_input": 2, "inadmissible": 3}
_GUARANTEE = {"all_future": 0, "current_sample": 1, "none": 2}


def _code(decision: Any, name: str) -> int:
    """Status/guarantee of a :class:`refgov._core.Decision` as the C ABI's integer code."""
    value = getattr(decision, name)
    if isinstance(value, str):
        return (_STATUS if name == "status" else _GUARANTEE)[value]
    return int(value)


def with_limit(p: PidParams, maxoutput: float) -> PidParams:
    """``p`` with LinuxCNC's output limit ``maxoutput`` [N] (Conventional 2 clips at 6 N)."""
    return replace(p, maxoutput=float(maxoutput))


# ---------------------------------------------------------------------------------------------
# Running HAL headless (halrun as root needs an unprivileged RTAPI_UID and a socket path that
# uid can create; FACTS.md), and reading halsampler's exact logs.


def halrun_env() -> dict[str, str]:
    """Environment for ``halrun``: as root, ``RTAPI_UID`` = nobody's uid and
    ``RTAPI_FIFO_PATH`` = a socket path in a fresh folder under the system temp directory
    owned by that uid (a folder inside a root-only one, such as pytest's, is not reachable)."""
    import os
    import pwd
    import tempfile

    env = dict(os.environ)
    if os.geteuid() == 0:
        uid = pwd.getpwnam("nobody").pw_uid
        folder = tempfile.mkdtemp(prefix="refgov-rtapi-")
        os.chmod(folder, 0o755)
        os.chown(folder, uid, -1)
        env["RTAPI_UID"] = str(uid)
        env["RTAPI_FIFO_PATH"] = os.path.join(folder, "rtapi_fifo")
    return env


def join_bits(hi: np.ndarray, lo: np.ndarray) -> np.ndarray:
    """Doubles from the two u32 halves ``f64bits`` exposes (``hi`` bits 63..32)."""
    bits = (np.asarray(hi, dtype=np.uint64) << np.uint64(32)) | np.asarray(lo, dtype=np.uint64)
    doubles: np.ndarray = bits.view(np.float64)
    return doubles


def read_sampler(path: str, columns: int) -> np.ndarray:
    """halsampler's text output as an (N, columns) int64 array (u32/s32/bit columns); an
    'overrun' line (lost samples) is an error."""
    rows = []
    with open(path, encoding="ascii") as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "overrun":
                raise RuntimeError(f"{path}: halsampler reports an overrun (samples were lost)")
            if len(parts) != columns:
                raise RuntimeError(f"{path}: expected {columns} columns, got {len(parts)}")
            rows.append([int(v) for v in parts])
    return np.array(rows, dtype=np.int64).reshape(-1, columns)


# ---------------------------------------------------------------------------------------------
# The example's governor design and the analysis of a run (examples/linuxcnc/run.sh).

#: The example's scenario (the paper's): 100 N for one period, |u| <= 6 N, horizon 3, beta 10.
IMPULSE_N = 100.0
U_LIM = 6.0
CONFIGS = ("conv2", "conv1", "governed")
#: halsampler columns of examples/linuxcnc/record.hal: five doubles as (hi, lo) u32 pairs,
#: then pid.0.saturated, refgov's status and guarantee, the servo thread's, the pid's and the
#: governor's time (rtapi clocks).
RECORD_COLUMNS = 16


def design_governor(
    pid: PidParams | None = None,
    mass: float = 14.0,
    u_lim: float = U_LIM,
    horizon: int = 3,
    beta: float = 10.0,
) -> tuple[ClosedLoop, Any, dict[str, Any]]:
    """The paper's scalar governor (Proposed 2, sign-aware alpha, nearest fallback) for the
    rigid body under LinuxCNC's pid: ``(closed loop, governor kwargs, info)``."""
    from refgov.admissible import admissible_set

    p = (pid or STAGE_PID).validate()
    cl = linuxcnc_loop(p, mass)
    raw, rows = admissible_set(cl, u_lim)
    h, g, m = rows.governor_rows()
    kwargs = {
        "a": cl.a,
        "b": cl.b,
        "c": cl.c,
        "h": h,
        "g": g,
        "m": m,
        "horizon": int(horizon),
        "beta": float(beta),
        "current_rows": int(rows.q),
    }
    info = {"kappa": int(raw.kappa), "rows": int(h.shape[0]), "state": state_layout(p)}
    return cl, kwargs, info


def design_bundle(pid: PidParams | None = None, mass: float = 14.0, u_lim: float = U_LIM) -> bytes:
    """The design bundle ``loadrt refgov bundle=FILE`` reads (written by refgov's one bundle
    writer, ``refgov._core.write_scalar_bundle``)."""
    from refgov import _core

    writer = getattr(_core, "write_scalar_bundle", None)
    if writer is None:
        raise RuntimeError(
            "this refgov build has no bundle writer (refgov._core.write_scalar_bundle)"
        )
    p = (pid or STAGE_PID).validate()
    cl, kwargs, info = design_governor(p, mass, u_lim)
    import refgov

    prov = {
        "refgov_version": refgov.__version__,
        "governor": "scalar",
        "loop": "rigid body 1/(M s^2) under LinuxCNC pid (refgov.linuxcnc)",
        "mass": repr(float(mass)),
        "ts": repr(cl.ts),
        "u_lim": repr(float(u_lim)),
        "pid": repr({k: v for k, v in asdict(p).items() if v}),
        "state": ",".join(("position", "velocity", *info["state"])),
        "kappa": str(info["kappa"]),
        "units": "SI: m, s, N, kg; x = [position, velocity, pid state]",
    }
    return bytes(writer(**kwargs, u_lim=float(u_lim), ts=cl.ts, provenance=prov))


def governor_from_bundle(data: bytes) -> Any:
    """The governor a bundle holds, through refgov's loader when the build has it (else the
    same design rebuilt in memory)."""
    from refgov import _core

    loader = getattr(_core, "load_bundle", None)
    if loader is not None:
        return loader(data)
    _, kwargs, _ = design_governor()
    return _core.Governor(**kwargs)


def read_record(path: str) -> dict[str, np.ndarray]:
    """A record.hal log: ``position``, ``velocity``, ``u``, ``r``, ``w`` (exact doubles),
    ``saturated``, ``status``, ``guarantee``."""
    raw = read_sampler(path, RECORD_COLUMNS)
    vals = join_bits(raw[:, 0:10:2], raw[:, 1:10:2])
    out = {
        name: vals[:, i].copy() for i, name in enumerate(("position", "velocity", "u", "r", "w"))
    }
    out["saturated"] = raw[:, 10].astype(bool)
    out["status"] = raw[:, 11].astype(np.int32)
    out["guarantee"] = raw[:, 12].astype(np.int32)
    out["servo_time"] = raw[:, 13]
    out["pid_time"] = raw[:, 14]
    out["refgov_time"] = raw[:, 15]
    return out


def _time_stats(clocks: np.ndarray, ns_per_clock: float) -> dict[str, float]:
    """Median, p99, p99.9 and max [ns] of per-period times (the first 20 periods, the start-up
    with its page faults, left out)."""
    c = np.asarray(clocks[20:], dtype=float) * ns_per_clock
    return {
        "median_ns": float(np.median(c)),
        "p99_ns": float(np.percentile(c, 99)),
        "p999_ns": float(np.percentile(c, 99.9)),
        "max_ns": float(np.max(c)),
    }


def _settling(plant: Any, pos: np.ndarray, vel: np.ndarray, force: np.ndarray) -> float | None:
    from refgov.metrics import settling_time

    return settling_time(plant, np.column_stack([pos, vel]), force, 0.0)


def model_run(config: str, n: int, bundle: bytes | None = None) -> dict[str, Any]:
    """refgov's own simulation of a configuration, ``n`` samples from the impulse: conv1 and
    governed through ``refgov._core.simulate`` (the linear loop of :func:`linuxcnc_loop`, the
    governor from the bundle), conv2 through :func:`simulate_exact` (pid.c's clipping and
    anti-windup, which the batched simulation does not model)."""
    from refgov import simulate

    w = np.zeros(n)
    w[0] = IMPULSE_N
    cl = linuxcnc_loop(STAGE_PID)
    if config == "conv2":
        tr = simulate_exact(with_limit(STAGE_PID, U_LIM), w)
    elif config == "conv1":
        tr = simulate(**cl.sim_blocks(), w=w, r_star=0.0)
    elif config == "governed":
        if bundle is None:
            raise ParameterError("bundle", "the governed model needs the bundle")
        tr = simulate(**cl.sim_blocks(), w=w, r_star=0.0, governor=governor_from_bundle(bundle))
    else:
        raise ParameterError("config", f"must be one of {CONFIGS}, got {config!r}")
    x = np.asarray(tr["x"])
    u = np.asarray(tr["u"], dtype=float)
    return {
        "settling_s": _settling(cl.plant, x[:, 0], x[:, 1], u + w),
        "max_abs_u": float(np.max(np.abs(u))),
        "u": u,
        "r": np.asarray(tr["r"], dtype=float),
    }


def parse_timing(log: str) -> dict[str, int]:
    """``show thread`` and ``show param *.tmax`` of a halrun log: the servo thread's last and
    max time and each function's tmax, in rtapi_get_clocks() units."""
    out: dict[str, int] = {}
    m = re_search(r"^\s*\d+\s+YES\s+servo\s+\(\s*(-?\d+),\s*(-?\d+)\s*\)", log)
    if m:
        out["servo.time"] = int(m[0])
        out["servo.tmax"] = int(m[1])
    for name, value in re_findall(r"^\s*\d+\s+s32\s+RW\s+(-?\d+)\s+(\S+)\.tmax\s*$", log):
        out[f"{value}.tmax"] = int(name)
    return out


def re_search(pattern: str, text: str) -> tuple[str, ...] | None:
    import re

    m = re.search(pattern, text, flags=re.M)
    return None if m is None else m.groups()


def re_findall(pattern: str, text: str) -> list[tuple[str, ...]]:
    import re

    return re.findall(pattern, text, flags=re.M)


def analyze(outdir: str, tsc_hz: float) -> dict[str, Any]:
    """Writes ``OUTDIR/<config>.tsv`` (``t position u r``, one row per servo period, t = 0 at
    the impulse) from each ``<config>.raw`` halsampler log and returns result.json's content.

    ``tsc_hz`` converts LinuxCNC's thread times (TSC clocks on x86 uspace) to ns.
    """
    import os

    plant = rigid_body(14.0, STAGE_PID.periodfp)
    ts = STAGE_PID.periodfp
    limit = U_LIM * (1.0 + 1e-9)
    bundle_path = os.path.join(outdir, "governed.rgb")
    bundle = open(bundle_path, "rb").read() if os.path.exists(bundle_path) else None
    result: dict[str, Any] = {}
    for config in CONFIGS:
        raw_path = os.path.join(outdir, f"{config}.raw")
        if not os.path.exists(raw_path):
            continue
        rec = read_record(raw_path)
        hits = np.nonzero(rec["w"] != 0.0)[0]
        if hits.size != 1 or rec["w"][hits[0]] != IMPULSE_N:
            raise RuntimeError(f"{raw_path}: expected one {IMPULSE_N} N impulse sample")
        k0 = int(hits[0])
        n = rec["u"].size
        t = (np.arange(n) - k0) * ts
        with open(os.path.join(outdir, f"{config}.tsv"), "w", encoding="ascii") as f:
            f.write("t\tposition\tu\tr\n")
            for row in zip(t, rec["position"], rec["u"], rec["r"], strict=True):
                f.write("\t".join(repr(float(v)) for v in row) + "\n")
        sl = slice(k0, None)
        force = rec["u"][sl] + rec["w"][sl]
        settle = _settling(plant, rec["position"][sl], rec["velocity"][sl], force)
        model = model_run(config, n - k0, bundle)
        log_path = os.path.join(outdir, f"{config}.halrun.log")
        timing = parse_timing(open(log_path).read()) if os.path.exists(log_path) else {}
        ns = 1e9 / tsc_hz
        entry: dict[str, Any] = {
            "settling_s": settle,
            "max_abs_u": float(np.max(np.abs(rec["u"]))),
            "samples_over_limit": int(np.sum(np.abs(rec["u"]) > limit)),
            "servo_max_time_ns": None
            if "servo.tmax" not in timing
            else float(timing["servo.tmax"] * ns),
            "model_settling_s": model["settling_s"],
            "model_max_abs_u": model["max_abs_u"],
            "settling_vs_model": None
            if settle is None or not model["settling_s"]
            else float(settle / model["settling_s"] - 1.0),
            "pid_saturated_samples": int(np.sum(rec["saturated"])),
            "samples": int(n - k0),
            "impulse_sample": k0,
            "max_abs_du_vs_model": float(np.max(np.abs(rec["u"][sl] - model["u"]))),
            "servo_time_ns": None
            if "servo.time" not in timing
            else float(timing["servo.time"] * ns),
            "function_tmax_ns": {
                k[: -len(".tmax")]: float(v * ns)
                for k, v in timing.items()
                if k.endswith(".tmax") and k != "servo.tmax"
            },
        }
        entry["servo_time"] = _time_stats(rec["servo_time"], ns)
        entry["pid_time"] = _time_stats(rec["pid_time"], ns)
        if config == "governed":
            entry["refgov_time"] = _time_stats(rec["refgov_time"], ns)
            st = rec["status"][sl]
            entry["status_counts"] = {str(int(s)): int(np.sum(st == s)) for s in np.unique(st)}
            entry["max_abs_dr_vs_model"] = float(np.max(np.abs(rec["r"][sl] - model["r"])))
        result[config] = entry
    result["tsc_hz"] = float(tsc_hz)
    result["limit_N"] = U_LIM
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m refgov.linuxcnc design --out FILE`` | ``analyze OUTDIR --tsc-hz HZ``."""
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(prog="refgov.linuxcnc", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("design", help="write the governor bundle for the example's pid loop")
    d.add_argument("--out", required=True, help="bundle file to write")
    a = sub.add_parser("analyze", help="tsv files and result.json from a run.sh output folder")
    a.add_argument("outdir")
    a.add_argument("--tsc-hz", type=float, default=1e9, help="rtapi clock rate [Hz]")
    args = ap.parse_args(argv)
    if args.cmd == "design":
        try:
            data = design_bundle()
        except (ValueError, RuntimeError) as err:
            print(f"refgov.linuxcnc design: error: {err}", file=sys.stderr)
            return 2
        with open(args.out, "wb") as f:
            f.write(data)
        print(f"refgov.linuxcnc design: {args.out} ({len(data)} bytes)")
        return 0
    res = analyze(args.outdir, args.tsc_hz)
    with open(f"{args.outdir}/result.json", "w", encoding="ascii") as f:
        json.dump(res, f, indent=2)
    for config in CONFIGS:
        if config in res:
            e = res[config]
            print(
                f"{config:9s} settling {e['settling_s']} s (model {e['model_settling_s']} s), "
                f"max|u| {e['max_abs_u']:.6f} N (model {e['model_max_abs_u']:.6f}), "
                f"over limit {e['samples_over_limit']}, pid saturated "
                f"{e['pid_saturated_samples']}, servo max {e['servo_max_time_ns']} ns"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
