"""The closed-loop simulation engine: one checked Python preparation around the compiled
stepping loop of :mod:`smofdi.simulation.core`, shared by every plant.

:class:`ClosedLoopRunner` holds what a plant's loop needs that does not change from run to
run (the plant record, operating point, gains, observers, actuators), packed once. ``run``
checks a :class:`Scenario` against the loop, builds the time grid (steps land on every fault
and manoeuvre time, no longer than the observers' step rule), the noise, the initial state
and the scenario's records, integrates with the scenario's method (any tableau of
:mod:`smofdi.simulation.tableaus`; continuous-time observers after the plant, along its path,
see :meth:`ClosedLoopRunner.plant_path`), and assembles a :class:`SimulationResult`. ``run_batch``
runs many scenarios on several cores (the loop releases the GIL); ``run_reference``
integrates the same closed loop with scipy's ``solve_ivp`` at tight tolerance, assembled in
plain Python, for checking.

:class:`Simulator` is the loop of the nonlinear HSV of eqs. (1)-(3);
:class:`smofdi.simulation.linear.LinearLoop` the loop of a linear plant.
"""

from __future__ import annotations

import copy
import functools
import itertools
import math
import os
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from ..design.allocation import Reconfiguration
from ..faults import ActuatorLimits, Fault, Stuck
from ..models.aero import TermTable
from ..models.envelope import trim_table
from ..models.hsv import (
    INPUT_NAMES,
    N_STATES,
    P_RATE,
    PAPER_C,
    PAPER_D,
    STATE_NAMES,
    HSVModel,
    hsv_rhs_scaled,
    rhs_scratch,
)
from ..models.linearize import central_difference_jacobian
from ..models.trim import TrimPoint
from ..observers.discrete import discretise, layer_radius
from ..observers.form import Observer, ObserverForm, step_limit
from ..validation import as_matrix
from .allocation import MAX_VARIABLES
from .core import STATUS_DIVERGED, integrate, method_record
from .plants import HSVPlant, LinearPlant, TrajectoryHSVPlant, plant_rates, plant_scratch
from .records import (
    ActuatorRecord,
    ExogenousRecord,
    FrameRecord,
    GridRecord,
    LoopRecord,
    ObserverBank,
    PathRecord,
    ReconfigurationRecord,
    ReferenceRecord,
    ScenarioRecord,
    UncertaintyRecord,
    buffers,
    fault_record,
    kernel_array,
    no_exogenous,
    outputs,
    pack_observers,
)
from .results import ObserverResult, SimulationResult, Status
from .scenario import Maneuver, Scenario, Uncertainty
from .tableaus import Tableau, tableau

__all__ = ["BatchRunner", "ClosedLoopRunner", "PackedLoop", "Simulator", "DEFAULT_BOUND",
           "Exogenous"]

#: A run has diverged when a deviation from trim exceeds this: rates 5 rad/s, angles 60 deg.
DEFAULT_BOUND = np.array([5.0, 5.0, 5.0] + [math.radians(60.0)] * 3)
#: [s] the plant's longest DOP853 step when its continuous-time observers are integrated
#: after it on their own finer grid (see :meth:`ClosedLoopRunner.plant_path`) ...
PLANT_STEP = 0.1
#: ... and the most ``h |lambda|`` for the fastest pole of the closed loop at the operating
#: point (DOP853's local error is then about ``(h |lambda|)^9 / 9! = 5e-9`` of the mode)
PLANT_STEP_POLE = 0.5


@dataclass(frozen=True)
class Exogenous:
    """Time-dependent inputs of a run given as functions of ``t`` (each returns an array of
    the size in brackets, or ``None`` for none): an open-loop input ``u`` (m) added to the
    command, an additive actuator fault ``g`` (m) as in eq. (9), an uncertainty ``eta`` (h)
    added to the scenario's."""

    u: Callable | None = None
    g: Callable | None = None
    eta: Callable | None = None

    def __bool__(self) -> bool:
        return any(f is not None for f in (self.u, self.g, self.eta))


@dataclass(frozen=True)
class PackedLoop:
    """What the stepping loop needs of one closed loop, packed once.

    plant : the plant record (:mod:`smofdi.simulation.plants`)
    loop : LoopRecord   actuators : ActuatorRecord   bank : ObserverBank or None
    forms : the observers' forms, in the bank's order
    state_names, input_names : names of the plant's states and inputs
    max_step : the observers' step rule (:func:`smofdi.observers.step_limit`)
    z0_maps : per observer, the matrix taking ``y(0)`` to its initial state
    plant_step : the plant's step when it is integrated apart from its observers
        (:func:`plant_step`)
    """

    plant: tuple
    loop: LoopRecord
    actuators: ActuatorRecord
    bank: ObserverBank | None
    forms: tuple[ObserverForm, ...]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    max_step: float
    z0_maps: tuple[np.ndarray, ...]
    plant_step: float = PLANT_STEP
    discrete: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n(self) -> int:
        return self.loop.x_op.shape[0]

    @property
    def m(self) -> int:
        return self.loop.u_op.shape[0]

    @property
    def p(self) -> int:
        return self.loop.C.shape[0]

    @property
    def h(self) -> int:
        return self.loop.D.shape[1]

    @property
    def actuated(self) -> bool:
        """Whether the surfaces are first-order actuators with a state of their own."""
        return self.actuators.time_constant > 0

    def with_plant(self, plant: tuple) -> PackedLoop:
        return replace(self, plant=plant)


