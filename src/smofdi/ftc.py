"""Fault-tolerant control: reconfigure after isolation and keep the vehicle flying (the
paper's Section 5.2, item 3).

A :class:`FaultTolerantLoop` runs a scenario as the flight computer would: the FDI scheme
watches the nominal loop; from the alarm on it looks at the isolation and the estimate every
:attr:`FTCSettings.step` seconds, using only the samples up to that time, and engages once
the estimate has settled (two looks agree) or at the deadline. The reconfiguration
(:func:`smofdi.design.allocation.reconfigure`) re-allocates the LQR's demanded moments over
the surfaces as the diagnosis says they now work; the run is then continued under it. The
simulation is deterministic (its noise is seeded), so the run is integrated again from
``t = 0`` with the reconfiguration armed at the engagement time: identical to the nominal run
before it (the tests check it), the fault-tolerant one after.

How each diagnosis becomes a reconfiguration (deviations from trim):

* **stuck** (and hard-over): the surface is left out (``lambda = 0``) and its estimated
  position compensated (``f``);
* **PLOE**: the surface is kept, scaled by ``lambda_hat``; **bias**: kept, its offset
  compensated;
* any other kind (drift, an unknown fit): the surface is *lost*: left out, its position
  compensated as reconstructed at the engagement, ``u_l + g_hat`` of its bank observer;
* an **ambiguous** isolation (several candidates): *conservative*: every candidate is held
  still at its command at the engagement, so the allocation never counts on a candidate that
  may be the failed one; the fault is compensated as the best candidate's estimate says
  (the candidates cannot be told apart by their effect on the outputs, so neither can
  their compensation).

The attainable-moment check says whether the surfaces left can hold the trim against the
failed one (``feasible``, with the moment deficit when not).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import numba
import numpy as np
import scipy.optimize

from .design.allocation import Reconfiguration, moment_rows, reconfigure, trim_check
from .simulation.plants import plant_derivative, plant_rates, plant_scratch
from .simulation.results import SimulationResult, Status

__all__ = ["FTCSettings", "FTCOutcome", "FaultTolerantLoop", "MomentWindow", "attitude_error",
           "survived", "ATTITUDE_STATES", "until", "fault_onset"]

#: the attitude whose error decides survival
ATTITUDE_STATES = ("alpha", "beta", "gamma_v")
#: samples of the window the moment hypotheses are tested on
MOMENT_SAMPLES = 40
#: [s] the moment hypotheses' window starts this long before the alarm's onset, from the
#: detector's estimate of the unmeasured states there (still exact noise-free)
PRE_ONSET = 0.05
#: the fault's onset: the last sample before the alarm below this fraction of the threshold
ONSET_FRACTION = 0.5
#: hypotheses whose misfit is within this factor of the best cannot be told apart
HYPOTHESIS_AMBIGUITY = 1.5


@dataclass(frozen=True)
class FTCSettings:
    """When and how the flight computer reconfigures (times in s, angles in rad).

    settle : first look at the diagnosis this long after the alarm
    step : then one look per step
    deadline : engage at the latest this long after the alarm
    tolerance, floor : settled when the failed surface's fixed part moved by less than
        ``max(tolerance |f|, floor)`` and its effectiveness by less than ``tolerance``
        between two looks, with the same actuators and mode
    transition : the bumpless blend from the LQR's command to the allocation
    survival_window, survival_error : a run survives when it completes with its attitude
        error below ``survival_error`` over its last ``survival_window``
    """

    settle: float = 0.1
    step: float = 0.05
    deadline: float = 0.45
    tolerance: float = 0.1
    floor: float = 2e-3
    transition: float = 0.1
    survival_window: float = 5.0
    survival_error: float = 0.01

    def __post_init__(self):
        for name in ("settle", "step", "deadline", "tolerance", "floor", "survival_window",
                     "survival_error"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"FTCSettings.{name} must be positive, got {value}")
        if not (np.isfinite(self.transition) and self.transition >= 0):
            raise ValueError(f"FTCSettings.transition must be >= 0 s, got {self.transition}")
        if self.deadline < self.settle:
            raise ValueError(f"FTCSettings.deadline ({self.deadline} s) must not come before "
                             f"settle ({self.settle} s)")


def attitude_error(result: SimulationResult, window: float = 5.0,
                   states=ATTITUDE_STATES) -> tuple[np.ndarray, np.ndarray]:
    """RMS and largest deviation from trim of each of ``states`` over the run's last
    ``window`` seconds, ``(rms (k,), max (k,))`` in rad; NaN for a run that did not last
    that long."""
    names = list(result.state_names)
    missing = [s for s in states if s not in names]
    if missing:
        raise ValueError(f"the plant has no state {missing}; its states are {names}")
    columns = [names.index(s) for s in states]
    if result.t.size == 0 or result.t[-1] - result.t[0] < window:
        nan = np.full(len(columns), np.nan)
        return nan, nan
    rows = result.t >= result.t[-1] - window
    error = result.x_deviation[rows][:, columns]
    return np.sqrt(np.mean(error ** 2, axis=0)), np.max(np.abs(error), axis=0)


def survived(result: SimulationResult, settings: FTCSettings = FTCSettings(),
             states=ATTITUDE_STATES) -> bool:
    """Whether the run completed with its attitude error below ``settings.survival_error``
    over the last ``settings.survival_window`` s."""
    if result.status != Status.COMPLETED:
        return False
    _, largest = attitude_error(result, settings.survival_window, states)
    return bool(np.all(largest < settings.survival_error))


def fault_onset(diagnosis) -> float:
    """When the fault began, as the detector saw it: the last sample before the alarm's
    crossing at which the evaluated residual was below :data:`ONSET_FRACTION` of the
    threshold (a windowed residual crosses the threshold up to a window after the fault's
    onset: 0.15 s for a 0.02 rad stuck rudder under the ``realistic`` noise)."""
    alarm = diagnosis.alarms[0]
    t = diagnosis.t
    threshold = np.broadcast_to(diagnosis.threshold, t.shape)
    quiet = np.flatnonzero((t < alarm.onset)
                           & (diagnosis.residual <= ONSET_FRACTION * threshold))
    return float(t[quiet[-1]]) if quiet.size else float(alarm.onset)


def until(result: SimulationResult, time: float) -> SimulationResult:
    """The samples of ``result`` up to ``time``: what the flight computer knows then."""
    rows = result.t <= time + 1e-12
    observers = {name: replace(o, xhat=o.xhat[rows], e_y=o.e_y[rows], nu=o.nu[rows],
                               fault_estimate=None if o.fault_estimate is None
                               else o.fault_estimate[rows])
                 for name, o in result.observers.items()}
    track = None if result.u_op_track is None else result.u_op_track[rows]
    return replace(result, t=result.t[rows], x=result.x[rows], y=result.y[rows],
                   u_c=result.u_c[rows], u=result.u[rows],
                   fault_active=result.fault_active[rows], observers=observers,
                   t_end=float(min(result.t_end, time)), u_op_track=track)


@numba.njit(cache=True, nogil=True)
def window_moments(plant, scratch, x_op, u_op, seen, hidden, z0, u, dt, rows
                   ):  # pragma: no cover - compiled
    """The angular accelerations ``f(x_op + x_q, u_op + u_q)[rows]`` of eq. (1) at every
    sample of a :class:`MomentWindow`: the measured states as seen, the unmeasured ones
    (``hidden``, from ``z0``) integrated along by Heun's rule (an Euler predictor, the
    trapezoid corrector), with the plant's own compiled right-hand side."""
    count, n = u.shape[0], x_op.shape[0]
    moment = np.empty((count, rows.shape[0]))
    x = seen[0].copy()
    for j in range(hidden.shape[0]):
        x[hidden[j]] = z0[j]
    state, inputs = np.empty(n), np.empty(u.shape[1])
    rate, rate_ahead, previous = np.empty(n), np.empty(n), np.empty(hidden.shape[0])
    for q in range(count):
        for j in range(n):
            state[j] = x_op[j] + x[j]
        for i in range(inputs.shape[0]):
            inputs[i] = u_op[i] + u[q, i]
        plant_derivative(plant, scratch, 0.0, state, inputs, rate)
        for r in range(rows.shape[0]):
            moment[q, r] = rate[rows[r]]
        if q + 1 == count:
            break
        for j in range(n):  # the Euler predictor of the next sample
            state[j] = x_op[j] + seen[q + 1, j]
        for j in range(hidden.shape[0]):
            state[hidden[j]] = x_op[hidden[j]] + x[hidden[j]] + dt[q] * rate[hidden[j]]
        for i in range(inputs.shape[0]):
            inputs[i] = u_op[i] + u[q + 1, i]
        plant_derivative(plant, scratch, 0.0, state, inputs, rate_ahead)
        for j in range(hidden.shape[0]):
            previous[j] = x[hidden[j]]
        for j in range(n):
            x[j] = seen[q + 1, j]
        for j in range(hidden.shape[0]):
            h = hidden[j]
            x[h] = previous[j] + 0.5 * dt[q] * (rate[h] + rate_ahead[h])
    return moment


