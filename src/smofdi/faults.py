"""Actuator fault models, eqs. (5)-(7), and actuator limits.

Every fault acts on one actuator (numbered 1-4 as in the paper: right / left body flap,
right / left rudder) inside a time window ``start <= t < end``, through eq. (5):

.. math:: u_i = \\lambda_i u_{c,i} + f_i

where ``u`` and ``u_c`` are deviations from the trim deflection (eq. (8)). Several faults may
act at once; on one actuator their effectivenesses multiply and their offsets add. A
``Stuck`` value is a deviation from the trim deflection unless ``absolute=True``, in which case
it is the absolute surface position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Fault", "Stuck", "PLOE", "Bias", "Drift", "HardOver", "Oscillatory",
    "ActuatorLimits", "parse_fault", "fault_arrays", "FAULT_KINDS", "N_ACTUATORS",
]

N_ACTUATORS = 4
KIND_STUCK, KIND_PLOE, KIND_BIAS, KIND_DRIFT, KIND_HARDOVER, KIND_OSCILLATORY = range(6)


@dataclass(frozen=True)
class Fault:
    """Base class: an actuator and a time window ``[start, end)`` in s."""

    actuator: int
    start: float = 0.0
    end: float = math.inf

    kind = "fault"
    code = -1

    def __post_init__(self):
        if isinstance(self.actuator, bool) or not isinstance(self.actuator, (int, np.integer)):
            raise ValueError(f"actuator must be an integer 1..{N_ACTUATORS}, got {self.actuator!r}")
        if not 1 <= self.actuator <= N_ACTUATORS:
            raise ValueError(
                f"actuator {self.actuator} is out of range; actuators are numbered "
                f"1..{N_ACTUATORS} (right/left body flap, right/left rudder)"
            )
        start, end = float(self.start), float(self.end)
        if not math.isfinite(start) or start < 0:
            raise ValueError(f"fault start must be a finite time >= 0 s, got {self.start}")
        if math.isnan(end) or end <= start:
            raise ValueError(
                f"fault window [{start}, {end}) is empty; end must be greater than start"
            )

    def active(self, t: float) -> bool:
        return self.start <= t < self.end

    def parameters(self) -> tuple[float, float]:
        """The two numbers the simulation kernel reads (kind-specific)."""
        raise NotImplementedError

    def apply(self, lam: float, f: float, t: float, trim_deflection: float,
              position_limit: float) -> tuple[float, float]:
        """Update ``(lambda_i, f_i)`` of eq. (5) at time ``t`` inside the window.

        Faults on one actuator are applied in the scenario's order: stuck and hard-over set
        ``lambda_i = 0`` and the offset, PLOE multiplies ``lambda_i``, the others add to ``f_i``.
        """
        raise NotImplementedError


@dataclass(frozen=True)
class Stuck(Fault):
    """Stuck actuator, eq. (6): ``lambda_i = 0``, ``f_i = value``.

    ``value`` [rad] is the deviation from the trim deflection, or the absolute surface
    position when ``absolute=True``.
    """

    value: float = 0.0
    absolute: bool = False
    kind = "stuck"
    code = KIND_STUCK

    def __post_init__(self):
        super().__post_init__()
        _finite("stuck value", self.value)

    def parameters(self):
        return float(self.value), 1.0 if self.absolute else 0.0

    def apply(self, lam, f, t, trim_deflection, position_limit):
        return 0.0, self.value - (trim_deflection if self.absolute else 0.0)


@dataclass(frozen=True)
class PLOE(Fault):
    """Partial loss of effectiveness, eq. (7): ``lambda_i = effectiveness``, ``f_i = 0``.

    ``effectiveness`` is the remaining fraction in [0, 1]: 0.2 is the paper's "80 % PLOE".
    """

    effectiveness: float = 1.0
    kind = "ploe"
    code = KIND_PLOE

    def __post_init__(self):
        super().__post_init__()
        _finite("effectiveness", self.effectiveness)
        if not 0.0 <= self.effectiveness <= 1.0:
            raise ValueError(
                f"PLOE effectiveness lambda must lie in [0, 1] (remaining fraction), got "
                f"{self.effectiveness}; 0.2 means an 80 % loss"
            )

    def parameters(self):
        return float(self.effectiveness), 0.0

    def apply(self, lam, f, t, trim_deflection, position_limit):
        return lam * self.effectiveness, f


@dataclass(frozen=True)
class Bias(Fault):
    """Additive offset ``f_i = value`` [rad] on top of the command."""

    value: float = 0.0
    kind = "bias"
    code = KIND_BIAS

    def __post_init__(self):
        super().__post_init__()
        _finite("bias value", self.value)

    def parameters(self):
        return float(self.value), 0.0

    def apply(self, lam, f, t, trim_deflection, position_limit):
        return lam, f + self.value


@dataclass(frozen=True)
class Drift(Fault):
    """Ramp offset ``f_i = rate (t - start)`` [rad/s]."""

    rate: float = 0.0
    kind = "drift"
    code = KIND_DRIFT

    def __post_init__(self):
        super().__post_init__()
        _finite("drift rate", self.rate)

    def parameters(self):
        return float(self.rate), 0.0

    def apply(self, lam, f, t, trim_deflection, position_limit):
        return lam, f + self.rate * (t - self.start)


@dataclass(frozen=True)
class HardOver(Fault):
    """Surface driven to its position limit: stuck at ``direction * limit`` (absolute)."""

    direction: int = 1
    kind = "hardover"
    code = KIND_HARDOVER

    def __post_init__(self):
        super().__post_init__()
        if self.direction not in (-1, 1):
            raise ValueError(f"hard-over direction must be +1 or -1, got {self.direction}")

    def parameters(self):
        return float(self.direction), 0.0

    def apply(self, lam, f, t, trim_deflection, position_limit):
        return 0.0, self.direction * position_limit - trim_deflection


@dataclass(frozen=True)
class Oscillatory(Fault):
    """Oscillating offset ``f_i = amplitude sin(2 pi frequency (t - start))``."""

    amplitude: float = 0.0
    frequency: float = 1.0
    kind = "oscillatory"
    code = KIND_OSCILLATORY

    def __post_init__(self):
        super().__post_init__()
        _finite("amplitude", self.amplitude)
        _finite("frequency", self.frequency)
        if self.frequency <= 0:
            raise ValueError(f"oscillation frequency must be positive (Hz), got {self.frequency}")

    def parameters(self):
        return float(self.amplitude), float(self.frequency)

    def apply(self, lam, f, t, trim_deflection, position_limit):
        return lam, f + self.amplitude * math.sin(2 * math.pi * self.frequency * (t - self.start))


FAULT_KINDS: dict[str, type[Fault]] = {
    cls.kind: cls for cls in (Stuck, PLOE, Bias, Drift, HardOver, Oscillatory)
}
_VALUE_FIELD = {
    "stuck": "value", "ploe": "effectiveness", "bias": "value", "drift": "rate",
    "hardover": "direction", "oscillatory": "amplitude",
}


@dataclass(frozen=True)
class ActuatorLimits:
    """Position and rate limits of the surfaces.

    With ``time_constant > 0`` each surface is a first-order actuator
    ``d(delta)/dt = clip((u_c - delta) / time_constant, -rate, rate)`` whose output then passes
    through eq. (5); with ``time_constant = 0`` the surface follows the command at once and
    only the position limit applies. ``position`` is the absolute deflection limit [rad].
    """

    position: float = math.radians(20.0)
    rate: float = math.radians(200.0)
    time_constant: float = 0.0

    def __post_init__(self):
        for name in ("position", "rate"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"actuator {name} limit must be positive, got {value}")
        if not (math.isfinite(self.time_constant) and self.time_constant >= 0):
            raise ValueError(f"actuator time_constant must be >= 0 s, got {self.time_constant}")


def _finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def parse_fault(spec: str, input_names: tuple[str, ...] | None = None) -> Fault:
    """Parse ``KIND:ACTUATOR:VALUE:START:END`` (e.g. ``stuck:3:0.006:5:10``, ``ploe:2:0.2:5:inf``).

    ``ACTUATOR`` is the 1-based input number, or with ``input_names`` (the plant's) an input's
    name (``stuck:elevator:0.035:10:inf``). ``VALUE`` is the stuck deviation [rad] for
    ``stuck``, the remaining effectiveness lambda for ``ploe``, the offset for ``bias``, the
    rate [rad/s] for ``drift``, the direction (+1/-1) for ``hardover`` and the amplitude for
    ``oscillatory`` (1 Hz; append ``:FREQ`` to change it).
    """
    parts = spec.split(":")
    if len(parts) not in (5, 6):
        raise ValueError(
            f"fault spec {spec!r} must be KIND:ACTUATOR:VALUE:START:END, e.g. stuck:3:0.006:5:10"
        )
    kind = parts[0].lower()
    if kind not in FAULT_KINDS:
        raise ValueError(f"unknown fault kind {parts[0]!r} in {spec!r}; kinds: {sorted(FAULT_KINDS)}")
    if input_names is not None and parts[1] in input_names:
        parts[1] = str(input_names.index(parts[1]) + 1)
    elif input_names is not None and not parts[1].strip().lstrip("+-").isdigit():
        raise ValueError(f"fault spec {spec!r}: the plant has no input {parts[1]!r}; its inputs "
                         f"are {', '.join(input_names)} (or their numbers 1-{len(input_names)})")
    try:
        actuator = int(parts[1])
        value = float(parts[2])
        start, end = float(parts[3]), float(parts[4])
        extra = float(parts[5]) if len(parts) == 6 else None
    except ValueError:
        raise ValueError(f"fault spec {spec!r}: actuator must be an integer and VALUE, START, "
                         f"END numbers (END may be inf)") from None
    if kind == "hardover" and value not in (1.0, -1.0):
        raise ValueError(f"fault spec {spec!r}: a hard-over's VALUE is its direction, +1 or -1 "
                         f"(the position limit it drives to), got {parts[2]!r}")
    fields = {_VALUE_FIELD[kind]: int(value) if kind == "hardover" else value}
    if extra is not None:
        if kind != "oscillatory":
            raise ValueError(f"fault spec {spec!r}: only oscillatory takes a sixth field (Hz)")
        fields["frequency"] = extra
    return FAULT_KINDS[kind](actuator=actuator, start=start, end=end, **fields)


def fault_arrays(faults) -> dict[str, np.ndarray]:
    """Pack faults into the flat arrays read by the simulation kernel."""
    faults = list(faults)
    return {
        "kind": np.array([f.code for f in faults], dtype=np.int64),
        "actuator": np.array([f.actuator - 1 for f in faults], dtype=np.int64),
        "start": np.array([f.start for f in faults], dtype=float),
        "end": np.array([f.end for f in faults], dtype=float),
        "p1": np.array([f.parameters()[0] for f in faults], dtype=float),
        "p2": np.array([f.parameters()[1] for f in faults], dtype=float),
    }