def observer_forms(observers, n: int, m: int, p: int) -> tuple[ObserverForm, ...]:
    """The observers' forms, each checked against a plant of ``n`` states, ``m`` inputs and
    ``p`` outputs; names must be unique."""
    forms = []
    for observer in observers:
        if not isinstance(observer, Observer):
            raise ValueError(f"{observer!r} is not an observer: it needs a name and "
                             f"observer_form()")
        form = observer.observer_form()
        nz = form.nz
        expected = {"F": (nz, nz), "Bu": (nz, m), "Ky": (nz, p), "Gn": (nz, p),
                    "Hz": (n, nz), "Hy": (n, p), "C": (p, n), "P2": (p, p)}
        for name, shape in expected.items():
            value = getattr(form, name)
            if value.shape != shape:
                raise ValueError(f"observer {form.name!r}: {name} must have shape {shape}, got "
                                 f"{value.shape}")
        forms.append(form)
    names = [f.name for f in forms]
    if len(set(names)) != len(names):
        raise ValueError(f"observer names must be unique, got {names}")
    return tuple(forms)


def pack_loop(plant: tuple, *, x_op, u_op, K, C, D, bound, actuators: ActuatorRecord,
              observers, state_names, input_names) -> PackedLoop:
    """Check and pack one closed loop (shapes named in every error)."""
    x_op = kernel_array(x_op)
    n = x_op.size
    u_op = kernel_array(u_op)
    m = u_op.size
    K = kernel_array(as_matrix("K", K, (m, n)))
    C = kernel_array(as_matrix("C", C, (None, n)))
    D = kernel_array(as_matrix("D", D, (n, None)))
    p = C.shape[0]
    bound = kernel_array(np.broadcast_to(np.asarray(bound, float), (n,)))
    forms = observer_forms(observers, n, m, p)
    # the observers that take the plant's known nonlinearity take it about the trim point:
    # f0 = f(x_op, u_op) of the nominal plant
    f0 = plant_rates(plant, plant_scratch(plant), x_op, u_op) \
        if any(f.Bw is not None for f in forms) else np.zeros(n)
    bank = pack_observers(forms, n, m, p, plant, C, f0) if forms else None
    # observers start from the first measurement: z(0) = Hz^+ (C^+ - Hy) y(0)
    z0_maps = tuple(np.linalg.pinv(f.Hz) @ (np.linalg.pinv(f.C) - f.Hy) for f in forms)
    return PackedLoop(plant, LoopRecord(x_op, u_op, K, C, D, bound), actuators, bank, forms,
                      tuple(state_names), tuple(input_names),
                      min([step_limit(f) for f in forms], default=np.inf), z0_maps,
                      plant_step(plant, x_op, u_op, K, actuators) if forms else PLANT_STEP)


def plant_step(plant, x_op, u_op, K, actuators: ActuatorRecord) -> float:
    """The plant's DOP853 step integrated apart from its observers: :data:`PLANT_STEP`, or
    shorter where the closed loop's fastest pole at the operating point needs it (``h
    |lambda| <= PLANT_STEP_POLE``) in ``A - B K``, with first-order actuators ``[[A, B],
    [-K/tau, -I/tau]]`` (``A, B`` a linear plant's, else by central differences of the
    plant's rates)."""
    scratch = plant_scratch(plant)
    m = u_op.size
    if isinstance(plant, LinearPlant):
        A, B = plant.A, plant.B
    else:
        A = central_difference_jacobian(lambda x: plant_rates(plant, scratch, x, u_op), x_op)
        B = central_difference_jacobian(lambda u: plant_rates(plant, scratch, x_op, u), u_op)
    tau = actuators.time_constant
    J = A - B @ K if tau <= 0 else np.block([[A, B], [-K / tau, -np.eye(m) / tau]])
    fastest = float(np.max(np.abs(np.linalg.eigvals(J))))
    return PLANT_STEP if not np.isfinite(fastest) or fastest == 0 else \
        min(PLANT_STEP, PLANT_STEP_POLE / fastest)


