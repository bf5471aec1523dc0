"""Stage models, the paper's PID design and the closed-loop assembly (offline, SI units).

The plant is single-input single-output and strictly proper: ``x_p+ = A_p x_p + B_p (u + w)``,
``y = C_p x_p`` (position in m, force in N). The default is the paper's rigid-body stage
``P(s) = 1 / (M s^2)`` discretized by zero-order hold; any continuous or discrete state-space
model goes through the same path (:meth:`Plant.from_continuous`, :meth:`Plant.from_discrete`).

The controller is the lab's "bandwidth f" PID with a first-order derivative filter
(``docs/reproduce.md``, FACTS.md)::

    C(s) = (6 M w^2 s^2 + 4 M w^3 s + M w^4) / (s (s + 4 w)),   w = 2 pi f_pole,

which puts all four closed-loop poles of the continuous rigid-body loop at ``s = -w``; it is
discretized by Tustin (``scipy.signal.cont2discrete(..., method="bilinear")``).

The closed loop uses the state ordering ``x = [x_p, x_c]`` of ``docs/CONTRACT.md``::

    x+ = A x + B r + B_w w,   y = C x,   u = L x + D r.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize as opt
import scipy.signal as sig

__all__ = [
    "ClosedLoop",
    "Controller",
    "ParameterError",
    "PidDesign",
    "Plant",
    "build_closed_loop",
    "design_pid",
    "paper_loop",
    "rigid_body",
]


class ParameterError(ValueError):
    """A bad design parameter; ``param`` names it (for one-line CLI errors)."""

    def __init__(self, param: str, message: str) -> None:
        super().__init__(f"{param}: {message}")
        self.param = param


def _positive_finite(name: str, value: float) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ParameterError(name, f"must be a positive finite number, got {value!r}")
    return v


def _as_matrix(name: str, value: Any, shape: tuple[int | None, int | None]) -> np.ndarray:
    arr = np.atleast_2d(np.asarray(value, dtype=float))
    for axis, want in enumerate(shape):
        if want is not None and arr.shape[axis] != want:
            raise ParameterError(name, f"expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, "must be finite")
    return arr


@dataclass(frozen=True)
class Plant:
    """Discrete SISO plant ``x_p+ = ap x_p + bp (u + w)``, ``y = cp x_p``.

    Attributes:
        ap: (np, np) state matrix.
        bp: (np,) input column (force in N to state).
        cp: (np,) output row (state to position in m).
        ts: sample period [s].
        bw: (np,) disturbance column; the paper's disturbance is a force at the plant input,
            so ``bw = bp`` by default.
        mass: rigid-body mass [kg] when the plant is ``1/(M s^2)`` (enables the exact
            parabolic intersample path in :mod:`refgov.metrics`), else ``None``.
        continuous: ``(a, b, c)`` continuous model the discrete one came from by ZOH, if any
            (used for the exact intersample response of a general plant).
    """

    ap: np.ndarray
    bp: np.ndarray
    cp: np.ndarray
    ts: float
    bw: np.ndarray
    mass: float | None = None
    continuous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def n(self) -> int:
        """Number of plant states."""
        return self.ap.shape[0]

    @classmethod
    def from_continuous(
        cls, a: Any, b: Any, c: Any, ts: float, d: float = 0.0, mass: float | None = None
    ) -> Plant:
        """ZOH-discretizes the continuous SISO model ``x' = a x + b u``, ``y = c x``.

        ``d`` must be 0: the loop measures y before computing u, so a feedthrough would be an
        algebraic loop.
        """
        ts = _positive_finite("ts", ts)
        a = _as_matrix("a", a, (None, None))
        if a.shape[0] != a.shape[1]:
            raise ParameterError("a", f"must be square, got {a.shape}")
        n = a.shape[0]
        b = _as_matrix("b", np.reshape(np.asarray(b, dtype=float), (n, -1)), (n, 1))
        c = _as_matrix("c", np.reshape(np.asarray(c, dtype=float), (-1, n)), (1, n))
        if float(d) != 0.0:
            raise ParameterError("d", "the plant must be strictly proper (d = 0)")
        ad, bd, cd, _, _ = sig.cont2discrete((a, b, c, np.zeros((1, 1))), ts, method="zoh")
        bp = bd.ravel()
        return cls(
            ap=ad,
            bp=bp,
            cp=cd.ravel(),
            ts=ts,
            bw=bp.copy(),
            mass=mass,
            continuous=(a, b.ravel(), c.ravel()),
        )

    @classmethod
    def from_discrete(cls, ap: Any, bp: Any, cp: Any, ts: float, bw: Any | None = None) -> Plant:
        """A plant given directly in discrete time (no intersample model: metrics then work at
        sample resolution)."""
        ts = _positive_finite("ts", ts)
        ap = _as_matrix("ap", ap, (None, None))
        if ap.shape[0] != ap.shape[1]:
            raise ParameterError("ap", f"must be square, got {ap.shape}")
        n = ap.shape[0]
        bp_ = _as_matrix("bp", np.ravel(bp)[None, :], (1, n)).ravel()
        cp_ = _as_matrix("cp", np.ravel(cp)[None, :], (1, n)).ravel()
        bw_ = bp_.copy() if bw is None else _as_matrix("bw", np.ravel(bw)[None, :], (1, n)).ravel()
        return cls(ap=ap, bp=bp_, cp=cp_, ts=ts, bw=bw_)

    @classmethod
    def from_transfer_function(cls, num: Any, den: Any, ts: float) -> Plant:
        """A continuous SISO transfer function ``num(s)/den(s)`` (strictly proper)."""
        a, b, c, d = sig.tf2ss(np.atleast_1d(num), np.atleast_1d(den))
        if np.any(np.abs(d) > 0):
            raise ParameterError("num", "the plant must be strictly proper")
        return cls.from_continuous(a, b, c, ts)


def rigid_body(mass: float, ts: float) -> Plant:
    """The paper's stage ``P(s) = 1/(M s^2)``, states ``[position m, velocity m/s]``, ZOH."""
    mass = _positive_finite("mass", mass)
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0 / mass]])
    c = np.array([[1.0, 0.0]])
    return Plant.from_continuous(a, b, c, ts, mass=mass)


