"""Thresholds and decision logic: fixed, calibrated, adaptive; persistence and latching."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Threshold", "Alarm", "decide", "calibrate_threshold", "calibrated_level",
           "command_activity"]


def command_activity(t: np.ndarray, u_c: np.ndarray, window: float) -> np.ndarray:
    """Moving RMS of ``||u_c||`` [rad]: how hard the actuators are being asked to work."""
    from .residuals import moving_rms

    return moving_rms(t, np.linalg.norm(u_c, axis=1), window)


@dataclass(frozen=True)
class Threshold:
    """``J_th(t) = level * (1 + activity(t) / reference)``; ``reference = inf`` is fixed.
    ``scale`` holds the fault-free spread of each residual channel that the ``whitened``
    evaluation divides by, calibrated with the level.

    The adaptive form scales the threshold with the commanded input, so that a PLOE fault,
    whose signature is proportional to ``u_c``, is judged against what the actuator was asked
    to do, and manoeuvres do not raise false alarms.
    """

    level: float
    reference: float = np.inf
    scale: tuple[float, ...] | None = None  # channel scales of the ``whitened`` evaluation
    # the command-correlation test of a fixed threshold (smofdi.detection.correlation):
    # the fault-free gain Theta0 (rows) and each actuator's level
    command_gain: tuple[tuple[float, ...], ...] | None = None
    command_levels: tuple[float, ...] | None = None

    def __post_init__(self):
        if self.scale is not None:
            object.__setattr__(self, "scale", tuple(float(v) for v in self.scale))
        if (self.command_gain is None) != (self.command_levels is None):
            raise ValueError("the command-correlation test needs both its gain and its "
                             "levels (command_gain, command_levels), or neither")
        if self.command_gain is not None:
            object.__setattr__(self, "command_gain",
                               tuple(tuple(float(v) for v in row) for row in self.command_gain))
            object.__setattr__(self, "command_levels",
                               tuple(float(v) for v in self.command_levels))

    def to_dict(self) -> dict:
        out = {"level": self.level, "reference": self.reference,
               "scale": list(self.scale) if self.scale is not None else None}
        if self.command_gain is not None:
            out.update(command_gain=[list(row) for row in self.command_gain],
                       command_levels=list(self.command_levels))
        return out

    @property
    def adaptive(self) -> bool:
        return np.isfinite(self.reference)

    def values(self, activity: np.ndarray) -> np.ndarray:
        if not self.adaptive:
            return np.full(np.shape(activity), self.level)
        return self.level * (1.0 + np.asarray(activity) / self.reference)


@dataclass(frozen=True)
class Alarm:
    """A raised alarm: when, on which residual, with what value against the threshold.

    ``time`` is the decision time (after the persistence); ``onset`` the first sample of the
    crossing that raised it.
    """

    time: float
    onset: float
    residual: str
    value: float
    threshold: float


def decide(t: np.ndarray, evaluated: np.ndarray, threshold: np.ndarray, *, residual: str,
           arming_time: float = 0.0, persistence: float = 0.0, latch: bool = True
           ) -> list[Alarm]:
    """Alarms where ``evaluated > threshold`` holds for at least ``persistence`` seconds,
    ignoring ``t < arming_time`` (the observer's start-up transient).

    With ``latch`` only the first alarm is returned; otherwise one alarm per crossing.
    """
    above = (evaluated > threshold) & (t >= arming_time)
    if not np.any(above):
        return []
    # runs of consecutive samples above the threshold: [starts[i], ends[i])
    edges = np.diff(np.concatenate(([0], above.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    alarms = []
    for a, b in zip(starts, ends, strict=True):
        # the first sample of the run at which it has lasted the persistence
        k = a + int(np.searchsorted(t[a:b] - t[a], persistence - 1e-12, side="left"))
        if k < b:
            alarms.append(Alarm(float(t[k]), float(t[a]), residual, float(evaluated[k]),
                                float(threshold[k])))
            if latch:
                break
    return alarms


def calibrate_threshold(peaks: np.ndarray, false_alarm_rate: float, margin: float = 1.2,
                        reference: float = np.inf, scale=None) -> Threshold:
    """Threshold from the peak (normalised) residual of fault-free runs.

    ``peaks`` holds, for each fault-free run, ``max_t r(t) / (1 + activity(t)/reference)``
    after the arming time. The level is the ``1 - false_alarm_rate`` quantile of the peaks
    times ``margin``; with ``false_alarm_rate`` below ``1 / len(peaks)`` it is the largest
    peak times ``margin``.
    """
    return Threshold(level=calibrated_level(peaks, false_alarm_rate, margin),
                     reference=reference, scale=scale)


def calibrated_level(peaks, false_alarm_rate: float, margin: float) -> float:
    """The ``1 - false_alarm_rate`` quantile of the fault-free ``peaks`` times ``margin``
    (the largest peak times ``margin`` when the rate is below ``1 / len(peaks)``)."""
    peaks = np.asarray(peaks, float)
    if peaks.size == 0 or not np.all(np.isfinite(peaks)):
        raise ValueError("calibration needs finite peak residuals from at least one run")
    if not 0.0 <= false_alarm_rate < 1.0:
        raise ValueError(f"false_alarm_rate must lie in [0, 1), got {false_alarm_rate}")
    return float(np.quantile(peaks, 1.0 - false_alarm_rate, method="higher") * margin)