@dataclass(frozen=True)
class MomentWindow:
    """The samples a moment hypothesis is tested on (:meth:`FaultTolerantLoop.
    moment_hypotheses`): from :data:`PRE_ONSET` before the fault's onset to the last
    sample, at most ``samples`` of them.

    seen (K, n): the measured states (the others zero)   change (K, k): the measured
    change of the angular rates since the first sample   hidden: the unmeasured states,
    ``z0`` their detector estimate at the first sample   u_c (K, m): the limited command
    faulty (K,): the samples from the onset on   dt (K - 1,)   rows: the moment rows
    """

    plant: object  # the simulator's compiled plant record (simulation.plants)
    scratch: object
    x_op: np.ndarray
    u_op: np.ndarray
    rows: np.ndarray
    hidden: np.ndarray
    seen: np.ndarray
    change: np.ndarray
    z0: np.ndarray
    u_c: np.ndarray
    faulty: np.ndarray
    dt: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def of(cls, tolerant, result: SimulationResult, onset: float, samples: int
           ) -> MomentWindow | None:
        pk = tolerant.simulator.packed
        C = pk.loop.C
        rows = list(moment_rows(pk.state_names))
        measured = set(np.flatnonzero(np.any(C != 0, axis=0)).tolist())
        hidden = np.flatnonzero(~np.any(C != 0, axis=0))
        t = result.t
        k = np.flatnonzero(t >= onset - PRE_ONSET)
        if k.size < 3 or not set(rows) <= measured:
            return None
        k = k[np.unique(np.linspace(0, k.size - 1, min(samples, k.size)).round().astype(int))]
        y = result.y[k]
        rate_rows = [int(np.flatnonzero(C[:, j])[0]) for j in rows]
        return cls(pk.plant, plant_scratch(pk.plant), pk.loop.x_op, pk.loop.u_op,
                   np.asarray(rows, np.int64), hidden,
                   y @ np.linalg.pinv(C).T, y[:, rate_rows] - y[0, rate_rows],
                   result.observers[tolerant.scheme.detector.name].xhat[k[0], hidden],
                   result.u_c[k], t[k] >= onset, np.diff(t[k]), tolerant.lower,
                   tolerant.upper)

    def misfit(self, value: float, kind: str, actuator: int) -> float:
        """RMS misfit of the rates' change (less its mean: the first sample's noise shifts
        every difference) under the hypothesis; the hidden states by Heun's rule."""
        u = self.u_c.copy()
        i = actuator - 1
        if kind == "stuck":
            u[self.faulty, i] = value
        elif kind == "ploe":
            u[self.faulty, i] *= value
        else:  # bias
            u[self.faulty, i] += value
        u = np.clip(u, self.lower, self.upper)
        moment = window_moments(self.plant, self.scratch, self.x_op, self.u_op, self.seen,
                                self.hidden, self.z0, u, self.dt, self.rows)
        dt = self.dt
        predicted = np.vstack([np.zeros(len(self.rows)), np.cumsum(
            0.5 * (moment[1:] + moment[:-1]) * dt[:, None], axis=0)])
        miss = self.change - predicted
        return float(np.sqrt(np.mean((miss - miss.mean(axis=0)) ** 2)))

    def fit(self, actuator: int, kind: str, span: tuple[float, float]) -> tuple[float, float]:
        """``(parameter, misfit)`` of the best hypothesis over ``span``: a 17-point grid,
        then a bounded scalar search around its best point."""
        grid = np.linspace(span[0], span[1], 17)
        costs = [self.misfit(v, kind, actuator) for v in grid]
        j = int(np.argmin(costs))
        fit = scipy.optimize.minimize_scalar(
            self.misfit, bounds=(grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]),
            args=(kind, actuator), method="bounded", options={"xatol": 1e-5})
        if fit.fun < costs[j]:
            return float(fit.x), float(fit.fun)
        return float(grid[j]), float(costs[j])