class BatchRunner:
    """``run_batch`` for anything with ``run(scenario)`` and ``failed(scenario, exc)``."""

    def run_batch(self, scenarios: Iterable[Scenario], workers: int | None = None
                  ) -> list[SimulationResult]:
        """Run many scenarios on ``workers`` threads (default: all cores).

        A run that raises is returned with status ``failed`` and the reason; the others
        complete. The compiled loop releases the GIL, so threads run in parallel.
        """
        scenarios = list(scenarios)
        workers = workers or os.cpu_count() or 1

        def safe(scenario):
            try:
                return self.run(scenario)
            except Exception as exc:  # a failing run is data, not a crash of the batch
                return self.failed(scenario, exc)

        if workers == 1 or len(scenarios) < 2:
            return [safe(s) for s in scenarios]
        # each thread loops, taking the next scenario from a shared counter (atomic under
        # the GIL): no per-run task, future or wake-up, which hold the GIL about as long as
        # a short run's own Python does and cost a tenth of the 2-core scaling
        results: list = [None] * len(scenarios)
        counter = itertools.count()

        def lane() -> None:
            for i in counter:
                if i >= len(scenarios):
                    return
                results[i] = safe(scenarios[i])

        with ThreadPoolExecutor(max_workers=workers) as pool:
            for future in [pool.submit(lane) for _ in range(min(workers, len(scenarios)))]:
                future.result()
        return results

    def failed(self, scenario: Scenario, exc: BaseException) -> SimulationResult:
        raise NotImplementedError