@dataclass(frozen=True)
class PidDesign:
    """The continuous PID design ``C(s) = num(s)/den(s)`` and its parallel-form gains.

    ``C(s) = kp + ki/s + kd s / (tau s + 1)``: kp [N/m], ki [N/(m s)], kd [N s/m], tau [s].
    """

    mass: float
    pole_hz: float
    omega: float
    num: np.ndarray
    den: np.ndarray
    kp: float
    ki: float
    kd: float
    tau: float
    continuous_poles: np.ndarray


def design_pid(mass: float, pole_hz: float) -> PidDesign:
    """The lab's PID for ``1/(M s^2)``: all four continuous closed-loop poles at ``-2 pi f``."""
    mass = _positive_finite("mass", mass)
    pole_hz = _positive_finite("pole_hz", pole_hz)
    w = 2.0 * np.pi * pole_hz
    num = np.array([6.0 * mass * w**2, 4.0 * mass * w**3, mass * w**4])
    den = np.array([1.0, 4.0 * w, 0.0])
    # Partial fractions of num / (s (s + a)), a = 4 w: ki/s + kp + kd s/(s/a + 1).
    a = 4.0 * w
    ki = num[2] / a
    high = num[0]  # C(s) -> num[0] as s -> inf, equals kp + kd a.
    resid = num[1] - ki - num[0] * a  # (num[0] s + num[1] - ki)/(s + a) = high + resid/(s+a)
    kd = -resid / a**2
    kp = high - kd * a
    # Continuous characteristic polynomial of the rigid-body loop: M s^2 den + num.
    char = np.polyadd(np.polymul([mass, 0.0, 0.0], den), num)
    return PidDesign(
        mass=mass,
        pole_hz=pole_hz,
        omega=w,
        num=num,
        den=den,
        kp=float(kp),
        ki=float(ki),
        kd=float(kd),
        tau=1.0 / a,
        continuous_poles=np.roots(char),
    )


