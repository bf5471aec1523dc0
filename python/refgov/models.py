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

Models made elsewhere come in through :meth:`Plant.from_lti` and :meth:`Controller.from_lti`
(python-control ``StateSpace``/``TransferFunction``, SciPy ``lti``/``dlti`` in any of its three
forms), and a closed loop refgov did not build through :meth:`ClosedLoop.from_matrices`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, cast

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


def _lti_data(
    name: str, sys: Any, observable: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float | bool | None]:
    """``(a, b, c, d, dt)`` of a SISO python-control or SciPy LTI model; dt = 0 continuous.

    State-space models keep their own coordinates. Transfer functions and zero-pole-gain models
    are realized by ``scipy.signal.tf2ss`` (the controllable canonical form, as
    :meth:`Controller.tustin` does), or with ``observable`` in the observability canonical form
    ``x = [y, y' - h_1 u, ...]``: for a plant without zeros the states are position, velocity,
    ..., so ``1/(M s^2)`` gives exactly :func:`rigid_body`'s model.
    """
    kind = type(sys).__module__.split(".")[0]
    if kind == "control":
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise ParameterError(
                name, f"must be SISO, got {sys.noutputs} outputs x {sys.ninputs} inputs"
            )
        dt = sys.dt
        if hasattr(sys, "A"):
            a, b, c, d = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
        elif hasattr(sys, "num") and hasattr(sys, "den"):
            num = np.atleast_1d(np.asarray(sys.num[0][0], dtype=float))
            den = np.atleast_1d(np.asarray(sys.den[0][0], dtype=float))
            a, b, c, d = _tf_realization(name, num, den, observable)
        else:
            raise ParameterError(name, f"unsupported python-control model {type(sys).__name__}")
    elif kind == "scipy" and isinstance(sys, sig.lti | sig.dlti):
        dt = 0.0 if isinstance(sys, sig.lti) else sys.dt
        if isinstance(sys, sig.StateSpace):
            a, b, c, d = (
                np.atleast_2d(np.asarray(m, dtype=float)) for m in (sys.A, sys.B, sys.C, sys.D)
            )
            if b.shape[1] != 1 or c.shape[0] != 1:
                raise ParameterError(
                    name, f"must be SISO, got {c.shape[0]} outputs x {b.shape[1]} inputs"
                )
        else:
            # Here sys is a TransferFunction or a ZerosPolesGain (StateSpace is handled above).
            tf = cast(
                "sig.TransferFunction[Any, Any]",
                sys.to_tf() if isinstance(sys, sig.ZerosPolesGain) else sys,
            )
            num = np.atleast_1d(np.asarray(tf.num, dtype=float))
            if num.ndim > 1:
                raise ParameterError(name, f"must be SISO, got numerator shape {num.shape}")
            den = np.atleast_1d(np.asarray(tf.den, dtype=float))
            a, b, c, d = _tf_realization(name, num, den, observable)
    else:
        raise ParameterError(
            name,
            "expected a python-control StateSpace/TransferFunction or a scipy.signal lti/dlti "
            f"(StateSpace, TransferFunction, ZerosPolesGain), got {type(sys).__name__}",
        )
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ParameterError(name, f"state matrix must be square, got {a.shape}")
    for m in (a, b, c, d):
        if not np.all(np.isfinite(m)):
            raise ParameterError(name, "contains NaN or infinity")
    return a, b.reshape(-1, 1), c.reshape(1, -1), d.reshape(1, 1), dt


def _tf_realization(
    name: str, num: np.ndarray, den: np.ndarray, observable: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    if den.size == 0:
        raise ParameterError(name, "the denominator is zero")
    if num.size > den.size:
        raise ParameterError(
            name,
            f"is improper (numerator degree {num.size - 1} > denominator degree {den.size - 1})",
        )
    if num.size == 0:
        num = np.zeros(1)
    if den.size == 1:
        # A static gain: no states.
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[num[-1] / den[0]]])
    if not observable:
        a, b, c, d = sig.tf2ss(num, den)
        return a, b, c, d
    # Observability canonical form: x_i' = x_{i+1} + h_i u, y = x_1 + h_0 u, with the Markov
    # parameters h_k of num/den (den made monic): num_k = sum_{j<=k} den_j h_{k-j}.
    n = den.size - 1
    dn = den / den[0]
    nm = np.concatenate([np.zeros(n + 1 - num.size), num]) / den[0]
    h = np.zeros(n + 1)
    for k in range(n + 1):
        h[k] = nm[k] - float(np.dot(dn[1 : k + 1], h[k - 1 :: -1][:k])) if k else nm[0]
    a = np.zeros((n, n))
    a[:-1, 1:] = np.eye(n - 1)
    a[-1, :] = -dn[:0:-1]
    c = np.zeros((1, n))
    c[0, 0] = 1.0
    return a, h[1:].reshape(n, 1), c, np.array([[h[0]]])


