"""Parameters of the simulated linear-motor stage behind the real-time loop (SI units).

The stage itself is Rust (``crates/refgov-rt/src/stage.rs``, ``refgov._core.run_loop``); this
module builds its parameters. The model::

    true mass M (kg), viscous friction c (N s/m), encoder position y = p + q
    M p'' = F - c p',     q'' + 2 zeta w_f q' + w_f^2 q = k_m F / M    (optional flexible mode)
    F = sat_Fmax(gain u) (1 + e_r sin(2 pi p / pitch + phi_r))
        + a_c sin(2 pi p / pitch + phi_c) - F_c tanh(p' / v_c)
    y_measured = round((y + noise) / res) res

``u`` is the force the controller commands (plus the software disturbance, as in the paper's
experiment); ``gain`` is the actuator's force constant relative to the controller's model,
``mass`` differs from the model's 14 kg for a mass mismatch; ``delay`` (a fraction d of the
period) makes the force written in period k act from ``t_k + d Ts`` (the previous one before;
d = 1 is a whole sample late). :meth:`StageParams.ideal` switches everything off: then the
stage is exactly the ZOH-sampled ``1/(M s^2)`` the design assumes.

:meth:`StageParams.experiment` is the stage used to emulate the paper's experiment; its values
are plausible for a 14 kg air-guided linear-motor stage with a 1 nm encoder (the paper gives
only the mass, the guide, the motor type and the encoder resolution). Each is documented in
``docs/realtime.md`` with what it does to the four settling times.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from refgov import _core

__all__ = ["NONIDEALITIES", "StageParams"]


@dataclass(frozen=True)
class StageParams:
    """The simulated stage (every field SI; defaults = the ideal 14 kg rigid body).

    Attributes:
        mass: true moving mass [kg].
        viscous: viscous friction [N s/m].
        coulomb: Coulomb friction [N] (smoothed by ``tanh(v / coulomb_velocity)``).
        coulomb_velocity: velocity scale of the smoothing [m/s].
        gain: actuator force per commanded newton (force-constant mismatch).
        thrust_limit: amplifier/motor force limit [N] (``inf`` = none).
        ripple: relative force-constant ripple.
        cogging: cogging force amplitude [N].
        pitch: magnet pitch [m].
        ripple_phase, cogging_phase: phases [rad].
        flex_hz: flexible-mode frequency [Hz] (0 = none).
        flex_damping: its damping ratio.
        flex_gain: its modal gain relative to the rigid body.
        resolution: encoder resolution [m] (0 = no quantization).
        noise: sensor noise standard deviation [m].
        seed: noise seed (deterministic).
        delay: computation delay as a fraction of the period (0..1).
        substeps: integration sub-steps per period for the nonlinear forces (0 = automatic).
        initial: initial (position [m], velocity [m/s]).
        lost_frame_every: every this many reads the last position is repeated (0 = never).
        glitch_every: every this many reads the position is off by ``glitch_counts`` encoder
            counts for that one read (0 = never).
        glitch_counts: glitch size in counts (of ``resolution``, or of 1 nm without one).
        nonfinite_every: every this many reads the position is NaN (0 = never).
    """

    mass: float = 14.0
    viscous: float = 0.0
    coulomb: float = 0.0
    coulomb_velocity: float = 1e-5
    gain: float = 1.0
    thrust_limit: float = math.inf
    ripple: float = 0.0
    cogging: float = 0.0
    pitch: float = 0.016
    ripple_phase: float = 0.0
    cogging_phase: float = 0.0
    flex_hz: float = 0.0
    flex_damping: float = 0.02
    flex_gain: float = 0.0
    resolution: float = 0.0
    noise: float = 0.0
    seed: int = 1
    delay: float = 0.0
    substeps: int = 0
    initial: tuple[float, float] = (0.0, 0.0)
    lost_frame_every: int = 0
    glitch_every: int = 0
    glitch_counts: float = 65536.0
    nonfinite_every: int = 0

    @classmethod
    def ideal(cls, mass: float = 14.0) -> StageParams:
        """Every non-ideality off: exactly the ZOH-sampled rigid body of mass ``mass`` [kg]."""
        return cls(mass=float(mass))

    @classmethod
    def experiment(cls, mass: float = 14.0) -> StageParams:
        """A plausible 14 kg air-guided linear-motor stage with a 1 nm encoder.

        Air guide: almost no friction (viscous 2 N s/m from air film and motor eddy currents,
        0.02 N of cable drag as Coulomb friction); ironless motor: 1 % force-constant ripple,
        0.05 N cogging, 32 mm magnet pitch, a 300 N peak force; a 1 nm encoder with 0.5 nm rms
        noise; a lightly damped structural mode at 320 Hz with 3 % modal gain; the force acts
        100 us (0.1 Ts) after the sampling instant (A/D, computation and D/A latency); the
        actual force constant 3 % below the model's.
        """
        # The values are defined once, in crates/refgov-rt (SimParams::experiment), so the
        # standalone runner's --stage experiment is this same stage.
        d: dict[str, Any] = dict(_core.stage_preset("experiment", float(mass)))
        d["initial"] = tuple(d["initial"])
        return cls(**d)

    def with_mass_mismatch(self, fraction: float, nominal: float = 14.0) -> StageParams:
        """The same stage with true mass ``nominal (1 + fraction)`` [kg]."""
        if not (math.isfinite(fraction) and fraction > -1.0):
            raise ValueError(f"fraction: must be finite and > -1, got {fraction!r}")
        return replace(self, mass=nominal * (1.0 + fraction))

    def only(self, *names: str) -> StageParams:
        """The ideal stage with only the named non-idealities of this one (see
        :data:`NONIDEALITIES`) switched on."""
        base = StageParams.ideal(self.mass)
        kw: dict[str, Any] = {}
        for name in names:
            if name not in NONIDEALITIES:
                raise ValueError(f"names: unknown non-ideality {name!r}")
            for f in NONIDEALITIES[name]:
                kw[f] = getattr(self, f)
        return replace(base, **kw)

    def as_dict(self) -> dict[str, Any]:
        """The keyword dict ``refgov._core.run_loop`` takes as ``stage``."""
        d = asdict(self)
        d["initial"] = tuple(float(v) for v in self.initial)
        d["seed"] = int(self.seed)
        d["substeps"] = int(self.substeps)
        for k in ("lost_frame_every", "glitch_every", "nonfinite_every"):
            d[k] = int(d[k])
        d["delay"] = float(self.delay)
        return d

    def describe(self) -> dict[str, Any]:
        """JSON-friendly dict (``inf`` as a string)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = "inf" if isinstance(v, float) and math.isinf(v) else v
        out["initial"] = list(self.initial)
        return out


#: Groups of fields that make up each named non-ideality (for one-at-a-time studies).
NONIDEALITIES: dict[str, tuple[str, ...]] = {
    "friction": ("viscous", "coulomb", "coulomb_velocity"),
    "ripple": ("ripple", "cogging", "pitch", "ripple_phase", "cogging_phase"),
    "thrust_limit": ("thrust_limit",),
    "gain": ("gain",),
    "flex": ("flex_hz", "flex_damping", "flex_gain"),
    "quantization": ("resolution",),
    "noise": ("noise", "seed"),
    "delay": ("delay",),
}