@dataclass(frozen=True)
class FTCOutcome:
    """One run with fault-tolerant control, next to the same run without it.

    result, diagnosis : the run (reconfigured when engaged) and the scheme's diagnosis of it
    nominal, nominal_diagnosis : the same scenario without reconfiguration
    reconfiguration : the :class:`~smofdi.design.allocation.Reconfiguration` or ``None``
    reason : why it did not engage (``""`` when it did): ``no alarm``, ``infeasible`` (the
        attainable-moment check failed: the LQR keeps flying, ``refused`` holds the check)
        or the diagnosis' reason
    """

    result: SimulationResult
    diagnosis: object
    nominal: SimulationResult
    nominal_diagnosis: object
    reconfiguration: Reconfiguration | None
    reason: str
    settings: FTCSettings = field(default_factory=FTCSettings)
    refused: Reconfiguration | None = None

    @property
    def engaged(self) -> bool:
        return self.reconfiguration is not None

    def to_dict(self) -> dict:
        """The ``ftc`` block of ``smofdi simulate --json``."""
        rc = self.reconfiguration
        base = {"engaged_at": None, "actuator": None, "mode": None, "feasible": None,
                "reason": self.reason}
        if self.refused is not None:  # the check found the surfaces left cannot hold trim
            base = {**self.refused.to_dict(), "engaged_at": None, "reason": self.reason,
                    "checked_at": self.refused.engage}
        if rc is not None:
            detected = self.nominal_diagnosis.detection_time
            base = {**rc.to_dict(), "reason": "",
                    "after_detection": rc.engage - detected if detected is not None else None}
        base["survived"] = survived(self.result, self.settings)
        base["survived_without_ftc"] = survived(self.nominal, self.settings)
        return base