class ClosedLoopRunner(BatchRunner):
    """Runs scenarios of one packed closed loop (``self.packed``); subclasses pack their plant
    and give the plain-Python dynamics for :meth:`run_reference`."""

    packed: PackedLoop
    #: a scheduled flight computer (see :class:`Simulator`); none here
    schedule = None

    @property
    def bound_text(self) -> str:
        """What a divergence message says of the bound: the packed loop's, per state."""
        return ("non-finite or a deviation from the operating point beyond ("
                + ", ".join(f"{b:.3g}" for b in self.packed.loop.bound) + ")")

    # ------------------------------------------------------------------ properties
    @property
    def max_step(self) -> float:
        """The largest step the observers allow (:func:`smofdi.observers.step_limit`);
        :meth:`run` shortens a scenario's ``dt`` to it."""
        return self.packed.max_step

    @property
    def forms(self) -> tuple[ObserverForm, ...]:
        return self.packed.forms

    def dynamics(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Plain-Python plant derivative at absolute state ``x`` and input ``u`` (for
        :meth:`run_reference`)."""
        raise NotImplementedError

    def dynamics_of(self, scenario: Scenario) -> Callable:
        """The plain-Python plant derivative ``(t, x, u)`` of a run of ``scenario``."""
        if scenario.trajectory is not None:
            raise ValueError("this plant has no flight condition to follow")
        return self.dynamics

    # ------------------------------------------------------------------ preparation
    def check(self, scenario: Scenario) -> None:
        """Raise ``ValueError`` when this loop cannot run ``scenario`` as given."""
        pk = self.packed
        if not isinstance(scenario, Scenario):
            raise ValueError(f"expected a Scenario, got {type(scenario).__name__}")
        if scenario.initial_state is not None and len(scenario.initial_state) != pk.n:
            raise ValueError(f"initial_state has {len(scenario.initial_state)} entries, the "
                             f"plant has {pk.n} states ({', '.join(pk.state_names)})")
        channels = len(scenario.uncertainty.amplitude)
        if channels != pk.h:
            raise ValueError(f"scenario uncertainty has {channels} channels but D has {pk.h} "
                             f"columns; use Uncertainty.none({pk.h}) or one channel per column")
        if scenario.sensors is not None:
            scenario.sensors.check(pk.p, scenario.duration)
            if scenario.sensors.discrete and scenario.output_dt is not None:
                raise ValueError("a sampled-data run records its frames: choose them with "
                                 "record_every (every k-th frame), not output_dt")
        for fault in scenario.faults:
            if fault.actuator > pk.m:
                raise ValueError(f"fault on actuator {fault.actuator}, but the plant has "
                                 f"{pk.m} inputs ({', '.join(pk.input_names)})")
        for component in scenario.maneuver.components:
            if component.state not in pk.state_names:
                raise ValueError(f"manoeuvre state {component.state!r} unknown; states: "
                                 f"{pk.state_names}")

    def initial_state(self, scenario: Scenario, z0=None, x_op=None) -> np.ndarray:
        """Plant at the operating point (``x_op``, default the loop's) + the scenario's
        deviation; actuators at rest; observers from the first measurement (``x_hat(0) =
        C^+ y(0)``: measured states known, the others at the operating point) unless ``z0``
        gives their states."""
        pk = self.packed
        deviation = (np.zeros(pk.n) if scenario.initial_state is None
                     else np.asarray(scenario.initial_state, float))
        parts = [(pk.loop.x_op if x_op is None else x_op) + deviation]
        if pk.actuated:
            parts.append(np.zeros(pk.m))
        if z0 is None:  # (z0=() leaves the observers out: they run by frames)
            y0 = pk.loop.C @ deviation
            parts.extend(z @ y0 for z in pk.z0_maps)
        else:
            parts.extend(np.asarray(z, float) for z in z0)
        return np.concatenate(parts)

    def noise(self, scenario: Scenario, grid: np.ndarray) -> np.ndarray:
        """The sensors' bias and noise at each step of ``grid`` of a continuous-observer run,
        ``(steps, p)``: drawn per frame and held over it (the grid lands on every frame);
        zero rows without sensors."""
        sensors = scenario.sensors
        if sensors is None:
            return np.zeros((0, self.packed.p))
        errors = sensors.errors(scenario.seed, sensors.frames(scenario.duration), self.packed.p)
        # the frame each step starts in: the last frame time at or before the step's start
        frame = np.maximum.accumulate(np.maximum(scenario.frame_steps(grid), 0))[:-1]
        return np.ascontiguousarray(errors[frame])

    def grid(self, scenario: Scenario, step_rule: bool = True) -> np.ndarray:
        """Step times of ``scenario``: its ``dt``, shortened to the observers' step rule."""
        return scenario.time_grid(self.max_step if step_rule else math.inf)

    # ------------------------------------------------------------------ running
    def run(self, scenario: Scenario, exogenous: Exogenous | None = None,
            reconfiguration: Reconfiguration | None = None) -> SimulationResult:
        """Integrate one scenario in the compiled loop with ``scenario.method``; with a
        ``reconfiguration`` (:func:`smofdi.design.allocation.reconfigure`) the command is
        re-allocated from its engagement on (fault-tolerant control, :mod:`smofdi.ftc`)."""
        return self._run(scenario, exogenous, reconfiguration=reconfiguration)

    def _run(self, scenario: Scenario, exogenous: Exogenous | None = None, z0=None,
             step_rule: bool = True, reconfiguration: Reconfiguration | None = None
             ) -> SimulationResult:
        self.check(scenario)
        pk = self.packed
        method = tableau(scenario.method)
        plant = self.run_plant(scenario)
        sampled = scenario.sensors is not None and scenario.sensors.discrete
        if self.schedule is not None and not sampled:
            raise ValueError("a scheduled flight computer runs by frames: give the scenario "
                             "sensors that sample at a frame rate (Sensors(frame_rate=100), "
                             "--frame-rate 100), noise-free or not")
        # the observers' step rule binds only observers integrated with the plant
        t_grid, restarts, frame_at = scenario.layout(
            self.max_step if step_rule and not sampled else math.inf)
        if scenario.output_dt is not None and not method.dense:
            raise ValueError(f"method {scenario.method!r} has no dense output: record on the "
                             f"step grid (record_every) or use method='dop853'")
        loop = pk.loop
        if sampled:
            frames, t_out, sample_times = self._frames(scenario, frame_at, z0)
            if frames.schedule is not None:  # the run's own operating point, gain and bank
                loop = self.schedule.loop_record(pk.loop, frames.schedule)
            s0 = self.initial_state(scenario, z0=(), x_op=loop.x_op)
            noise, bank = np.zeros((0, pk.p)), None
        else:
            frames = None
            t_out = sample_times = np.ascontiguousarray(scenario.output_times(t_grid))
            s0 = self.initial_state(scenario, z0)
            noise, bank = self.noise(scenario, t_grid), pk.bank
        if reconfiguration is not None:
            if frames is not None and frames.schedule is not None:
                raise ValueError("fault-tolerant control runs on a loop designed at one "
                                 "flight condition; a scheduled flight computer has none yet")
            loop = loop._replace(ftc=reconfiguration_record(
                reconfiguration, pk.m, pk.actuators.rate * scenario.sensors.period
                if sampled else math.inf))
        trim = (loop.x_op.copy(), loop.u_op.copy())  # at t = 0 (a schedule moves it)
        grid = GridRecord(t_grid, restarts, t_out, noise, s0)
        record = ScenarioRecord(
            fault_record_of(self.run_faults(scenario)),
            reference_record(scenario.maneuver, pk.state_names),
            uncertainty_record(scenario.uncertainty),
            self._exogenous(exogenous, t_grid, sample_times, method) if exogenous else
            no_exogenous(2 * pk.m + pk.h))
        # the observers do not act on the plant: integrate it first on its own long steps,
        # then the observers on their grid along its path (both together with a dense
        # output to record, a reconfiguration, which switches between the observers' steps,
        # or when the plant leaves its bound)
        apart = (bank is not None and step_rule and scenario.output_dt is None
                 and loop.ftc is None)
        path = self.plant_path(scenario, plant, loop, record, s0, exogenous) if apart else None
        no = len(pk.forms)
        estimates = scenario.record_estimates
        bufs = _buffers(pk, plant, no, s0.size, method, estimates)
        out = outputs(t_out.size, pk.n, pk.m, pk.p, no, estimates)
        status, recorded, t_end = _integrate(
            (plant, loop, record, pk.actuators, bank, frames, path, grid,
             method_record(scenario.method), bufs, out))
        return self.result(scenario, out, recorded, status == STATUS_DIVERGED, t_end, trim)

    def plant_path(self, scenario: Scenario, plant, loop, record: ScenarioRecord,
                   s0: np.ndarray, exogenous: Exogenous | None = None) -> PathRecord | None:
        """The plant's path for its continuous-time observers, integrated before them: the
        plant (with its actuators) alone, by DOP853 on uniform steps of :data:`PLANT_STEP`
        landing on the breakpoints, with the dense output of every step kept; ``None`` when
        the plant leaves its bound (the run is then integrated with its observers, to stop
        where the plant does).

        The observers' step rule binds only them: integrated with them, the plant took their
        4 ms RK4 steps too (a 20 s run: 20,000 evaluations of its right-hand side); alone it
        takes 200 steps of 15 (its state within 1e-9 of a Radau run at rtol 1e-10), or shorter
        steps where its own poles need them (:attr:`PackedLoop.plant_step`).
        """
        pk = self.packed
        width = pk.n + (pk.m if pk.actuated else 0)
        t_plant, restarts = scenario.plant_layout(pk.plant_step)
        dop853 = tableau("dop853")
        none = np.zeros(0)
        if exogenous:
            record = record._replace(exogenous=self._exogenous(exogenous, t_plant, none, dop853))
        grid = GridRecord(t_plant, restarts, none, np.zeros((0, pk.p)), s0[:width])
        steps, degree = t_plant.size - 1, dop853.P.shape[1]
        e = np.empty
        path = PathRecord(t_plant, e((steps, width)), e((steps, degree, width)), e(width),
                          e(width), np.array([np.nan, -1.0]))
        status, _, _ = _integrate(
            (plant, loop, record, pk.actuators, None, None, path, grid,
             method_record("dop853"), _buffers(pk, plant, 0, width, dop853),
             _no_outputs(pk.n, pk.m, pk.p)))
        return None if status == STATUS_DIVERGED else path

    def run_faults(self, scenario: Scenario) -> tuple[Fault, ...]:
        """The faults as the loop applies them (the scenario's)."""
        return scenario.faults

    def run_plant(self, scenario: Scenario) -> tuple:
        """The plant record of a run: the packed one (a plant with a flight condition
        overrides this to follow the scenario's trajectory)."""
        if scenario.trajectory is not None:
            raise ValueError("this plant has no flight condition to follow: a trajectory "
                             "needs the nonlinear HSV (smofdi.simulation.Simulator)")
        return self.packed.plant

    def discrete_observers(self, period: float):
        """The observers discretised at the frame ``period`` (:mod:`smofdi.observers.discrete`)
        as ``(bank, Ky1, forms)``, packed once per period. A sliding mode observer whose
        boundary layer is unstable at that frame is refused (its injection would chatter)."""
        pk = self.packed
        key = round(float(period), 15)
        if key not in pk.discrete:
            forms = tuple(discretise(f, period) for f in pk.forms)
            for d in forms:
                radius = layer_radius(d)
                if radius >= 1.0:
                    raise ValueError(
                        f"observer {d.name!r} cannot run at {1 / period:g} Hz: its boundary "
                        f"layer (sigma = {d.form.sigma:.3g}, rho = {d.form.rho:.3g}) is unstable "
                        f"at that frame (spectral radius {radius:.3g} >= 1), so the injection "
                        f"chatters; design it for the frame rate (design_smo(..., "
                        f"frame_rate={1 / period:g}) or build_scheme(..., sensors=...))")
            stand_ins = [replace(d.form, F=d.Phi, Bu=d.Gu, Ky=d.Gy0, Gn=d.Gn, Bw=d.Gw)
                         for d in forms]
            bank = pack_observers(stand_ins, pk.n, pk.m, pk.p, pk.plant, pk.loop.C,
                                  pk.bank.f0 if pk.bank is not None else np.zeros(pk.n))
            nz = bank.F.shape[1]
            Ky1 = np.zeros((len(forms), nz, pk.p))
            for o, d in enumerate(forms):
                Ky1[o, :d.form.nz] = d.Gy1
            pk.discrete[key] = (bank, Ky1, forms)
        return pk.discrete[key]

    def _frames(self, scenario: Scenario, frame_at: np.ndarray, z0=None):
        """The flight computer's record of a sampled-data run, the recorded times and the
        frame times (where exogenous inputs are sampled)."""
        pk = self.packed
        sensors = scenario.sensors
        bank, Ky1, forms = self.discrete_observers(sensors.period)
        count = sensors.frames(scenario.duration)
        frame_times = sensors.frame_times(scenario.duration)
        record = np.zeros(count, dtype=bool)
        record[::int(scenario.record_every)] = True
        record[-1] = True
        errors = sensors.errors(scenario.seed, count, pk.p)
        # the observers start from the first measurement, which the loop takes (z0_maps),
        # unless z0 gives their states
        if z0 is None:
            Z0 = np.vstack([np.zeros((0, pk.p)), *pk.z0_maps])
            z = np.zeros(Z0.shape[0])
        else:
            z = np.concatenate([np.zeros(0)] + [np.asarray(v, float) for v in z0])
            Z0 = np.zeros((z.size, pk.p))
        e = np.zeros
        frames = FrameRecord(
            frame_at, record, np.ascontiguousarray(errors),
            kernel_array(sensors.channel("quantization", pk.p)),
            e((sensors.delay + 1, pk.p)), bank, Ky1, kernel_array(z), kernel_array(Z0),
            e(max(z.size, 1)), e(pk.p), e(pk.p), e((len(forms), pk.p)), e(pk.m), e(pk.m))
        if self.schedule is not None:  # a scheduled flight computer: its own bank copy
            frames = frames._replace(
                bank=bank._replace(**{k: getattr(bank, k).copy() for k in _BLENDED}),
                Ky1=Ky1.copy(),
                schedule=self.schedule.record(scenario, frame_times, sensors.period, self))
        return frames, np.ascontiguousarray(frame_times[record]), frame_times

    def _exogenous(self, exogenous: Exogenous, t_grid, t_out, method: Tableau
                   ) -> ExogenousRecord:
        """The exogenous functions sampled at every stage time and every recorded time."""
        pk = self.packed
        h = np.diff(t_grid)
        stage_times = t_grid[:-1, None] + method.c[None, :] * h[:, None]  # (steps, S)
        parts = ((exogenous.u, pk.m, "u"), (exogenous.g, pk.m, "g"), (exogenous.eta, pk.h, "eta"))

        def table(times):
            flat = times.ravel()
            columns = [_sample(f, flat, size, name) for f, size, name in parts]
            return np.ascontiguousarray(np.hstack(columns).reshape(times.shape + (-1,)))

        return ExogenousRecord(table(stage_times), table(t_out))

    def result(self, scenario: Scenario, out, recorded: int, diverged: bool, t_end: float,
               trim=None) -> SimulationResult:
        """A :class:`SimulationResult` from the loop's outputs (first ``recorded`` samples);
        ``trim = (x_op, u_op)`` the operating point at t = 0 (default the loop's)."""
        x_trim, u_trim = (self.packed.loop.x_op, self.packed.loop.u_op) if trim is None \
            else trim
        r = slice(0, recorded)
        t = out.t[r]
        observers = {}
        for o, form in enumerate(self.packed.forms):
            nu = out.nu[r, o]
            estimate = nu @ form.W.T if form.W is not None else None
            observers[form.name] = ObserverResult(form.name, out.xhat[r, o], out.ey[r, o], nu,
                                                  estimate)
        if scenario.faults:
            starts = np.array([f.start for f in scenario.faults])
            ends = np.array([f.end for f in scenario.faults])
            active = (t[:, None] >= starts) & (t[:, None] < ends)  # (T, faults)
        else:
            active = np.zeros((t.size, 0), dtype=bool)
        if diverged:
            status = Status.DIVERGED
            message = f"state left the bound ({self.bound_text}) at t = {t_end:.4g} s"
        else:
            status, message = Status.COMPLETED, ""
        return SimulationResult(t, out.x[r], x_trim, out.y[r], out.uc[r],
                                out.u[r], active, observers, status, message, float(t_end),
                                scenario, self.packed.state_names, self.packed.input_names,
                                u_trim)

    def failed(self, scenario: Scenario, exc: BaseException) -> SimulationResult:
        pk = self.packed
        return SimulationResult(
            np.zeros(0), np.zeros((0, pk.n)), pk.loop.x_op, np.zeros((0, pk.p)),
            np.zeros((0, pk.m)), np.zeros((0, pk.m)), np.zeros((0, 0), dtype=bool), {},
            Status.FAILED, f"{type(exc).__name__}: {exc}", 0.0, scenario, pk.state_names,
            pk.input_names)

    def run_reference(self, scenario: Scenario, method: str = "Radau", rtol: float = 1e-10,
                      atol: float = 1e-12, times=None) -> SimulationResult:
        """The same closed loop by ``scipy.integrate.solve_ivp`` at tight tolerance, built
        independently of the compiled loop (see :func:`smofdi.simulation.reference.reference_run`).
        """
        from .reference import reference_run

        return reference_run(self, scenario, method=method, rtol=rtol, atol=atol, times=times)


def reconfiguration_record(rc: Reconfiguration, m: int, rate_step: float
                           ) -> ReconfigurationRecord:
    """The compiled loop's record of a reconfiguration (its own scratch)."""
    if rc.lam.size != m:
        raise ValueError(f"the reconfiguration has {rc.lam.size} surfaces, the loop {m}")
    if m > MAX_VARIABLES:
        raise ValueError(f"the loop's allocation solves at most {MAX_VARIABLES} surfaces, the "
                         f"plant has {m}")
    e, k = np.zeros, rc.Bv.shape[0]
    return ReconfigurationRecord(
        float(rc.engage), float(rc.transition), kernel_array(rc.lam), kernel_array(rc.trim),
        kernel_array(rc.K), kernel_array(rc.demand), kernel_array(rc.Bv), kernel_array(rc.H),
        kernel_array(rc.lower), kernel_array(rc.upper), float(rc.epsilon), float(rate_step),
        e(k), e(m), e(m), e(m), e(m), e(m), e(m), e((m, m + 2)), np.zeros(m, np.int64),
        np.zeros(m, np.int64))


_ENTRY_POINTS: dict = {}
#: the bank's arrays a schedule blends (each scheduled run has its own copies)
_BLENDED = ("F", "Bu", "Ky", "Gn", "P2", "rho", "sigma")


def _integrate(args: tuple):
    """:func:`~smofdi.simulation.core.integrate` on ``args``, skipping numba's per-call
    typing where it can.

    numba types every argument of a call in Python when it is a ``NamedTuple`` (about 0.2 us
    a field, ~15 us for the loop's ~80): a tenth of a short run. The argument types depend
    only on the plant kind, on whether there are observers, whether the loop is sampled and
    on the method (every array
    is built here, float64 or int64, C-contiguous, with a fixed number of dimensions), so the
    first call of each such kind goes through the dispatcher, and later ones straight to the
    compiled entry point of the specialisation it chose.
    """
    plant, loop, bank, frames, path, method = args[0], args[1], args[4], args[5], args[6], args[8]
    key = (type(plant), bank is None, frames is None,
           frames is None or frames.schedule is None, loop.ftc is None, path is None,
           type(method))
    entry = _ENTRY_POINTS.get(key)
    if entry is not None:
        return entry(*args)
    result = integrate(*args)
    compiled = integrate.overloads.get(tuple(integrate.typeof_pyval(a) for a in args))
    if compiled is not None:
        _ENTRY_POINTS[key] = compiled.entry_point
    return result


def _sample(function: Callable | None, times: np.ndarray, size: int, name: str) -> np.ndarray:
    if function is None:
        return np.zeros((times.size, size))
    values = np.array([np.broadcast_to(np.asarray(function(t), float), (size,)) for t in times])
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name}(t) returned a non-finite value")
    return values.reshape(times.size, size)


# ------------------------------------------------------------------ scenario records
@functools.lru_cache(maxsize=4096)
def fault_record_of(faults: tuple[Fault, ...]):
    """The fault record of a scenario's faults, built once per distinct value (campaigns
    repeat the same few)."""
    return fault_record(faults)


@functools.lru_cache(maxsize=1024)
def reference_record(maneuver: Maneuver, state_names: tuple[str, ...]) -> ReferenceRecord:
    return ReferenceRecord(*maneuver.arrays(state_names))


@functools.lru_cache(maxsize=1024)
def uncertainty_record(uncertainty: Uncertainty) -> UncertaintyRecord:
    return UncertaintyRecord(np.array(uncertainty.amplitude), np.array(uncertainty.frequency),
                             np.array(uncertainty.phase))


_THREAD = threading.local()


@functools.lru_cache(maxsize=16)
def _no_outputs(n: int, m: int, p: int):
    """Outputs of no samples (a plant path records none)."""
    return outputs(0, n, m, p, 0)


def _buffers(pk: PackedLoop, plant, observers: int, ns: int, method: Tableau,
             estimates: bool = True):
    """This thread's loop buffers for these sizes and plant kind (the loop overwrites them
    each run)."""
    cache = getattr(_THREAD, "buffers", None)
    if cache is None:
        cache = _THREAD.buffers = {}
    key = (type(plant), type(pk.plant), pk.n, pk.m, pk.p, pk.h, observers, ns,
           method.A.shape[0], method.P.shape[1], estimates)
    if key not in cache:
        cache[key] = buffers(pk.n, pk.m, pk.p, pk.h, observers, ns, method.A.shape[0],
                             method.P.shape[1], plant_scratch(plant), plant_scratch(pk.plant),
                             estimates)
    return cache[key]


# ------------------------------------------------------------------ the HSV
def term_table(table) -> TermTable:
    """The grouped polynomials of a :class:`~smofdi.models.aero.PolynomialTable` as the
    compiled loop reads them."""
    t = table.grouped
    return TermTable(kernel_array(t.poly), kernel_array(t.degree_count, np.int64),
                     kernel_array(t.index, np.int64))


def hsv_plant(model: HSVModel) -> HSVPlant | TrajectoryHSVPlant:
    """The compiled record of ``model`` (its table at the cruise Mach number); a model moved
    by :meth:`HSVModel.at` (rates scaled) flies as a one-row trajectory plant."""
    table = term_table(model.flight_table)
    if model.params[P_RATE] != 1.0:
        return TrajectoryHSVPlant(kernel_array(model.params[None, :]), 0.0, 1.0, table)
    return HSVPlant(kernel_array(model.params), table)


@dataclass(frozen=True)
class Simulator(ClosedLoopRunner):
    """The nonlinear HSV of eqs. (1)-(3) + LQR + faults + uncertainty (+ noise) + observers.

    Attributes
    ----------
    model : HSVModel
    trim : TrimPoint
    K : (4, 6) ndarray  LQR gain on the deviation from trim
    C : (p, 6) ndarray  measurement matrix (default the paper's [I4 0])
    D : (6, h) ndarray  uncertainty distribution (default the paper's 0.1 e4)
    observers : tuple of Observer
    limits : ActuatorLimits
    bound : (6,) ndarray  divergence bound on the deviation from trim
    schedule : a :class:`smofdi.schedule.FlightSchedule` (the flight computer's trim, gain
        and observers blended over an envelope grid, by frames) or ``None``

    A scenario with a ``trajectory`` flies it: the plant's speed, dynamic pressure, gravity
    and Mach number follow the trajectory (:class:`~smofdi.simulation.plants.
    TrajectoryHSVPlant`, tabulated every :data:`TRAJECTORY_STEP` s); the flight computer
    stays at its design point unless it is scheduled.
    """

    model: HSVModel
    trim: TrimPoint
    K: np.ndarray
    C: np.ndarray = field(default_factory=lambda: PAPER_C.copy())
    D: np.ndarray = field(default_factory=lambda: PAPER_D.copy())
    observers: tuple = ()
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    bound: np.ndarray = field(default_factory=lambda: DEFAULT_BOUND.copy())
    schedule: object = None
    packed: PackedLoop = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "observers", tuple(self.observers))
        object.__setattr__(self, "bound", np.asarray(self.bound, float))
        lim = self.limits
        packed = pack_loop(
            hsv_plant(self.model), x_op=self.trim.x, u_op=self.trim.u, K=self.K, C=self.C,
            D=self.D, bound=self.bound,
            actuators=ActuatorRecord(float(lim.position), float(lim.position), float(lim.rate),
                                     float(lim.time_constant)),
            observers=self.observers, state_names=STATE_NAMES, input_names=INPUT_NAMES)
        for name in ("K", "C", "D"):
            object.__setattr__(self, name, getattr(packed.loop, name))
        object.__setattr__(self, "packed", packed)

    def with_model(self, model: HSVModel) -> Simulator:
        """The same loop and observers around another plant (a dispersed model of the same
        vehicle: same state layout); the observers are not re-validated or re-packed."""
        if not isinstance(model, HSVModel):
            raise ValueError(f"with_model needs an HSVModel, got {type(model).__name__}")
        other = copy.copy(self)
        object.__setattr__(other, "model", model)
        if model.flight_table is self.model.flight_table:  # only the parameters differ
            plant = self.packed.plant._replace(params=kernel_array(model.params))
        else:
            plant = hsv_plant(model)
        object.__setattr__(other, "packed", self.packed.with_plant(plant))
        return other

    def dynamics(self, t, x, u):
        return self.model.dynamics(t, x, u)

    def check(self, scenario: Scenario) -> None:
        super().check(scenario)
        if scenario.trajectory is not None:
            scenario.trajectory.check(self.model.aero, self.model.condition.atmosphere)

    def run_faults(self, scenario: Scenario) -> tuple[Fault, ...]:
        """Along a trajectory the trim moves, so a stuck value given from the trim holds the
        surface at that value from the trim of the flight condition at the fault's onset:
        the plant's own trim there, from its trim table (:func:`smofdi.models.envelope.
        trim_table`, the scheduled flight computer's when it has one; within 7.1e-4 rad of
        the exact trim, 1.2e-4 rad median)."""
        if scenario.trajectory is None:
            return scenario.faults
        table = self.schedule.trims if self.schedule is not None else trim_table(self.model)
        faults = []
        for fault in scenario.faults:
            if isinstance(fault, Stuck) and not fault.absolute:
                _, u_op = table.operating_points(*scenario.trajectory.at(fault.start))
                fault = replace(fault, absolute=True,
                                value=fault.value + float(u_op[0, fault.actuator - 1]))
            faults.append(fault)
        return tuple(faults)

    def run_plant(self, scenario: Scenario) -> tuple:
        if scenario.trajectory is None:
            return self.packed.plant
        return trajectory_plant(self.model, scenario.trajectory, scenario.duration)

    def dynamics_of(self, scenario: Scenario) -> Callable:
        """Along a trajectory, eq. (1) with the parameters computed at each ``t`` itself
        (not the loop's interpolated table)."""
        if scenario.trajectory is None:
            return self.dynamics
        model, trajectory = self.model, scenario.trajectory
        table = model.table.grouped
        scratch = rhs_scratch(table)

        def dynamics(t, x, u):
            mach, altitude = trajectory.at(t)
            out = np.empty(N_STATES)
            params = model.parameters_at(mach, altitude)[0]
            hsv_rhs_scaled(np.asarray(x, float), np.asarray(u, float), params, table, scratch,
                           out, params[P_RATE])
            return out
        return dynamics


