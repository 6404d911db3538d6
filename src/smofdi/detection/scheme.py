"""A complete fault detection, isolation and estimation scheme around the SMO.

* **Detection**: the detector observer's injection residual (:func:`injection_residual`),
  evaluated by a moving RMS, against a threshold calibrated on fault-free runs (fixed or
  adaptive to the command), with persistence and latching; with a fixed threshold, also the
  command-correlation test of a PLOE (:mod:`smofdi.detection.correlation`).
* **Isolation**: a bank of observers, one per actuator (:mod:`smofdi.detection.isolation`).
* **Estimation**: least squares of the isolated observer's reconstruction against the
  command (:mod:`smofdi.detection.estimation`).
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..design.baselines import kalman, luenberger, unknown_input_observer
from ..design.smo import SMODesign, design_smo, feasible_choices, parse_unknown_input
from ..errors import LMIError
from ..faults import ActuatorLimits
from .correlation import command_gain, command_signals, correlation_statistic
from .decision import (
    Alarm,
    Threshold,
    calibrate_threshold,
    calibrated_level,
    command_activity,
    decide,
)
from .estimation import (
    EVIDENCE,
    LOOKBACK,
    WHOLE_WINDOW_KINDS,
    FaultEstimate,
    classify_fault,
    fault_parameters,
    ploe_extent,
)
from .isolation import Isolation, isolate
from .metrics import RunMetrics, run_metrics
from .residuals import (
    evaluate,
    injection_vector,
    moving_mean,
    range_max,
    unmatched_injection,
    whitened,
)

__all__ = ["DetectorSettings", "Diagnosis", "FDIScheme", "ResidualDetector", "build_scheme",
           "build_detectors", "for_sensors", "DETECTOR_BOUNDS", "LAYER_GAIN", "fault_bound"]

#: Bounds of eq. (24) for the HSV observers besides ``tau``, which follows from the actuator
#: limits (:func:`fault_bound`): the uncertainty (the paper's 0.01 sin t), the sliding error
#: after the transient and the reaching margin.
DETECTOR_BOUNDS = {"kappa": 0.01, "Theta": 0.01, "rho0": 0.01}
#: The surfaces' travel when none is given: the winged-cone's 20 deg.
DEFAULT_POSITION_LIMIT = ActuatorLimits().position
#: The injection's gain inside the boundary layer of the continuous-time observers,
#: ``rho / sigma`` [1/s]; at a frame rate the frame sets it (:mod:`smofdi.observers.discrete`).
LAYER_GAIN = 500.0


def fault_bound(unknown_input, position_limit: float, kappa: float) -> float:
    """``tau >= ||g||`` of eq. (24) from the actuator limits: with the observers driven by the
    command after the limits, ``u_l``, the unknown input of a faulty surface is
    ``g_i = f_i - u_l,i`` (stuck, bias) or ``(lambda - 1) u_l,i`` (PLOE), both positions
    inside the travel ``[-limit, limit]``, so ``|g_i| <= 2 limit``; the uncertainty adds
    ``kappa`` when it is an unknown input too."""
    q = len(unknown_input.actuators)
    return float(np.sqrt(q * (2.0 * position_limit) ** 2
                         + (kappa ** 2 if unknown_input.uncertainty else 0.0)))


@dataclass(frozen=True)
class DetectorSettings:
    """Decision settings (times in s).

    evaluation, window : residual evaluation (``rms`` over 0.05 s; with noisy sensors
        ``whitened`` over 0.4 s, see :func:`for_sensors`)
    arming_time : alarms are ignored before it (observer start-up transient)
    persistence : the threshold must be exceeded this long
    latch : keep the first alarm only
    isolation_window : after the alarm
    estimation_window : the first look after the alarm (it also ends where the fault
        does, see :func:`fault_window_end`). 1 s: after a stuck surface the linear model's
        reconstruction error grows as the loop winds the surface's command up and the
        vehicle leaves trim (docs/model.md). A PLOE is estimated over the whole fault
        window (:data:`smofdi.detection.estimation.WHOLE_WINDOW_KINDS`,
        :func:`window_estimate`); ``inf`` takes the whole fault window for every kind
    activity_window : RMS window of the command for the adaptive threshold
    second_arming : a second fault is looked for from this long after the first alarm
        (the loop's reaction to the first fault)
    clear_time : the fault window ends where the residual has stayed below the threshold
        this long (the fault has gone; the record's end otherwise)
    sliding_lost : the injection is saturated, so the sliding motion lost and the
        reconstruction not valid, where ``||nu|| >= sliding_lost * rho``
    correlation_window : the trailing window of the command-correlation test that a fixed
        threshold adds (:mod:`smofdi.detection.correlation`); it arms this long after
        ``arming_time``. 2 s: a PLOE shows only while its command moves, and a 1 s window
        caught an aircraft's 50 % PLOE up to 5 s late under the doublets
    """

    evaluation: str = "rms"
    window: float = 0.05
    arming_time: float = 2.0
    persistence: float = 0.01
    latch: bool = True
    isolation_window: float = 0.5
    estimation_window: float = 1.0
    activity_window: float = 0.5
    sliding_lost: float = 0.9
    clear_time: float = 1.0
    second_arming: float = 1.5
    correlation_window: float = 2.0


@dataclass(frozen=True)
class SecondFault:
    """A second fault found after the first: its alarm (on the first actuator's bank
    observer, whose unknown input no longer explains the injection), the pair observer that
    isolated it, and its estimate."""

    alarm: Alarm
    actuator: int
    isolation: Isolation
    estimate: FaultEstimate | None
    sliding_lost_fraction: float | None

    def to_dict(self) -> dict:
        return {"alarm": vars(self.alarm), "actuator": self.actuator,
                "isolation": self.isolation.to_dict(),
                "estimate": self.estimate.to_dict() if self.estimate else None,
                "sliding_lost_fraction": self.sliding_lost_fraction}


@dataclass(frozen=True)
class Diagnosis:
    """What the scheme concluded about one run.

    t, residual, threshold : (T,) evaluated residual and threshold
    alarms : list of Alarm (one when latching)
    isolation : Isolation or None
    estimate : FaultEstimate or None
    without_observer : actuators the isolation bank has no observer for (never isolated)
    sliding_lost_fraction : of the estimation window, the part in which the isolated
        observer's injection was saturated (those samples are left out of the estimate)
    trim_deflection, position_limit : the trim deflections and the travel [rad], to give
        stuck values as absolute positions and to score absolute stuck and hard-over faults
    second : a second fault on another actuator after the first (a scheme with pair
        observers, ``build_scheme(..., multiple_faults=True)``), or ``None``
    """

    t: np.ndarray
    residual: np.ndarray
    threshold: np.ndarray
    alarms: list[Alarm]
    isolation: Isolation | None
    estimate: FaultEstimate | None
    without_observer: tuple[int, ...] = ()
    sliding_lost_fraction: float | None = None
    trim_deflection: np.ndarray | None = None
    position_limit: float = DEFAULT_POSITION_LIMIT
    second: SecondFault | None = None

    @property
    def isolated_actuators(self) -> tuple[int, ...]:
        """The isolated actuators in onset order (two with a second fault)."""
        first = () if self.isolation is None or self.isolation.actuator is None else \
            (self.isolation.actuator,)
        return first + ((self.second.actuator,) if self.second is not None else ())

    @property
    def estimates(self) -> dict[int, FaultEstimate]:
        """One estimate per isolated actuator."""
        out = {}
        if self.estimate is not None and self.isolation is not None:
            out[self.isolation.actuator] = self.estimate
        if self.second is not None and self.second.estimate is not None:
            out[self.second.actuator] = self.second.estimate
        return out

    @property
    def detected(self) -> bool:
        return bool(self.alarms)

    def _estimate_dict(self, actuator, estimate) -> dict:
        if estimate is None:
            return {}
        payload = estimate.to_dict()
        stuck = payload["stuck_value"]
        payload["stuck_position"] = None  # absolute [rad]
        if stuck is not None and self.trim_deflection is not None:
            payload["stuck_position"] = stuck + float(self.trim_deflection[actuator - 1])
        return payload

    @property
    def detection_time(self) -> float | None:
        return self.alarms[0].time if self.alarms else None

    def metrics(self, faults) -> RunMetrics:
        iso = self.isolation
        candidates = self.isolated_actuators if self.second is not None else \
            (iso.candidates if iso else ())
        return run_metrics(faults, self.detection_time, iso.actuator if iso else None,
                           candidates, self.estimate, self.trim_deflection, self.position_limit,
                           estimates=self.estimates if self.second is not None else None)

    def to_dict(self, faults=()) -> dict:
        m = self.metrics(faults)
        return {
            "detected": self.detected,
            "detection_time": self.detection_time,
            "isolated_actuator": self.isolation.actuator if self.isolation else None,
            "isolation": self.isolation.to_dict() if self.isolation else None,
            "fault_kind": self.estimate.kind if self.estimate else None,
            "estimate": self._estimate_dict(self.isolation.actuator if self.isolation else None,
                                            self.estimate),
            "false_alarm": m.false_alarm,
            "alarm": vars(self.alarms[0]) if self.alarms else None,
            "actuators_without_observer": list(self.without_observer),
            "sliding_lost_fraction": self.sliding_lost_fraction,
            "isolated_actuators": list(self.isolated_actuators),
            "estimates": {str(i): self._estimate_dict(i, e) for i, e in self.estimates.items()},
            "second_fault": self.second.to_dict() if self.second is not None else None,
        }


def sliding_held(design: SMODesign, observer, settings: DetectorSettings) -> np.ndarray:
    """(T,) true where ``observer`` (of ``design``) keeps its injection below
    ``settings.sliding_lost * rho`` (the reconstruction of eq. (9) holds there)."""
    return np.linalg.norm(observer.nu, axis=1) < settings.sliding_lost * design.rho


def window_estimate(design: SMODesign, observer, result, actuator: int, column: int,
                    start: float, end: float, settings: DetectorSettings,
                    whole: float | None = None, limit: float | None = None
                    ) -> tuple[FaultEstimate, float]:
    """The estimate of ``actuator`` (column ``column`` of ``design``'s unknown input) over
    ``[start, end]``, without the samples in which the sliding was lost, and the fraction
    of the window they make. The kind comes from the steady-state reconstruction (smooth),
    its parameters from the interval-exact one (:meth:`SMODesign.equivalent_input` with the
    times, which does not lag a ramp), both over the window only.

    ``whole`` (> ``end``), the fault window's end, and ``limit`` (default ``whole``), the
    latest it may be (the record's end or a second fault's onset): the estimate over
    ``[start, whole']`` replaces this first look's where it finds a kind of
    :data:`~smofdi.detection.estimation.WHOLE_WINDOW_KINDS` (a PLOE), unless the first look
    finds it too and leaves :data:`~smofdi.detection.estimation.EVIDENCE` times less
    residual.

    * A PLOE's effectiveness shows only as the command sweeps (the sines manoeuvre's
      slowest component takes 4.3 s): over the first second alone a rudder's
      ``lambda_hat`` was off by up to 0.25 and its PLOE called stuck or unknown. The
      surface still follows its command, so the vehicle oscillates about trim and the
      linear model's error averages out over the window.
    * Without a manoeuvre a flap's PLOE shows in the first second's transient, and the
      later samples near trim add only model error (median error of lambda 0.002 over the
      first look, 0.010 over the whole window, in the ``paper`` campaign): the exception.
    * After a stuck, biased or drifting surface the loop settles elsewhere (it winds the
      command up or offsets it, and the healthy surfaces take over), and the linear model's
      error grows as it does: over the whole window 61 % of the stuck faults of 0.02 to
      0.1 rad came out drift or unknown, and a 0.1 rad rudder bias 13 % low instead of
      7 %. The first look decides.

    ``whole'`` is ``whole`` or, where later, the end of :func:`ploe_extent` over
    ``[start, limit]``. The fault window ends where the detector's residual has stayed
    below its threshold for ``clear_time``, and a PLOE's residual follows the command:
    under noise it left 46 of 169 detected PLOEs (the noisy ``sizes-ploe``) less than
    3 s of window, some 0.3 s, while the reconstruction still showed the PLOE to the
    end."""
    whole = whole if whole is not None and whole > end else end
    limit = max(whole, limit if limit is not None else whole)
    t = result.t
    held = sliding_held(design, observer, settings)
    inside = (t >= start) & (t <= limit)
    rows = np.flatnonzero(inside & held)
    rows = rows[rows < t.size - 1]  # the interval relation needs the next sample
    u_l = result.u_c[rows, actuator - 1]
    steady = design.equivalent_input(observer.nu[rows], observer.e_y[rows])[:, column]
    stop = whole
    if limit > end and rows.size:  # where a PLOE that may have ended stops explaining it
        stop = max(whole, float(t[rows[ploe_extent(steady, u_l) - 1]]))
    # the interval-exact reconstruction over the longer of the two windows; the first
    # look is its head
    used = rows[t[rows] <= max(end, stop)]
    exact = np.zeros(0)
    if used.size:
        span = slice(used[0], used[-1] + 2)
        exact = design.equivalent_input(observer.nu[span], observer.e_y[span],
                                        t[span])[used - used[0], column]
    track = result.u_op_track
    # the reconstruction LOOKBACK before the window (the drift's continuity): its mean over
    # the LOOKBACK / 2 that end there (centred 1.25 LOOKBACK before), where the sliding held
    back = np.flatnonzero(held & (t >= start - 1.5 * LOOKBACK) & (t <= start - LOOKBACK))
    before = (float(np.mean(design.equivalent_input(observer.nu[back], observer.e_y[back])
                            [:, column])) if back.size else None)

    def looked(until: float):
        """The window's kind up to ``until`` (:func:`classify_fault`), the interval-exact
        reconstruction of its samples and the fraction of it without sliding."""
        window = inside & (t <= until)
        lost = float(1.0 - np.count_nonzero(window & held) / max(np.count_nonzero(window), 1))
        n = int(np.searchsorted(t[rows], until, side="right"))
        if n == 0:
            return classify_fault(np.zeros(0), np.zeros(0)), None, lost
        motion = (None if track is None
                  else track[rows[:n], actuator - 1] - track[rows[0], actuator - 1])
        return (classify_fault(steady[:n], u_l[:n], t[rows[:n]], motion=motion, before=before),
                exact[:n], lost)

    def estimated(look) -> tuple[FaultEstimate, float]:
        classified, values, lost = look
        return fault_parameters(classified, values), lost

    first = estimated(looked(end))
    if limit == end:
        return first
    look = looked(stop)
    kind = look[0].kind
    if kind not in WHOLE_WINDOW_KINDS:  # only the kind of the longer look was needed
        return first
    longer = estimated(look)
    # the same kind over both: the first look only where its model fits EVIDENCE-fold
    # better (against the error model; under noise both leave the noise, and more samples
    # win)
    same = (first[0].kind == kind
            and EVIDENCE * first[0].residuals[kind] <= longer[0].residuals[kind])
    return first if same else longer


#: a second fault's alarm needs the first's observer's unmatched residual to step up this
#: many times over its level ``SECOND_LAG`` to twice that before (or two to four
#: evaluation windows, if longer): a stuck surface's step grows over a few tenths of a
#: second as the loop answers it, a model error over seconds
SECOND_JUMP = 3.0
SECOND_LAG = 0.5
#: a first fault has cleared where a healthy surface explains its reconstruction (by the
#: isolating pair) this many times better than the fault's own estimate does
CLEARED = 3.0


def fault_window_end(t, residual, threshold, start: float, clear_time: float) -> float:
    """The end of the fault window that starts with the alarm at ``start``: the first time
    from which the residual stays below the threshold for ``clear_time`` (the fault is
    gone), or the end of the record."""
    below = (residual < threshold) & (t >= start)
    k = np.flatnonzero(below)
    if k.size == 0:
        return float(t[-1])
    # runs of consecutive samples below the threshold
    breaks = np.flatnonzero(np.diff(k) > 1)
    firsts = np.concatenate([[k[0]], k[breaks + 1]])
    lasts = np.concatenate([k[breaks], [k[-1]]])
    for first, last in zip(firsts, lasts, strict=True):
        if t[last] - t[first] >= clear_time:
            return float(t[first])
    return float(t[-1])


#: the sliding motion's decay bound with ideal sensors: the paper's Fig. 2 claim
IDEAL_DECAY = 2.0
#: and with noisy ones: the gain that moves the sliding pole also carries the alpha noise
#: into the unmeasured states (gamma_v reaches the outputs only through beta)
NOISY_DECAY = 0.05


def _noisy(sensors) -> bool:
    return sensors is not None and sensors.noise_std is not None and any(sensors.noise_std)


def for_sensors(sensors) -> DetectorSettings:
    """The decision settings for ``sensors`` (a :class:`smofdi.simulation.Sensors` or
    ``None``): the paper's (``rms`` over 0.05 s) without noise; with noise the ``whitened``
    window mean over 0.4 s with a persistence of two frames.

    Inside the boundary layer the injection is ``nu = E2 g - a e2 + ... - de2/dt`` in
    effect, and ``e2`` carries the measurement noise ``v``: the window mean of ``nu`` holds
    ``E2 g`` plus ``(v(t - W) - v(t)) / W``, so its noise falls as ``1 / W`` (not as
    ``1 / sqrt(W)``), while a fault's step is fully seen after ``W``. 0.4 s halves the noise
    of a 0.2 s window and keeps a stuck surface's alarm within half a second."""
    if not _noisy(sensors):
        return DetectorSettings()
    return DetectorSettings(evaluation="whitened", window=0.4,
                            persistence=2.0 * sensors.period)


class _Thresholded:
    """Residual evaluation, calibration and alarms shared by every detector."""

    def residual_vector(self, result) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    def raw_residual(self, result) -> np.ndarray:
        return np.linalg.norm(self.residual_vector(result), axis=1)

    def evaluate(self, result, scale=None) -> tuple[np.ndarray, np.ndarray]:
        """``(evaluated residual, command activity)`` of a run, time first (``scale``: the
        channel scales of the ``whitened`` evaluation, default the threshold's)."""
        s = self.settings
        if s.evaluation == "whitened":
            if scale is None and self.threshold is not None:
                scale = self.threshold.scale
            residual = whitened(result.t, self.residual_vector(result), s.window, scale)
        else:
            residual = evaluate(result.t, self.raw_residual(result), s.evaluation, s.window)
        return residual, command_activity(result.t, result.u_c, s.activity_window)

    def _armed(self, result) -> np.ndarray:
        """The samples after the arming time; a run ending before it cannot calibrate."""
        armed = result.t >= self.settings.arming_time
        if not np.any(armed):
            raise ValueError(f"a calibration run must last longer than the arming time "
                             f"({self.settings.arming_time:g} s); it ends at "
                             f"{result.t_end:g} s")
        return armed

    def channel_spread(self, results) -> tuple[float, ...]:
        """Each channel's RMS of the window-mean residual over fault-free ``results`` after
        the arming time: the scale of the ``whitened`` evaluation."""
        s = self.settings
        means = [moving_mean(r.t, self.residual_vector(r), s.window)[self._armed(r)]
                 for r in results]
        spread = np.sqrt(np.mean(np.concatenate(means) ** 2, axis=0))
        floor = 1e-3 * max(float(np.max(spread)), 1e-300)  # a channel the design zeroes
        return tuple(float(v) for v in np.maximum(spread, floor))

    def alarms(self, result) -> tuple[np.ndarray, np.ndarray, list[Alarm]]:
        if self.threshold is None:
            raise ValueError("the detector has no threshold: call calibrate() first or give one")
        s = self.settings
        residual, activity = self.evaluate(result)
        threshold = self.threshold.values(activity)
        alarms = decide(result.t, residual, threshold, residual=self.residual_name,
                        arming_time=s.arming_time, persistence=s.persistence, latch=s.latch)
        return residual, threshold, alarms

    def peak(self, result, reference: float = np.inf, scale=None) -> float:
        """Largest normalised residual after the arming time (for calibration)."""
        armed = self._armed(result)
        residual, activity = self.evaluate(result, scale)
        return float(np.max(residual[armed] / (1.0 + activity[armed] / reference)))

    @staticmethod
    def _calibration_runs(results) -> list:
        """The completed runs of the fault-free ``results`` (an error names why there is
        none, or that a run has faults)."""
        results = list(results)
        completed = [r for r in results if r.status.value == "completed"]
        if not completed:
            why = next((f" (the first ended {r.status.value}: {r.message})" for r in results
                        if r.message), "")
            raise ValueError(f"calibration needs at least one completed fault-free run{why}")
        if any(r.scenario is not None and r.scenario.faults for r in completed):
            raise ValueError("calibration runs must be fault-free")
        return completed

    def calibrate(self, results, false_alarm_rate: float = 0.01, margin: float = 2.0,
                  adaptive: bool = True, reference: float = 0.01):
        """A copy with a threshold calibrated on fault-free ``results``.

        ``reference`` [rad] is the command RMS at which the adaptive threshold doubles
        (``inf``: a fixed threshold, as ``adaptive=False``).
        """
        results = self._calibration_runs(results)
        ref = reference if adaptive else np.inf
        scale = None
        if self.settings.evaluation == "whitened":
            scale = self.channel_spread(results)
        peaks = [self.peak(r, ref, scale) for r in results]
        return replace(self, threshold=calibrate_threshold(peaks, false_alarm_rate, margin, ref,
                                                           scale))


@dataclass(frozen=True)
class FDIScheme(_Thresholded):
    """Detector observer + isolation bank + settings (+ a calibrated threshold)."""

    detector: SMODesign
    bank: dict[int, SMODesign]
    settings: DetectorSettings = field(default_factory=DetectorSettings)
    threshold: Threshold | None = None
    # actuator (or pair of actuators) -> why it has no observer
    unavailable: dict = field(default_factory=dict)
    position_limit: float = DEFAULT_POSITION_LIMIT  # the surfaces' travel [rad]
    pairs: dict[tuple[int, int], SMODesign] = field(default_factory=dict)

    @property
    def residual_name(self) -> str:
        return f"{self.detector.name}.injection"

    def observers(self) -> list[SMODesign]:
        return ([self.detector] + [self.bank[i] for i in sorted(self.bank)]
                + [self.pairs[k] for k in sorted(self.pairs)])

    def residual_vector(self, result) -> np.ndarray:
        return injection_vector(result.observers[self.detector.name], self.detector)

    def calibrate(self, results, false_alarm_rate: float = 0.01, margin: float = 2.0,
                  adaptive: bool = True, reference: float = 0.01):
        """A copy with a threshold calibrated on fault-free ``results``; a fixed threshold
        (``adaptive=False`` or ``reference=inf``) also gets the command-correlation test
        (:mod:`smofdi.detection.correlation`), its gain and levels fitted on the same
        runs."""
        completed = self._calibration_runs(results)  # (results may be an iterator)
        calibrated = super().calibrate(completed, false_alarm_rate, margin, adaptive, reference)
        if calibrated.threshold.adaptive:
            return calibrated
        armed = [r.t >= self.settings.arming_time for r in completed]
        signals = [self._command_signals(r) for r in completed]
        gain = command_gain((g[a], u[a]) for (g, u), a in zip(signals, armed, strict=True))
        peaks = np.array([np.max(self._correlation(r, g, u, gain)[self._correlation_armed(r)],
                                 axis=0) for r, (g, u) in zip(completed, signals, strict=True)])
        levels = [calibrated_level(peaks[:, k], false_alarm_rate, margin)
                  for k in range(peaks.shape[1])]
        return replace(calibrated, threshold=replace(
            calibrated.threshold, command_gain=tuple(map(tuple, gain)),
            command_levels=tuple(levels)))

    def _command_signals(self, result):
        return command_signals(result.observers[self.detector.name], self.detector, result)

    def _correlation(self, result, g_hat, u, gain) -> np.ndarray:
        return correlation_statistic(result.t, g_hat, u, gain, self.settings.correlation_window)

    def _correlation_armed(self, result) -> np.ndarray:
        """The samples whose whole correlation window lies after the arming time."""
        armed = result.t >= self.settings.arming_time + self.settings.correlation_window
        if not np.any(armed):
            raise ValueError(
                f"a run must last longer than the arming time plus the correlation window "
                f"({self.settings.arming_time + self.settings.correlation_window:g} s) for "
                f"the command-correlation test; it ends at {result.t_end:g} s")
        return armed

    @property
    def correlation_name(self) -> str:
        """The residual name of the command-correlation test's alarms."""
        return f"{self.detector.name}.command_correlation"

    def correlation_ratio(self, result) -> np.ndarray | None:
        """Each actuator's command-correlation statistic over its level, (T, k) in the
        order of the detector's actuator columns; ``None`` without the test."""
        th = self.threshold
        if th is None or th.command_gain is None:
            return None
        g_hat, u = self._command_signals(result)
        return self._correlation(result, g_hat, u, np.array(th.command_gain)) / \
            np.array(th.command_levels)

    def correlation_alarms(self, result, ratio: np.ndarray | None = None) -> list[Alarm]:
        """Alarms of the command-correlation test (none without it): where an actuator's
        statistic exceeds its level."""
        ratio = self.correlation_ratio(result) if ratio is None else ratio
        if ratio is None:
            return []
        s = self.settings
        return decide(result.t, np.max(ratio, axis=1), np.ones(result.t.size),
                      residual=self.correlation_name,
                      arming_time=s.arming_time + s.correlation_window,
                      persistence=s.persistence, latch=s.latch)

    def correlation_isolation(self, result, start: float, ratio: np.ndarray | None = None,
                              ambiguity: float = 1.5) -> Isolation:
        """Isolation by the command-correlation test: the actuator whose statistic stands
        highest over its level (``ratio``, :meth:`correlation_ratio`, computed when not
        given), averaged over the isolation window from ``start``. The scores are the level
        over that mean (smaller is more likely, as the bank's residuals); the confidence
        ``1 - r_min / r_second`` and the candidates within ``ambiguity`` of the best, as
        :func:`~smofdi.detection.isolation.isolate`."""
        t = result.t
        ratio = self.correlation_ratio(result) if ratio is None else ratio
        inside = (t >= start) & (t <= start + self.settings.isolation_window)
        mean = np.mean(ratio[inside], axis=0)
        actuators = self.detector.unknown_input.actuators
        scores = {a: float(1.0 / max(v, 1e-300)) for a, v in zip(actuators, mean, strict=True)}
        ranked = sorted(scores, key=scores.get)
        best = ranked[0]
        confidence = 1.0 - scores[best] / scores[ranked[1]] if len(ranked) > 1 else 1.0
        candidates = tuple(sorted(a for a in ranked if scores[a] <= ambiguity * scores[best]))
        return Isolation(best, float(confidence), candidates, scores)

    def alarms(self, result, ratio: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, list[Alarm]]:
        """The detector's alarms, with the command-correlation test's (from ``ratio``,
        :meth:`correlation_ratio`, computed when not given) merged in time order (with
        ``latch``, only the earliest of the two)."""
        residual, threshold, alarms = super().alarms(result)
        extra = self.correlation_alarms(result, ratio)
        if extra:
            alarms = sorted(alarms + extra, key=lambda a: a.time)
            if self.settings.latch:
                alarms = alarms[:1]
        return residual, threshold, alarms

    def simulator_for(self, loop):
        """The simulator of ``loop`` (a :class:`smofdi.closed_loop.ClosedLoop`) carrying
        this scheme's observers."""
        return loop.simulator(observers=self.observers())

    def diagnose(self, result, steady_after: float | None = None,
                 isolation: Isolation | None = None) -> Diagnosis:
        """Detect, isolate and estimate from one simulation result. For a run reconfigured
        after its first fault: ``steady_after`` [s], from then on the loop no longer reacts
        to that fault (the reconfiguration's end of transition), which
        :meth:`second_fault` uses; ``isolation``, the first fault's isolation the
        reconfiguration acted on (the samples after it belong to another loop)."""
        ratio = self.correlation_ratio(result)  # the alarms' and the isolation's
        return self._diagnosis(result, *self.alarms(result, ratio), steady_after=steady_after,
                               known=isolation, ratio=ratio)

    def _diagnosis(self, result, residual, threshold, alarms,
                   steady_after: float | None = None,
                   known: Isolation | None = None,
                   ratio: np.ndarray | None = None) -> Diagnosis:
        """Isolate and estimate after the detector's ``alarms`` (``ratio``: the
        command-correlation test's, when the caller has it)."""
        s = self.settings
        t = result.t
        isolation = estimate = lost = second = None
        if alarms and self.bank:
            start = alarms[0].time
            results = {i: result.observers[d.name] for i, d in self.bank.items()}
            by_correlation = known is None and alarms[0].residual == self.correlation_name
            if known is not None:
                isolation = known
            else:
                isolation = isolate(t, results, self.bank, start, s.isolation_window,
                                    smoothing=self._smoothing)
                if by_correlation:
                    # a PLOE under a fixed threshold: the bank and the test that saw it
                    # each name an actuator; the more confident one is taken (a weak PLOE
                    # leaves the bank's residuals to the disturbance, ambiguous; a bias,
                    # which the loop answers on every surface, can leave the test's)
                    by_test = self.correlation_isolation(result, start, ratio)
                    if by_test.confidence > isolation.confidence:
                        isolation = by_test
            if isolation.actuator is not None:
                i = isolation.actuator
                whole = fault_window_end(t, residual, threshold, start, s.clear_time)
                second = self.second_fault(result, i, start, steady_after) \
                    if self.pairs else None
                limit = float(t[-1])
                if second is not None:
                    whole = min(whole, second.alarm.onset)
                    limit = second.alarm.onset
                if known is None and not by_correlation and \
                        len(isolation.candidates) > 1 and whole > start + s.isolation_window:
                    # ambiguous over the isolation window: a small PLOE's signal shows only
                    # as the command sweeps, so the whole fault window may settle it (the
                    # isolated actuator stays; only the candidates and confidence follow)
                    longer = isolate(t, results, self.bank, start, whole - start,
                                     smoothing=self._smoothing)
                    if longer.actuator == i:
                        isolation = longer
                estimate, lost = self.estimate(result, i, start,
                                               min(start + s.estimation_window, whole), whole,
                                               limit)
        return Diagnosis(t, residual, threshold, alarms, isolation, estimate,
                         self.without_observer, lost, result.u_trim, self.position_limit,
                         second)

    @property
    def _smoothing(self) -> float | None:
        """The isolation's averaging window: the detector's with noisy sensors."""
        return self.settings.window if self.settings.evaluation == "whitened" else None

    @property
    def without_observer(self) -> tuple[int, ...]:
        """The actuators the single bank has no observer for."""
        return tuple(sorted(k for k in self.unavailable if isinstance(k, int)))

    def _evaluated(self, t, vector) -> np.ndarray:
        """``vector`` (T, p) evaluated as the detector's residual is (same window, scales)."""
        s = self.settings
        if s.evaluation == "whitened":
            return whitened(t, vector, s.window, self.threshold.scale)
        return evaluate(t, np.linalg.norm(vector, axis=1), s.evaluation, s.window)

    def second_fault(self, result, first: int, start: float,
                     steady_after: float | None = None) -> SecondFault | None:
        """A second fault after the first on actuator ``first``.

        The first's bank observer explains a fault on its own column, so its unmatched
        injection ``(I - E2 W) nu`` (evaluated as the detector's residual) is small while
        only that actuator has failed. It also grows when the loop, reacting to the first
        fault, drives the states and the healthy surfaces far from trim, where the linear
        model no longer holds: the scheme's observers take the plant's known nonlinearity
        (``known_nonlinearity``, :mod:`smofdi.observers.form`), which leaves the growth of
        the unknown input's own surfaces and of the unmeasured states. So, from
        ``settings.second_arming`` after the first alarm (the loop's reaction), a second
        alarm needs the evaluated residual above the detector's threshold (adaptive with the
        commands of the other surfaces: the first's, which the loop winds up, acts neither
        on the vehicle nor in its observer) *and*
        :data:`SECOND_JUMP` times above its largest value over the preceding ``step`` to
        ``2 step`` (``step`` = :data:`SECOND_LAG` or two evaluation windows, if longer): a
        step, not the growth of a model error. (Two windows, 0.1 s, missed a stuck surface
        whose step the loop's answer builds up over a few tenths of a second.)

        From ``steady_after`` on (a reconfigured loop that holds the vehicle without the
        first surface, so the model error no longer moves), the level may stay high: there a
        second alarm needs only the *change* of the unmatched injection, the vector less its
        mean over ``lag`` to ``2 lag`` before, evaluated the same way, above the threshold.
        (Without reconfiguration that test finds the loop's continuing reaction: on the
        ``two-faults`` faults one at a time it reported a second fault in 29 of 200 runs, the
        step test in none.)

        The pair observer ``{first, j}`` whose injection has changed least outside its
        unknown inputs since before the alarm (each pair's injection less its mean over
        ``step`` to ``2 step`` before the alarm, or ``lag`` to ``2 lag`` with
        ``steady_after``: the part of the model error it had already taken up) over the
        isolation window isolates ``j`` (as :func:`smofdi.detection.isolation.isolate` does
        for the single bank), and its column ``j`` of ``g_hat`` gives the estimate (of the
        injection itself without ``steady_after``). Comparing the pairs' whole injections
        instead let each pair's share of the model error the first fault had left decide
        (after a stuck flap, mostly for the other flap). An alarm at which the first fault
        has cleared (:meth:`first_cleared`) is none."""
        s = self.settings
        t = result.t
        design = self.bank[first]
        observer = result.observers[design.name]
        unmatched = unmatched_injection(observer, design)
        others = np.delete(result.u_c, first - 1, axis=1)
        threshold = self.threshold.values(command_activity(t, others, s.activity_window))
        evaluated = self._evaluated(t, unmatched)
        pairs = {j: self.pairs[tuple(sorted((first, j)))] for j in self.bank
                 if j != first and tuple(sorted((first, j))) in self.pairs}
        if not pairs:
            return None
        lag = 2.0 * s.window
        step = max(lag, SECOND_LAG)  # the jump test's
        before = range_max(evaluated, np.searchsorted(t, t - 2.0 * step),
                           np.searchsorted(t, t - step))
        jump = evaluated > SECOND_JUMP * before
        stepped = np.where(jump & (t - 2.0 * step >= start), threshold, np.inf)
        k1 = np.searchsorted(t, t - lag)
        steady = np.zeros(t.size, dtype=bool) if steady_after is None \
            else t - 2.0 * lag >= max(steady_after, start)
        if np.any(steady):
            earlier = moving_mean(t, unmatched, lag)[np.clip(k1, 0, t.size - 1)]
            evaluated = np.where(steady, self._evaluated(t, unmatched - earlier), evaluated)
            stepped = np.where(steady, threshold, stepped)
        alarms = decide(t, evaluated, stepped, residual=f"{design.name}.unmatched",
                        arming_time=start + s.second_arming, persistence=s.persistence)
        if not alarms:
            return None
        alarm = alarms[0]
        raw = {j: result.observers[d.name] for j, d in pairs.items()}
        onset = min(int(np.searchsorted(t, alarm.onset)), t.size - 1)
        base = lag if steady[onset] else step
        window = (t >= alarm.onset - 2.0 * base) & (t < alarm.onset - base)
        changes = dict(raw)
        if np.any(window):  # what each pair had taken up before the alarm
            for j, pair in pairs.items():
                nu = raw[j].nu - raw[j].nu[window].mean(axis=0)
                changes[j] = replace(raw[j], nu=nu, fault_estimate=nu @ pair.W.T)
        isolation = isolate(t, changes, pairs, alarm.onset, s.isolation_window,
                            smoothing=self._smoothing)
        j = isolation.actuator
        if j is None:
            return None
        pair = pairs[j]
        if self.first_cleared(result, first, start, alarm.onset, pair, raw[j]):
            return None
        results = changes if steady[onset] else raw
        estimate, lost = window_estimate(pair, results[j], result, j,
                                         pair.unknown_input.actuators.index(j), alarm.time,
                                         alarm.time + s.estimation_window, s)
        return SecondFault(alarm, j, isolation, estimate, lost)

    def first_cleared(self, result, first: int, start: float, onset: float, pair,
                      observer) -> bool:
        """Whether the first fault, on actuator ``first`` from the alarm at ``start``, has
        cleared at ``onset`` rather than a second one begun: over the isolation window from
        ``onset`` the isolating ``pair`` observer's reconstruction of ``first``, ``g_hat``,
        is :data:`CLEARED` times closer (RMS) to a healthy surface's, ``0``, than to what the
        first fault's estimate over its first look predicts, ``(lambda - 1) u_l + offset +
        rate (t - start)``. A stuck surface that is released moves to the command the loop
        had wound up, and the plant's response to that deflection leaves the first's
        observer an unmatched injection (a step, as a second fault's): 64 of 163 single
        faults that end after 5 s got a second fault with the pair bank, 9 with this test.
        (The first's own observer cannot tell: a second fault outside its unknown input
        corrupts its reconstruction.)"""
        s = self.settings
        t = result.t
        rows = np.flatnonzero((t >= onset) & (t < onset + s.isolation_window))
        rows = rows[rows < t.size - 1]
        if rows.size < 3:
            return False
        estimate, _ = self.estimate(result, first, start, start + s.estimation_window)
        if not np.isfinite(estimate.offset):
            return False
        column = pair.unknown_input.actuators.index(first)
        g_hat = pair.equivalent_input(observer.nu[rows], observer.e_y[rows])[:, column]
        lam = estimate.lam if np.isfinite(estimate.lam) else 1.0
        predicted = ((lam - 1.0) * result.u_c[rows, first - 1] + estimate.offset
                     + estimate.rate * (t[rows] - start))
        return bool(CLEARED * np.sqrt(np.mean(g_hat ** 2))
                    < np.sqrt(np.mean((g_hat - predicted) ** 2)))

    def sliding_held(self, result, actuator: int) -> np.ndarray:
        """(T,) :func:`sliding_held` of the bank observer of ``actuator``."""
        design = self.bank[actuator]
        return sliding_held(design, result.observers[design.name], self.settings)

    def estimate(self, result, actuator: int, start: float, end: float,
                 whole: float | None = None, limit: float | None = None
                 ) -> tuple[FaultEstimate, float]:
        """The fault estimate of ``actuator`` over ``[start, end]`` (or ``[start, whole]``,
        see :func:`window_estimate`) from its bank observer and the fraction of the window
        without sliding."""
        design = self.bank[actuator]
        return window_estimate(design, result.observers[design.name], result, actuator, 0,
                               start, end, self.settings, whole, limit)


@dataclass(frozen=True)
class ResidualDetector(_Thresholded):
    """Detection from one observer's output error ``||e_y||`` (the baselines' residual);
    no isolation or estimation."""

    observer: object
    settings: DetectorSettings = field(default_factory=DetectorSettings)
    threshold: Threshold | None = None

    @property
    def residual_name(self) -> str:
        return f"{self.observer.name}.output_error"

    def observers(self) -> list:
        return [self.observer]

    def residual_vector(self, result) -> np.ndarray:
        return result.observers[self.observer.name].e_y

    def diagnose(self, result) -> Diagnosis:
        residual, threshold, alarms = self.alarms(result)
        return Diagnosis(result.t, residual, threshold, alarms, None, None)


def _choose_detector_input(A, B, C, D) -> str:
    """The largest feasible unknown-input choice with ``eta``, else the largest one."""
    first = None
    for option in feasible_choices(A, B, C, D):
        if "uncertainty" in option:
            return option
        first = first or option
    if first is None:
        raise ValueError("no unknown-input choice meets the observer conditions")
    return first


def build_scheme(linear, *, sigma: float | None = None, layer_gain: float | None = None,
                 bounds: dict | None = None,
                 settings: DetectorSettings | None = None, detector_input: str | None = None,
                 solver: str | None = None, decay_rate: float | str | None = "auto",
                 pole_radius: float = 20.0, sensors=None,
                 position_limit: float = DEFAULT_POSITION_LIMIT,
                 multiple_faults: bool = False,
                 known_nonlinearity: bool | None = None) -> FDIScheme:
    """The scheme for a linear design model (``A, B, C, D`` attributes).

    The detector takes the largest feasible unknown-input set that includes ``eta`` (the
    paper's all-actuator choice fails the conditions on the shipped models); the bank has one
    observer per actuator with ``actuators:i+uncertainty`` (or ``actuators:i``) where feasible.
    Each observer's ``tau`` of eq. (24) is :func:`fault_bound` of its unknown inputs and the
    surfaces' ``position_limit`` [rad] (give ``bounds={"tau": ...}`` to override), so that
    its injection holds the sliding motion for any fault the surfaces can make; its boundary
    layer is ``sigma = rho / layer_gain`` (default :data:`LAYER_GAIN`), or the ``sigma``
    given, in output units, for every observer (not both). A smaller ``layer_gain`` widens
    the layer and lengthens the continuous-time observers' integration step in proportion
    (:func:`~smofdi.observers.step_limit`): faster campaigns, later detections and a
    larger lag of the reconstruction (``benchmarks/layer_gain.py`` measures the trade).
    ``decay_rate`` bounds the sliding motion's decay from below (``None``: the rule of
    :func:`~smofdi.design.smo.design_smo`). ``"auto"``, the default: with ideal sensors
    :data:`IDEAL_DECAY` = 2 rad/s, which brings an initial error of 0.005 rad in the
    unmeasured beta and gamma_v below 1e-3 rad within 5 s (the paper's Fig. 2 claim;
    0.05 rad/s left gamma_v 2.4 deg off at 20 s); with noisy sensors :data:`NOISY_DECAY` =
    0.05 rad/s, because the gain that moves the pole also carries the alpha noise into
    gamma_v (2 rad/s: gamma_v estimate off by up to 146 deg under the noise of
    ``realistic``; 0.05 rad/s: 3.2 deg, and the same detection figures). gamma_v reaches the
    outputs only through beta, and the gain that moves its pole first swings its error: at
    0.5 rad/s to 0.9 rad, still 0.09 rad at 5 s. With both poles in ``|s| <= 3`` instead, the
    stuck faults on inputs 3 and 4 are seen later. ``pole_radius`` keeps the other sliding
    pole in the disk (20 rad/s). With
    ``sensors`` that run the observers by frames (:class:`smofdi.simulation.Sensors`), every
    SMO is designed for that frame rate (its boundary layer, see
    :mod:`smofdi.observers.discrete`) and the settings default to :func:`for_sensors`.
    With ``multiple_faults`` the bank also holds one observer per pair of actuators,
    ``actuators:i,j+uncertainty`` (or ``actuators:i,j``): three unknown inputs for four
    outputs meet the matching condition (``q <= p``), and the pairs' invariant zeros are
    checked like every design's (none are unstable on the shipped model); it finds a second
    fault on another actuator after the first (:meth:`FDIScheme.second_fault`).

    With ``known_nonlinearity`` (default: with ``multiple_faults``) every SMO also takes the
    plant's nonlinearity in its measured states and in the commands of the surfaces outside
    its unknown input (:mod:`smofdi.observers.form`): without it a first stuck flap lets the
    loop carry alpha 0.02 rad from trim within 2 s and deflect the other surfaces, where the
    pitching moment's curvature leaves the first observer an unmatched injection above the
    threshold, and a second fault is no longer seen as a step (``two-faults``: both
    isolated in 84.5 % of the runs with linear observers, 96.5 % with the known
    nonlinearity).
    """
    A, B, C, D = linear.A, linear.B, linear.C, linear.D
    if known_nonlinearity is None:
        known_nonlinearity = multiple_faults
    if decay_rate == "auto":
        decay_rate = NOISY_DECAY if _noisy(sensors) else IDEAL_DECAY
    if not (np.isfinite(position_limit) and position_limit > 0):
        raise ValueError(f"position_limit must be a positive angle in rad, got {position_limit}")
    rate = sensors.frame_rate if sensors is not None and sensors.discrete else None
    given = {**DETECTOR_BOUNDS, **(bounds or {})}
    options = {"solver": solver, "decay_rate": decay_rate, "pole_radius": pole_radius,
               "frame_rate": rate}
    if sigma is not None and layer_gain is not None:
        raise ValueError(f"give the boundary layer as sigma ({sigma}, output units, every "
                         f"observer) or as layer_gain ({layer_gain} 1/s, sigma = rho / "
                         f"layer_gain for each), not both")
    if sigma is None:
        options["layer_gain"] = LAYER_GAIN if layer_gain is None else layer_gain
    else:
        options["sigma"] = sigma

    def design(spec: str, name: str) -> SMODesign:
        choice = parse_unknown_input(spec, B.shape[1])
        tau = fault_bound(choice, position_limit, given["kappa"])
        smo = design_smo(A, B, C, D, unknown_input=choice.spec(), name=name,
                         bounds={"tau": tau, **given}, **options)
        return replace(smo, known_nonlinearity=True) if known_nonlinearity else smo

    detector = design(detector_input or _choose_detector_input(A, B, C, D), "smo")
    unavailable: dict = {}

    def hypothesis(actuators: tuple[int, ...], into: dict, key) -> None:
        """The observer of ``actuators`` (with eta where feasible) into ``into[key]``, or
        why there is none into ``unavailable[key]``: the actuators are not isolable."""
        columns = ",".join(map(str, actuators))
        reasons = []
        for candidate in (f"actuators:{columns}+uncertainty", f"actuators:{columns}"):
            try:
                into[key] = design(candidate, "smo_" + "_".join(map(str, actuators)))
                return
            except (ValueError, LMIError) as exc:
                reasons.append(f"{candidate}: {' '.join(str(exc).split())}")
        unavailable[key] = "; ".join(reasons)

    bank, pairs = {}, {}
    for i in range(1, B.shape[1] + 1):
        hypothesis((i,), bank, i)
    if multiple_faults:
        for pair in itertools.combinations(sorted(bank), 2):
            hypothesis(pair, pairs, pair)
    if unavailable:
        warnings.warn(f"no isolation observer for actuator(s) {sorted(unavailable, key=str)}: "
                      f"{unavailable}", stacklevel=2)
    return FDIScheme(detector, bank, settings or for_sensors(sensors), unavailable=unavailable,
                     position_limit=float(position_limit), pairs=pairs)


def build_detectors(linear, sigma: float | None = None, baselines: dict | None = None,
                    sensors=None, position_limit: float = DEFAULT_POSITION_LIMIT,
                    layer_gain: float | None = None) -> dict:
    """``{name: detector}`` for the linear design model ``linear``: the SMO scheme and the
    three baselines of :mod:`smofdi.design.baselines` (override any of the baselines by
    passing ``baselines={"luenberger": observer, ...}``). With noisy ``sensors`` the Kalman
    filter is designed for their noise (per-sample variance ``std^2`` at frame ``T`` is the
    intensity ``std^2 T`` of continuous white noise) and every detector evaluates its
    residual as :func:`for_sensors` says. ``sigma`` or ``layer_gain``: the SMOs' boundary
    layer, as :func:`build_scheme` takes it."""
    lin = linear
    scheme = build_scheme(lin, sigma=sigma, layer_gain=layer_gain, sensors=sensors,
                          position_limit=position_limit)
    measurement = 1e-6
    if _noisy(sensors):
        std = np.broadcast_to(np.asarray(sensors.noise_std, float), (lin.C.shape[0],))
        measurement = np.maximum(std, 1e-9) ** 2 * sensors.period
    observers = {"luenberger": luenberger(lin.A, lin.B, lin.C),
                 "kalman": kalman(lin.A, lin.B, lin.C, lin.D, measurement_noise=measurement),
                 "uio": unknown_input_observer(lin.A, lin.B, lin.C, lin.D)}
    observers.update(baselines or {})
    detectors = {"smo": scheme}
    for name, observer in observers.items():
        detectors[name] = ResidualDetector(replace(observer, name=name,
                                                   form=replace(observer.form, name=name)),
                                           settings=scheme.settings)
    return detectors
