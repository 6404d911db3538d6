"""A flight condition prescribed in time: Mach(t) and altitude(t) as piecewise-linear
breakpoints (a scenario's trajectory).

The attitude model of eqs. (1)-(3) takes the flight condition as a parameter; along a
trajectory the speed ``V = Ma a(H)``, the density, the dynamic pressure ``q = rho V^2 / 2``,
the gravity of eq. (2) and the Mach number of the coefficients of eq. (3) follow the
breakpoints. The speed and altitude dynamics themselves (thrust, drag, the path angle) are
not modelled: the trajectory is flown, not integrated (see ``docs/model.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..atmosphere import atmosphere as evaluate_atmosphere

__all__ = ["Trajectory", "parse_trajectory"]


@dataclass(frozen=True)
class Trajectory:
    """Breakpoints ``(time [s], Mach, altitude [m])``, linear between them and held before
    the first and after the last. One breakpoint is a fixed flight condition.

    Times must increase strictly; Mach numbers must be positive and altitudes finite (the
    coefficient set's Mach range and the atmosphere's altitude range are checked by
    :meth:`check`, which needs the model)."""

    time: tuple[float, ...]
    mach: tuple[float, ...]
    altitude: tuple[float, ...]

    def __post_init__(self):
        try:
            columns = [tuple(float(v) for v in getattr(self, name))
                       for name in ("time", "mach", "altitude")]
        except (TypeError, ValueError):
            raise ValueError("a trajectory's time, mach and altitude must be sequences of "
                             "numbers") from None
        if len({len(c) for c in columns}) != 1 or not columns[0]:
            raise ValueError("a trajectory needs at least one breakpoint and as many times as "
                             "Mach numbers and altitudes")
        for k, (t, mach, altitude) in enumerate(zip(*columns, strict=True)):
            where = f"trajectory breakpoint {k + 1} ({t:g} s, Mach {mach:g}, {altitude:g} m)"
            if not all(math.isfinite(v) for v in (t, mach, altitude)):
                raise ValueError(f"{where}: time, Mach and altitude must be finite")
            if t < 0:
                raise ValueError(f"{where}: time must be >= 0 s")
            if mach <= 0:
                raise ValueError(f"{where}: Mach must be positive")
            if k and t <= columns[0][k - 1]:
                raise ValueError(f"{where}: times must increase strictly (the previous "
                                 f"breakpoint is at {columns[0][k - 1]:g} s)")
        for name, values in zip(("time", "mach", "altitude"), columns, strict=True):
            object.__setattr__(self, name, values)

    @classmethod
    def point(cls, mach: float, altitude: float) -> Trajectory:
        """A fixed flight condition."""
        return cls((0.0,), (float(mach),), (float(altitude),))

    @classmethod
    def from_rows(cls, rows) -> Trajectory:
        """From rows ``[time, mach, altitude]`` (a campaign file's ``points``)."""
        try:
            rows = [tuple(float(v) for v in row) for row in rows]
        except (TypeError, ValueError):
            raise ValueError("trajectory points must be rows [time, mach, altitude] of "
                             "numbers") from None
        bad = [k + 1 for k, row in enumerate(rows) if len(row) != 3]
        if bad:
            raise ValueError(f"trajectory point(s) {bad} must have 3 entries: time s, Mach, "
                             f"altitude m")
        if not rows:
            raise ValueError("a trajectory needs at least one point [time, mach, altitude]")
        time, mach, altitude = zip(*rows, strict=True)
        return cls(time, mach, altitude)

    @property
    def constant(self) -> bool:
        """Whether the flight condition never changes."""
        return len(set(self.mach)) == 1 and len(set(self.altitude)) == 1

    def at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Mach and altitude [m] at the times ``t`` (arrays of ``t``'s shape)."""
        t = np.asarray(t, float)
        return (np.interp(t, self.time, self.mach), np.interp(t, self.time, self.altitude))

    def shifted(self, mach: float = 0.0, altitude: float = 0.0) -> Trajectory:
        """The same trajectory offset by ``mach`` and ``altitude`` [m] (a dispersion)."""
        return Trajectory(self.time, tuple(m + mach for m in self.mach),
                          tuple(h + altitude for h in self.altitude))

    def check(self, aero, atmosphere: str = "ussa76") -> None:
        """Raise ``ValueError`` naming the first breakpoint whose Mach number is outside the
        coefficient set ``aero``'s valid range or whose altitude is outside the atmosphere
        model's range. Linear pieces between valid breakpoints stay valid (both ranges are
        intervals)."""
        low, high = aero.valid_range["mach"]
        for k, (t, mach, altitude) in enumerate(zip(self.time, self.mach, self.altitude,
                                                    strict=True)):
            where = f"trajectory breakpoint {k + 1} ({t:g} s, Mach {mach:g}, {altitude:g} m)"
            if not low <= mach <= high:
                raise ValueError(f"{where}: Mach is outside the valid range [{low:g}, "
                                 f"{high:g}] of coefficient set {aero.name!r}")
            try:
                evaluate_atmosphere(atmosphere, altitude)
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None

    def spec(self) -> str:
        """The ``T:MACH:ALT,...`` form of :func:`parse_trajectory`."""
        return ",".join(f"{t:g}:{m:g}:{h:g}" for t, m, h in
                        zip(self.time, self.mach, self.altitude, strict=True))

    def to_dict(self) -> dict:
        return {"points": [[t, m, h] for t, m, h in
                           zip(self.time, self.mach, self.altitude, strict=True)]}


def parse_trajectory(text: str) -> Trajectory:
    """``"T:MACH:ALT,T:MACH:ALT,..."`` (time s, Mach, altitude m) as a :class:`Trajectory`;
    a single ``MACH:ALT`` or ``T:MACH:ALT`` is a fixed condition (with several breakpoints
    each needs its time)."""
    rows = []
    parts = str(text).replace(" ", "").split(",")
    for k, part in enumerate(parts):
        fields = part.split(":")
        if len(fields) == 2 and len(parts) == 1:  # MACH:ALT, a fixed condition
            fields = ["0", *fields]
        if len(fields) != 3:
            raise ValueError(f"trajectory breakpoint {k + 1} {part!r}: write TIME:MACH:ALTITUDE "
                             f"(s, -, m), e.g. 0:14:33528,20:16:33528")
        try:
            rows.append([float(v) for v in fields])
        except ValueError:
            raise ValueError(f"trajectory breakpoint {k + 1} {part!r}: TIME, MACH and ALTITUDE "
                             f"must be numbers") from None
    return Trajectory.from_rows(rows)