@dataclass(frozen=True)
class FaultTolerantLoop:
    """A simulator, the FDI scheme watching it and the linear design model the
    reconfiguration is computed on.

    scheme : a calibrated :class:`~smofdi.detection.scheme.FDIScheme`
    simulator : a :class:`~smofdi.simulation.Simulator` or :class:`~smofdi.simulation.
        LinearLoop` carrying the scheme's observers
    A (n, n), B (n, m), K (m, n) : the design model and the LQR gain
    lower, upper : (m,) the surfaces' travel about trim [rad]
    """

    scheme: object
    simulator: object
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    settings: FTCSettings = field(default_factory=FTCSettings)
    Q: np.ndarray | None = None
    R: np.ndarray | None = None

    @classmethod
    def of(cls, scheme, simulator, linear=None, settings: FTCSettings | None = None,
           lqr=None) -> FaultTolerantLoop:
        """Around ``simulator``: a :class:`~smofdi.simulation.Simulator` with the design
        model ``linear`` (``A, B`` attributes, e.g. :attr:`ClosedLoop.linear`), or a
        :class:`~smofdi.simulation.LinearLoop`, which is its own. With the loop's ``lqr``
        design (its ``Q, R``) the gain is designed again for the surfaces left after a
        fault (:func:`~smofdi.design.allocation.redesigned_gain`); without it the nominal
        gain's moments are allocated."""
        settings = settings or FTCSettings()
        pk = simulator.packed
        if linear is None:
            if not hasattr(simulator, "A"):
                raise ValueError("give the linear design model (linear=loop.linear) of a "
                                 "nonlinear simulator")
            linear = simulator
        if getattr(simulator, "schedule", None) is not None:
            raise ValueError("fault-tolerant control runs on a loop designed at one flight "
                             "condition; a scheduled flight computer has none yet")
        limit = pk.actuators.saturation if np.isfinite(pk.actuators.saturation) else \
            pk.actuators.position
        u_op = pk.loop.u_op
        return cls(scheme, simulator, np.asarray(linear.A), np.asarray(linear.B),
                   np.asarray(pk.loop.K), -limit - u_op, limit - u_op, settings,
                   None if lqr is None else np.asarray(lqr.Q),
                   None if lqr is None else np.asarray(lqr.R))

    # ------------------------------------------------------------------ engagement
    def moment_hypotheses(self, result: SimulationResult, onset: float,
                          samples: int = MOMENT_SAMPLES) -> dict:
        """Each actuator's surface held at a constant position ``p`` (a stuck or hard-over
        surface), following its command with an offset ``b`` (a bias) or scaled by
        ``lambda`` (a PLOE) from the fault's
        ``onset`` on (:func:`fault_onset`), tested on the plant's own equations, eq. (1),
        from :data:`PRE_ONSET` before it to the end of ``result`` (:class:`MomentWindow`).
        The linear bank isolates by ``B``'s columns, which a surface deflected far from trim
        no longer follows (a rudder's pitching moment grows with the square of its
        deflection), and the observers' unmeasured states go astray within a sample of a
        large fault (their injection's gain); this test neither linearises nor uses them
        after the onset. Returns ``{(actuator, kind): (parameter, rms misfit)}``, kinds
        ``stuck``, ``bias``, ``ploe``; empty where the rates are not all measured."""
        window = MomentWindow.of(self, result, onset, samples)
        if window is None:
            return {}
        out = {}
        for actuator in self.scheme.bank:
            i = actuator - 1
            travel = (self.lower[i], self.upper[i])
            offsets = (self.lower[i] - self.upper[i], self.upper[i] - self.lower[i])
            for kind, span in (("stuck", travel), ("bias", offsets), ("ploe", (0.0, 1.0))):
                out[(actuator, kind)] = window.fit(actuator, kind, span)
        return out

    def reconfiguration_at(self, result: SimulationResult, time: float
                           ) -> Reconfiguration | str:
        """The reconfiguration the flight computer would choose at ``time`` from the
        samples of ``result`` up to then, or why there is none."""
        part = until(result, time)
        diagnosis = self.scheme.diagnose(part)
        iso = diagnosis.isolation
        if iso is None or iso.actuator is None:
            return "no actuator isolated"
        m = self.B.shape[1]
        lam, f = np.ones(m), np.zeros(m)
        i = iso.actuator
        estimate = diagnosis.estimate
        kind = estimate.kind if estimate is not None else "unknown"
        candidates = tuple(iso.candidates) if iso.candidates else (i,)
        tests = {} if kind == "ploe" else self.moment_hypotheses(part, fault_onset(diagnosis))
        if kind == "ploe" and np.isfinite(estimate.lam):
            lam[i - 1], mode = float(np.clip(estimate.lam, 0.0, 1.0)), "ploe"
        elif tests:  # the plant's moments decide the surface, and stuck or biased
            ranked = sorted(tests, key=lambda key: tests[key][1])
            (i, kind), (value, cost) = ranked[0], tests[ranked[0]]
            # a surface that fits as stuck nearly as well is taken as stuck: the allocation
            # then does not count on it
            stuck_cost = tests[(i, "stuck")][1]
            if kind != "stuck" and stuck_cost <= HYPOTHESIS_AMBIGUITY * cost:
                kind, value, cost = "stuck", tests[(i, "stuck")][0], stuck_cost
            surfaces = {a for a, _ in tests}
            best = {a: min(c for (b, _), (_, c) in tests.items() if b == a) for a in surfaces}
            candidates = tuple(sorted(a for a in surfaces
                                      if best[a] <= HYPOTHESIS_AMBIGUITY * cost + 1e-15))
            if kind == "stuck":
                lam[i - 1], f[i - 1], mode = 0.0, value, "stuck"
            elif kind == "ploe":
                lam[i - 1], mode = value, "ploe"
            else:
                f[i - 1], mode = value, "bias"
        elif kind == "stuck":
            lam[i - 1], f[i - 1], mode = 0.0, estimate.offset, "stuck"
        elif kind == "bias":
            f[i - 1], mode = estimate.offset, "bias"
        else:
            lam[i - 1], f[i - 1], mode = 0.0, self.reconstructed_position(part, i), "lost"
        held = {}
        if len(candidates) > 1:
            mode = "conservative"
            held = {c: float(part.u_c[-1, c - 1]) for c in candidates}
            candidates = (i,) + tuple(c for c in candidates if c != i)  # the best first
        return reconfigure(self.A, self.B, self.K, engage=time, actuators=candidates,
                           mode=mode, lam=lam, f=f, lower=self.lower, upper=self.upper,
                           state_names=self.simulator.packed.state_names,
                           transition=self.settings.transition, held=held, Q=self.Q, R=self.R,
                           moments=self.trim_moments)

    def trim_moments(self, deflection: np.ndarray) -> np.ndarray:
        """The plant's moments (the angular accelerations of :func:`~smofdi.design.
        allocation.moment_rows`) at the trim state with the surfaces deflected by
        ``deflection`` (m,) from trim: what the surfaces left must bring back to zero."""
        pk = self.simulator.packed
        rows, at_trim, scratch = self._trim_rates
        u = pk.loop.u_op + np.asarray(deflection, float)
        return plant_rates(pk.plant, scratch, pk.loop.x_op, u)[rows] - at_trim

    @functools.cached_property
    def _trim_rates(self) -> tuple[np.ndarray, np.ndarray, object]:
        """The moment rows, the plant's rates at trim and the compiled plant's scratch
        (computed once: the least squares of the check call :meth:`trim_moments`
        thousands of times)."""
        pk = self.simulator.packed
        rows = np.asarray(list(moment_rows(pk.state_names)), np.int64)
        scratch = plant_scratch(pk.plant)
        return rows, plant_rates(pk.plant, scratch, pk.loop.x_op, pk.loop.u_op)[rows], scratch

    def reconstructed_position(self, result: SimulationResult, actuator: int,
                               span: float = 0.05) -> float:
        """The surface's deflection as its bank observer reconstructs it, ``u_l + g_hat``
        (deviation from trim), averaged over the last ``span`` s."""
        design = self.scheme.bank[actuator]
        observer = result.observers[design.name]
        rows = result.t >= result.t[-1] - span
        g_hat = design.equivalent_input(observer.nu[rows], observer.e_y[rows])[:, 0]
        return float(np.mean(result.u_c[rows, actuator - 1] + g_hat))

    def engagement(self, result: SimulationResult, alarm: float
                   ) -> tuple[Reconfiguration | None, str]:
        """The first look after ``alarm`` at which the estimate has settled (or the last
        look before the deadline), and the reconfiguration chosen there."""
        s = self.settings
        period = float(np.median(np.diff(result.t))) if result.t.size > 1 else s.step
        looks = alarm + np.arange(s.settle, s.deadline + 1e-9, s.step)
        previous, reason = None, "no look before the run ended"
        for look in looks:
            k = int(np.searchsorted(result.t, look - 1e-9))  # a sample time: a frame
            if k >= result.t.size or result.t[k] - look > period:
                break
            choice = self.reconfiguration_at(result, float(result.t[k]))
            if isinstance(choice, str):
                previous, reason = None, choice
                continue
            if previous is not None and self._settled(previous, choice):
                return choice, ""
            previous = choice
        if previous is not None:  # the deadline: engage with the last look's
            return previous, ""
        return None, reason

    def _settled(self, a: Reconfiguration, b: Reconfiguration) -> bool:
        """Two looks agree on one surface (an ambiguous look waits for the deadline)."""
        s = self.settings
        if a.actuators != b.actuators or a.mode != b.mode or b.mode == "conservative":
            return False
        df = np.abs(a.f - b.f)
        return bool(np.all(df <= np.maximum(s.tolerance * np.abs(b.f), s.floor))
                    and np.all(np.abs(a.lam - b.lam) <= s.tolerance))

    def fault_feasibility(self, fault, u_trim) -> bool | None:
        """The attainable-moment check for the fault as it truly is (the truth a campaign
        scores against, not the diagnosis): a stuck or hard-over surface at its position,
        a PLOE at its effectiveness, a bias with its offset; ``None`` for other kinds."""
        m = self.B.shape[1]
        lam, f = np.ones(m), np.zeros(m)
        i = fault.actuator - 1
        if fault.kind == "stuck":
            lam[i], f[i] = 0.0, fault.value - (u_trim[i] if fault.absolute else 0.0)
        elif fault.kind == "hardover":
            lam[i], f[i] = 0.0, self.upper[i] if fault.direction > 0 else self.lower[i]
        elif fault.kind == "ploe":
            lam[i] = fault.effectiveness
        elif fault.kind == "bias":
            f[i] = fault.value
        else:
            return None
        rows = list(moment_rows(self.simulator.packed.state_names))
        return trim_check(self.B[rows], self.lower, self.upper, lam=lam, f=f,
                          moments=self.trim_moments).feasible

    # ------------------------------------------------------------------ running
    def run(self, scenario) -> FTCOutcome:
        """Run ``scenario`` with fault-tolerant control (module docstring)."""
        if getattr(scenario, "trajectory", None) is not None:
            raise ValueError("fault-tolerant control reconfigures the loop at its design "
                             "point: run the scenario without a trajectory")
        if not getattr(scenario, "record_estimates", True):
            raise ValueError("fault-tolerant control starts its reconfiguration from the "
                             "detector's state estimate: run the scenario with "
                             "record_estimates=True")
        nominal = self.simulator.run(scenario)
        nominal_diagnosis = self.scheme.diagnose(nominal)
        if not nominal_diagnosis.detected:
            return FTCOutcome(nominal, nominal_diagnosis, nominal, nominal_diagnosis, None,
                              "no alarm", self.settings)
        rc, reason = self.engagement(nominal, nominal_diagnosis.detection_time)
        if rc is not None and not rc.feasible:  # the LQR's own equilibrium is the best left
            return FTCOutcome(nominal, nominal_diagnosis, nominal, nominal_diagnosis, None,
                              "infeasible", self.settings, rc)
        if rc is None:
            return FTCOutcome(nominal, nominal_diagnosis, nominal, nominal_diagnosis, None,
                              reason, self.settings)
        result = self.simulator.run(scenario, reconfiguration=rc)
        # the first isolation is the one the flight computer had when it reconfigured
        acted_on = self.scheme.diagnose(until(nominal, rc.engage)).isolation
        diagnosis = self.scheme.diagnose(result, steady_after=rc.engage + rc.transition,
                                         isolation=acted_on)
        return FTCOutcome(result, diagnosis, nominal, nominal_diagnosis, rc, "", self.settings)