def _lti_timebase(
    name: str, dt: float | bool | None, ts: float | None, static: bool = False
) -> tuple[bool, float]:
    """``(continuous, ts)``: a continuous model needs ``ts``; a discrete one brings its own dt,
    which must agree with ``ts`` when both are given. A static gain (python-control gives it
    ``dt=None``) fits any timebase."""
    if dt is None and static:
        if ts is None:
            raise ParameterError("ts", f"required for the static gain {name}")
        return False, _positive_finite("ts", ts)
    if dt is None:
        raise ParameterError(name, "has an unspecified timebase (dt=None); give it dt=0 or dt=Ts")
    if dt is True:
        if ts is None:
            raise ParameterError("ts", f"{name} is discrete with an unspecified period: give ts")
        return False, _positive_finite("ts", ts)
    dt = float(dt)
    if dt == 0.0:
        if ts is None:
            raise ParameterError("ts", f"required to discretize the continuous model {name}")
        return True, _positive_finite("ts", ts)
    dt = _positive_finite(f"{name}.dt", dt)
    if ts is not None and abs(_positive_finite("ts", ts) - dt) > 1e-12 * dt:
        raise ParameterError("ts", f"{ts!r} differs from the discrete model's dt = {dt!r}")
    return False, dt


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
        return int(self.ap.shape[0])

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
    def from_lti(cls, sys: Any, ts: float | None = None) -> Plant:
        """A plant from a python-control ``StateSpace``/``TransferFunction`` or a SciPy
        ``signal.lti``/``dlti`` (``StateSpace``, ``TransferFunction``, ``ZerosPolesGain``):
        force [N] in, position [m] out, SISO and strictly proper.

        A continuous model is ZOH-discretized at ``ts`` [s] (as :meth:`from_continuous`); a
        discrete one keeps its dt, which must equal ``ts`` if given. A transfer function is
        realized with the states ``[y, y', ...]`` (observability canonical form; position and
        velocity for ``1/(M s^2)``, which thus gives :func:`rigid_body`'s model exactly).

        Raises:
            ParameterError: not SISO, not strictly proper, improper, bad timebase (names
                ``sys`` or ``ts``).
        """
        a, b, c, d, dt = _lti_data("sys", sys, observable=True)
        continuous, ts_ = _lti_timebase("sys", dt, ts)
        if a.shape[0] == 0:
            raise ParameterError("sys", "a plant without states (a static gain) cannot be a stage")
        if float(d[0, 0]) != 0.0:
            raise ParameterError("sys", "the plant must be strictly proper (no feedthrough)")
        if continuous:
            return cls.from_continuous(a, b, c, ts_)
        return cls.from_discrete(a, b, c, ts_)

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
        return int(self.ac.shape[0])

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
    def from_lti(cls, sys: Any, ts: float | None = None, method: str = "tustin") -> Controller:
        """A controller ``e = r - y`` [m] to ``u`` [N] from a python-control
        ``StateSpace``/``TransferFunction`` or a SciPy ``signal.lti``/``dlti`` (``StateSpace``,
        ``TransferFunction``, ``ZerosPolesGain``), SISO and proper.

        A continuous model is discretized at ``ts`` [s] by ``method``: ``"tustin"`` (bilinear,
        as :meth:`tustin`) or ``"zoh"``; a discrete one keeps its dt, which must equal ``ts`` if
        given. A static gain gives a controller without states.

        Raises:
            ParameterError: not SISO, improper, unknown method, bad timebase (names ``sys``,
                ``method`` or ``ts``).
        """
        methods = {"tustin": "bilinear", "zoh": "zoh"}
        if method not in methods:
            raise ParameterError("method", f"must be 'tustin' or 'zoh', got {method!r}")
        a, b, c, d, dt = _lti_data("sys", sys)
        continuous, ts_ = _lti_timebase("sys", dt, ts, static=a.shape[0] == 0)
        if continuous and a.shape[0] > 0:
            a, b, c, d, _ = sig.cont2discrete(
                (a, b, c, d), ts_, method=cast(Literal["bilinear", "zoh"], methods[method])
            )
        return cls(
            ac=np.asarray(a, dtype=float).reshape(a.shape[0], a.shape[0]),
            bc=np.asarray(b, dtype=float).ravel(),
            cc=np.asarray(c, dtype=float).ravel(),
            dc=float(np.asarray(d)[0, 0]),
            ts=ts_,
        )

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
        return int(self.a.shape[0])

    @classmethod
    def from_matrices(
        cls,
        a: Any,
        b: Any,
        c: Any,
        l: Any,  # noqa: E741 - the paper's name for the constraint-output matrix
        d: float,
        ts: float,
        bw: Any | None = None,
    ) -> ClosedLoop:
        """A closed loop refgov did not build: ``x+ = a x + b r (+ bw w)``, ``y = c x``,
        ``u = l x + d r`` (u: the constrained controller output [N], r [m], ts [s]).

        It works with :func:`refgov.admissible.admissible_set`, both governors and the
        batched simulations (:meth:`simulate`, ``refgov._core.simulate(**cl.sim_blocks())``):
        for those the loop is realized exactly as a plant holding the n states driven by a
        static controller, ``u = d (r - y_s)`` with ``y_s = -(l x) / d``, which needs
        ``d != 0``; the raw simulation's ``"y"`` is then ``y_s``, and :meth:`simulate` returns
        ``y = c x``. There is no physical plant, so the plant-based metrics
        (:mod:`refgov.metrics`) and the paper's initial state do not apply.

        Args:
            bw: (n,) disturbance input column [per N]; default zero (no disturbance path).

        Raises:
            ParameterError: a shape, a non-finite entry, ``ts``, or an unstable ``a`` (names
                the argument).
        """
        ts = _positive_finite("ts", ts)
        a_ = _as_matrix("a", a, (None, None))
        n = a_.shape[0]
        if a_.shape != (n, n) or n == 0:
            raise ParameterError("a", f"must be a nonempty square matrix, got shape {a_.shape}")

        def vec(name: str, v: Any) -> np.ndarray:
            arr = np.asarray(v, dtype=float)
            if arr.size != n or arr.ndim > 2 or (arr.ndim == 2 and 1 not in arr.shape):
                raise ParameterError(name, f"expected {n} entries (one per state), got {arr.shape}")
            arr = arr.ravel()
            if not np.all(np.isfinite(arr)):
                raise ParameterError(name, "must be finite")
            return arr

        b_, c_, l_ = vec("b", b), vec("c", c), vec("l", l)
        bw_ = np.zeros(n) if bw is None else vec("bw", bw)
        d_arr = np.asarray(d, dtype=float)
        if d_arr.size != 1:
            raise ParameterError("d", f"must be a scalar, got shape {d_arr.shape}")
        d_ = float(d_arr.ravel()[0])
        if not np.isfinite(d_):
            raise ParameterError("d", "must be finite")
        rho = float(np.max(np.abs(np.linalg.eigvals(a_))))
        if not rho < 1.0:
            raise ParameterError(
                "a", f"the closed loop is unstable (spectral radius {rho:.6g} >= 1)"
            )
        if d_ != 0.0:
            plant = Plant(ap=a_ - np.outer(b_, l_) / d_, bp=b_ / d_, cp=-l_ / d_, ts=ts, bw=bw_)
        else:
            plant = Plant(ap=a_, bp=b_, cp=c_, ts=ts, bw=bw_)  # no realization: sim_blocks refuses
        controller = Controller(ac=np.zeros((0, 0)), bc=np.zeros(0), cc=np.zeros(0), dc=d_, ts=ts)
        return cls(
            plant=plant,
            controller=controller,
            a=a_,
            b=b_,
            c=c_,
            l=l_,
            d=d_,
            bw=bw_,
            extra={"n_plant": n, "n_controller": 0, "from_matrices": True},
        )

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
        """Closed-loop poles mapped back to continuous time, ``log(z)/Ts`` [rad/s] (a pole at
        z = 0 maps to -inf)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            s: np.ndarray = np.log(self.poles().astype(complex)) / self.ts
        return s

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
            return float(abs(self.frequency_response(np.array([fr]))[0]) / dc - 1.0 / np.sqrt(2.0))

        return float(opt.brentq(gap, f[k - 1], f[k], xtol=1e-9))

    def sim_blocks(self) -> dict[str, Any]:
        """The discrete blocks exactly as ``refgov._core.simulate`` takes them.

        Raises:
            ParameterError: the controller has a feedforward path (simulate takes error-only
                controllers); simulate the closed loop ``(a, b, l, d)`` instead.
        """
        p, k = self.plant, self.controller
        if self.extra.get("from_matrices") and self.d == 0.0:
            raise ParameterError(
                "d", "a closed loop from matrices needs d != 0 to run in the batched simulation"
            )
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
            "bw": p.bw,
        }

    def simulate(
        self, w: Any, *, r_star: Any = 0.0, governor: Any = None, **kwargs: Any
    ) -> dict[str, np.ndarray]:
        """``refgov._core.simulate`` of this loop for disturbance ``w`` [N] per sample, with
        ``y = c x`` [m] (also for a loop from :meth:`from_matrices`); ``kwargs`` go to it."""
        from refgov._core import simulate

        out = simulate(**self.sim_blocks(), w=w, r_star=r_star, governor=governor, **kwargs)
        if self.extra.get("from_matrices"):
            out["y"] = np.asarray(out["x"]) @ self.c
        return out

    def report(self) -> dict[str, Any]:
        """Gains, poles and bandwidth as plain JSON-friendly values."""
        out: dict[str, Any] = {
            "ts_s": self.ts,
            "n_states": self.n,
            "spectral_radius": self.spectral_radius(),
            "poles_z": [[float(p.real), float(p.imag)] for p in self.poles()],
            # A pole at z = 0 (the u_{k-1} state of a force-rate limit) has no s: None.
            "poles_s_rad_s": [
                [float(p.real), float(p.imag)] if np.isfinite(p) else None for p in self.poles_s()
            ],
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