@dataclass(frozen=True)
class Controller:
    """Discrete controller ``x_c+ = ac x_c + bc e + bf r``, ``u = cc x_c + dc e + df r``,
    ``e = r - y``.

    ``bf``/``df`` are an optional feedforward path from the reference alone (a controller that
    sees r and y separately, such as LinuxCNC's ``pid`` with FF gains or
    ``error-previous-target``; :mod:`refgov.linuxcnc`); ``None``/0 for an error-only
    controller, the only kind ``refgov._core.simulate`` takes (:meth:`ClosedLoop.sim_blocks`).
    """

    ac: np.ndarray
    bc: np.ndarray
    cc: np.ndarray
    dc: float
    ts: float
    design: PidDesign | None = None
    bf: np.ndarray | None = None
    df: float = 0.0

    @property
    def n(self) -> int:
        """Number of controller states."""
        return self.ac.shape[0]

    @property
    def has_feedforward(self) -> bool:
        """True when the reference enters other than through the error."""
        return self.df != 0.0 or (self.bf is not None and bool(np.any(self.bf != 0.0)))

    @classmethod
    def tustin(cls, num: Any, den: Any, ts: float, design: PidDesign | None = None) -> Controller:
        """Tustin (bilinear) discretization of the continuous controller ``num(s)/den(s)``."""
        ts = _positive_finite("ts", ts)
        a, b, c, d = sig.tf2ss(np.atleast_1d(num), np.atleast_1d(den))
        ad, bd, cd, dd, _ = sig.cont2discrete((a, b, c, d), ts, method="bilinear")
        return cls(ac=ad, bc=bd.ravel(), cc=cd.ravel(), dc=float(dd[0, 0]), ts=ts, design=design)

    @classmethod
    def pid(cls, mass: float, pole_hz: float, ts: float) -> Controller:
        """The paper's PID (:func:`design_pid`), discretized by Tustin."""
        d = design_pid(mass, pole_hz)
        return cls.tustin(d.num, d.den, ts, design=d)