#: [s] spacing of the parameter table of a plant flying a trajectory
TRAJECTORY_STEP = 0.02


_TRAJECTORY_PLANTS: dict = {}


def _trajectory_table(model: HSVModel, trajectory, duration: float) -> TrajectoryHSVPlant:
    count = int(math.ceil(duration / TRAJECTORY_STEP)) + 1
    mach, altitude = trajectory.at(np.arange(count) * TRAJECTORY_STEP)
    return TrajectoryHSVPlant(kernel_array(model.parameters_at(mach, altitude)), 0.0,
                              TRAJECTORY_STEP, term_table(model.table))


def trajectory_plant(model: HSVModel, trajectory, duration: float) -> TrajectoryHSVPlant:
    """The compiled record of ``model`` flying ``trajectory`` for ``duration`` s (built once
    per model, trajectory and duration: campaign runs share a few)."""
    key = (id(model.table), model.params.tobytes(), trajectory, float(duration))
    plant = _TRAJECTORY_PLANTS.get(key)
    if plant is None:
        if len(_TRAJECTORY_PLANTS) >= 256:
            _TRAJECTORY_PLANTS.pop(next(iter(_TRAJECTORY_PLANTS)))
        plant = _TRAJECTORY_PLANTS[key] = _trajectory_table(model, trajectory, float(duration))
    return plant