@dataclass(frozen=True)
class ClosedLoop:
    """The closed loop of a plant and a controller, ``x = [x_p, x_c]``.

    ``x+ = a x + b r + bw w``, ``y = c x``, ``u = l x + d r`` (u: controller output, N).
    """

    plant: Plant
    controller: Controller
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    l: np.ndarray  # noqa: E741 - the paper's name for the constraint-output matrix
    d: float
    bw: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of closed-loop states."""
        return self.a.shape[0]

    @property
    def ts(self) -> float:
        """Sample period [s]."""
        return self.plant.ts

    def poles(self) -> np.ndarray:
        """Discrete closed-loop poles (eigenvalues of A)."""
        return np.linalg.eigvals(self.a)

    def spectral_radius(self) -> float:
        """Largest pole magnitude; < 1 for a stable loop."""
        return float(np.max(np.abs(self.poles())))

    def poles_s(self) -> np.ndarray:
        """Closed-loop poles mapped back to continuous time, ``log(z)/Ts`` [rad/s]."""
        return np.log(self.poles().astype(complex)) / self.ts

    def frequency_response(self, f_hz: np.ndarray) -> np.ndarray:
        """Complementary sensitivity ``T(e^{j 2 pi f Ts}) = C (zI - A)^-1 B`` (r to y)."""
        z = np.exp(1j * 2.0 * np.pi * np.asarray(f_hz, dtype=float) * self.ts)
        eye = np.eye(self.n)
        return np.array([self.c @ np.linalg.solve(zk * eye - self.a, self.b) for zk in z])

    def bandwidth_hz(self) -> float | None:
        """The -3 dB bandwidth [Hz]: first frequency where ``|T| = |T(1)| / sqrt(2)``."""
        nyq = 0.5 / self.ts
        dc = abs(self.frequency_response(np.array([1e-9 * nyq]))[0])
        f = np.geomspace(1e-6 * nyq, 0.999 * nyq, 2000)
        mag = np.abs(self.frequency_response(f)) / dc
        below = np.nonzero(mag < 1.0 / np.sqrt(2.0))[0]
        if below.size == 0:
            return None
        k = below[0]
        if k == 0:
            return float(f[0])

        def gap(fr: float) -> float:
            return abs(self.frequency_response(np.array([fr]))[0]) / dc - 1.0 / np.sqrt(2.0)

        return float(opt.brentq(gap, f[k - 1], f[k], xtol=1e-9))

    def sim_blocks(self) -> dict[str, Any]:
        """The discrete blocks exactly as ``refgov._core.simulate`` takes them.

        Raises:
            ParameterError: the controller has a feedforward path (simulate takes error-only
                controllers); simulate the closed loop ``(a, b, l, d)`` instead.
        """
        p, k = self.plant, self.controller
        if k.has_feedforward:
            raise ParameterError(
                "controller", "has a reference feedforward (bf/df): not an error-only block"
            )
        return {
            "ap": p.ap,
            "bp": p.bp,
            "cp": p.cp,
            "ac": k.ac,
            "bc": k.bc,
            "cc": k.cc,
            "dc": k.dc,
        }

    def report(self) -> dict[str, Any]:
        """Gains, poles and bandwidth as plain JSON-friendly values."""
        out: dict[str, Any] = {
            "ts_s": self.ts,
            "n_states": self.n,
            "spectral_radius": self.spectral_radius(),
            "poles_z": [[float(p.real), float(p.imag)] for p in self.poles()],
            "poles_s_rad_s": [[float(p.real), float(p.imag)] for p in self.poles_s()],
            "bandwidth_hz": self.bandwidth_hz(),
        }
        d = self.controller.design
        if d is not None:
            out["pid"] = {
                "kp_N_per_m": d.kp,
                "ki_N_per_m_s": d.ki,
                "kd_N_s_per_m": d.kd,
                "tau_s": d.tau,
                "design_pole_rad_s": -d.omega,
            }
        return out


def build_closed_loop(
    plant: Plant, controller: Controller, check_stable: bool = True
) -> ClosedLoop:
    """Assembles ``x = [x_p, x_c]`` with ``u = cc x_c + dc (r - cp x_p) + df r``.

    Raises:
        ParameterError: sample periods differ, or (``check_stable``) the loop is not stable.
    """
    if abs(plant.ts - controller.ts) > 1e-12 * plant.ts:
        raise ParameterError("ts", "plant and controller sample periods differ")
    ap, bp, cp = plant.ap, plant.bp[:, None], plant.cp[None, :]
    ac, bc, cc, dc = controller.ac, controller.bc[:, None], controller.cc[None, :], controller.dc
    npl, nc = plant.n, controller.n
    l_row = np.hstack([-dc * cp, cc])
    a = np.block([[ap + bp @ (-dc * cp), bp @ cc], [-bc @ cp, ac]])
    bf = np.zeros(nc) if controller.bf is None else np.asarray(controller.bf, dtype=float)
    d_total = float(dc + controller.df)
    b = np.concatenate([plant.bp * d_total, controller.bc + bf])
    c = np.concatenate([plant.cp, np.zeros(nc)])
    bw = np.concatenate([plant.bw, np.zeros(nc)])
    cl = ClosedLoop(
        plant=plant,
        controller=controller,
        a=a,
        b=b,
        c=c,
        l=l_row.ravel(),
        d=d_total,
        bw=bw,
        extra={"n_plant": npl, "n_controller": nc},
    )
    if check_stable:
        rho = cl.spectral_radius()
        if not rho < 1.0:
            raise ParameterError(
                "pole_hz", f"the closed loop is unstable (spectral radius {rho:.6g} >= 1)"
            )
    return cl


def paper_loop(mass: float = 14.0, pole_hz: float = 10.0, ts: float = 1e-3) -> ClosedLoop:
    """The paper's loop: rigid body, PID with poles at ``-2 pi pole_hz``, Tustin, ZOH."""
    plant = rigid_body(mass, ts)
    ts = plant.ts
    pole_hz = _positive_finite("pole_hz", pole_hz)
    if not pole_hz * ts < 0.5:
        raise ParameterError("pole_hz", "must be below the Nyquist frequency 1/(2 ts)")
    return build_closed_loop(plant, Controller.pid(mass, pole_hz, ts))
