"""What one run simulates: duration, step, faults, initial state, uncertainty, sensors,
manoeuvre. Frozen and validated on construction."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numba
import numpy as np

from ..faults import Fault
from ..models.trajectory import Trajectory
from .sensors import Sensors, frame_times

__all__ = ["Scenario", "Uncertainty", "ManeuverComponent", "Maneuver", "MANEUVERS",
           "maneuver"]

#: manoeuvre component codes read by the compiled loop
DOUBLET, SINE = 0, 1
#: integration methods of the simulation engine (tableaus of smofdi.simulation.tableaus)
METHODS = ("rk4", "dop853")


@dataclass(frozen=True)
class Uncertainty:
    """``eta_k(t) = amplitude_k sin(frequency_k t + phase_k)`` entering through ``D``, eq. (4).

    The default is the paper's ``eta = 0.01 sin(t)``; ``frequency`` is in rad/s.
    """

    amplitude: tuple[float, ...] = (0.01,)
    frequency: tuple[float, ...] = (1.0,)
    phase: tuple[float, ...] = (0.0,)

    def __post_init__(self):
        sizes = {len(self.amplitude), len(self.frequency), len(self.phase)}
        if len(sizes) != 1:
            raise ValueError("uncertainty amplitude, frequency and phase need the same length")
        for name in ("amplitude", "frequency", "phase"):
            values = tuple(float(v) for v in getattr(self, name))
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"uncertainty {name} must be finite")
            object.__setattr__(self, name, values)

    @classmethod
    def none(cls, channels: int = 1) -> Uncertainty:
        return cls((0.0,) * channels, (0.0,) * channels, (0.0,) * channels)


@dataclass(frozen=True)
class ManeuverComponent:
    """One reference signal on a state deviation tracked by the LQR loop; ``state`` is the
    name of a plant state (checked by the simulator that runs it).

    ``kind="doublet"``: ``+amplitude`` on ``[start, start+width)``, ``-amplitude`` on the next
    ``width``; ``kind="sine"``: ``amplitude sin(2 pi frequency (t - start))`` for ``t >= start``.
    """

    kind: str
    state: str
    amplitude: float
    start: float = 0.0
    width: float = 1.0
    frequency: float = 0.5

    def __post_init__(self):
        if self.kind not in ("doublet", "sine"):
            raise ValueError(f"manoeuvre kind must be 'doublet' or 'sine', got {self.kind!r}")
        if not isinstance(self.state, str) or not self.state:
            raise ValueError(f"manoeuvre state must be a state name, got {self.state!r}")
        for name in ("amplitude", "start", "width", "frequency"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"manoeuvre {name} must be finite")
        if self.width <= 0 or self.frequency <= 0 or self.start < 0:
            raise ValueError("manoeuvre width and frequency must be positive, start >= 0")

    @property
    def switch_times(self) -> tuple[float, ...]:
        if self.kind == "doublet":
            return (self.start, self.start + self.width, self.start + 2 * self.width)
        return (self.start,)


@dataclass(frozen=True)
class Maneuver:
    """A named sum of reference components (attitude commands tracked by the LQR loop)."""

    name: str
    components: tuple[ManeuverComponent, ...] = ()

    def arrays(self, state_names: tuple[str, ...]) -> tuple[np.ndarray, ...]:
        """Kind codes, state indices into ``state_names``, amplitudes, starts, and widths or
        frequencies, one entry per component."""
        c = self.components
        return (
            np.array([DOUBLET if k.kind == "doublet" else SINE for k in c], dtype=np.int64),
            np.array([state_names.index(k.state) for k in c], dtype=np.int64),
            np.array([k.amplitude for k in c], dtype=float),
            np.array([k.start for k in c], dtype=float),
            np.array([k.width if k.kind == "doublet" else k.frequency for k in c], dtype=float),
        )

    def scaled(self, factor: float) -> Maneuver:
        """The same manoeuvre with every amplitude times ``factor`` (named ``NAME x
        FACTOR``)."""
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"a manoeuvre's scale must be a positive number, got {factor!r}")
        return Maneuver(f"{self.name} x{factor:g}", tuple(
            replace(k, amplitude=k.amplitude * factor) for k in self.components))


_DEG = math.pi / 180.0
#: the most integration steps a scenario may ask for (80 MB per state of the time grid),
#: and the most samples it may record (each holds every observer's signals)
MAX_STEPS = 10_000_000
MAX_SAMPLES = 1_000_000
MANEUVERS: dict[str, Maneuver] = {
    "none": Maneuver("none"),
    # repeated angle-of-attack and sideslip doublets through the fault window
    "doublet": Maneuver("doublet", tuple(
        ManeuverComponent("doublet", state, 0.5 * _DEG, start=t0, width=0.5)
        for t0 in (1.0, 3.0, 5.0, 7.0, 9.0, 11.0, 13.0, 15.0, 17.0)
        for state in ("alpha",)
    ) + tuple(
        ManeuverComponent("doublet", "beta", 0.3 * _DEG, start=t0 + 1.0, width=0.5)
        for t0 in (1.0, 3.0, 5.0, 7.0, 9.0, 11.0, 13.0, 15.0, 17.0)
    )),
    # a sum of sines on alpha, beta and gamma_v (incommensurate frequencies)
    "sines": Maneuver("sines", (
        ManeuverComponent("sine", "alpha", 0.4 * _DEG, frequency=0.31),
        ManeuverComponent("sine", "alpha", 0.2 * _DEG, frequency=0.73),
        ManeuverComponent("sine", "beta", 0.3 * _DEG, frequency=0.47),
        ManeuverComponent("sine", "gamma_v", 0.5 * _DEG, frequency=0.23),
    )),
}


def maneuver(name: str | Maneuver | None) -> Maneuver:
    """A shipped manoeuvre by name (``none``, ``doublet``, ``sines``) or the object itself."""
    if name is None:
        return MANEUVERS["none"]
    if isinstance(name, Maneuver):
        return name
    try:
        return MANEUVERS[name]
    except KeyError:
        raise ValueError(f"unknown manoeuvre {name!r}; choose one of {sorted(MANEUVERS)}") from None


@numba.njit(cache=True)
def _uniform_pieces(points, dt):  # pragma: no cover
    """Uniform steps of at most ``dt`` between consecutive ``points``, landing on each."""
    counts = np.empty(points.size - 1, dtype=np.int64)
    for k in range(points.size - 1):
        counts[k] = max(1, math.ceil((points[k + 1] - points[k]) / dt - 1e-9))
    grid = np.empty(counts.sum() + 1)
    grid[0] = points[0]
    i = 1
    for k in range(points.size - 1):
        a, b = points[k], points[k + 1]
        for j in range(1, counts[k]):
            grid[i] = a + (b - a) * (j / counts[k])
            i += 1
        grid[i] = b  # the breakpoint exactly
        i += 1
    return grid


def _graded_pieces(points, dt: float, first: float, growth: float) -> np.ndarray:
    """Steps between consecutive ``points`` that start at ``first`` after each point and
    grow by ``growth`` per step up to ``dt``, then stay uniform at most ``dt``, landing on
    each point: a graded mesh for the fast transients a breakpoint excites (a fault's onset
    or end, a manoeuvre's switch), long steps where the motion is smooth."""
    grid = [float(points[0])]
    for a, b in zip(points[:-1], points[1:], strict=True):
        t, h = float(a), min(first, dt)
        while h < dt and b - t > 2.0 * h:  # the graded part, never a sliver before b
            t += h
            grid.append(t)
            h = min(h * growth, dt)
        count = max(1, math.ceil((b - t) / min(max(h, first), dt) - 1e-9))
        grid.extend(t + (b - t) * (j / count) for j in range(1, count))
        grid.append(float(b))  # the breakpoint exactly
    return np.array(grid)


@dataclass(frozen=True)
class Scenario:
    """One simulated flight.

    Attributes
    ----------
    duration : float  [s]
    dt : float  largest integration step [s]; steps land exactly on fault and manoeuvre times,
        and a simulator shortens it to its observers' chattering-free step
    faults : tuple of Fault
    initial_state : (n,) or None  deviation of the plant from its operating point at t = 0
        (``None``: none; the simulator checks the length against its plant)
    uncertainty : Uncertainty  (through the simulator's D matrix)
    sensors : Sensors or None  sampled, noisy measurements and the flight computer's frame
        (:class:`smofdi.simulation.sensors.Sensors`); ``None``: the paper's ideal continuous
        measurement ``y = C x``
    seed : int  seed of the sensor noise (drawn per frame)
    maneuver : Maneuver
    record_every : int  keep every k-th step (the last point is always kept)
    label : str
    method : str  ``"rk4"`` (classical Runge-Kutta, the default) or ``"dop853"``
        (Dormand-Prince order 8: far longer steps for the same accuracy on a smooth loop;
        with observers their step rule still bounds ``dt``)
    output_dt : float or None  with ``"dop853"``, record on the uniform grid
        ``0, output_dt, 2 output_dt, ...`` (and the end) by the method's 7th-order dense
        output, independently of the step; ``None`` records the steps (``record_every``)
    trajectory : Trajectory or None  Mach(t) and altitude(t) the plant flies (``None``: the
        model's fixed condition); a plant without a flight condition refuses it
    first_step : float or None  [s] a graded step grid: after each breakpoint the steps
        start at ``first_step`` and grow by ``step_growth`` per step up to ``dt``, so the
        transient a fault's onset excites gets short steps and the smooth motion long ones
        (``None``: uniform steps between breakpoints)
    step_growth : float  the ratio of consecutive graded steps, more than 1 (1.2)
    record_estimates : bool  record each observer's state estimate ``xhat`` (default); with
        ``False`` the engine neither computes nor keeps it (``xhat`` of shape ``(T, 0)``),
        and records the output errors and injections, which detection reads, as before: a
        campaign's runs without fault-tolerant control, their simulation 5-8 % faster (the
        Radau reference run records the estimates always)
    """

    duration: float = 20.0
    dt: float = 0.005
    faults: tuple[Fault, ...] = ()
    initial_state: tuple[float, ...] | None = None
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    sensors: Sensors | None = None
    seed: int = 0
    maneuver: Maneuver = field(default_factory=lambda: MANEUVERS["none"])
    record_every: int = 1
    label: str = ""
    method: str = "rk4"
    output_dt: float | None = None
    trajectory: Trajectory | None = None
    first_step: float | None = None
    step_growth: float = 1.2
    record_estimates: bool = True

    def __post_init__(self):
        if not isinstance(self.record_estimates, bool):
            raise ValueError(f"record_estimates must be True or False, got "
                             f"{self.record_estimates!r}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be a positive finite time, got {self.duration}")
        if not (math.isfinite(self.dt) and 0 < self.dt <= self.duration):
            raise ValueError(f"dt must be positive and at most the duration, got {self.dt}")
        steps = self.duration / self.dt
        if steps > MAX_STEPS:
            raise ValueError(f"duration {self.duration:g} s at dt {self.dt:g} s makes "
                             f"{steps:.3g} steps, more than {MAX_STEPS:.0e}: lengthen dt or "
                             f"shorten the duration")
        object.__setattr__(self, "faults", tuple(self.faults))
        for fault in self.faults:
            if not isinstance(fault, Fault):
                raise ValueError(f"faults must be Fault objects, got {fault!r}")
        if self.initial_state is not None:
            try:
                x0 = tuple(float(v) for v in self.initial_state)
            except (TypeError, ValueError):
                raise ValueError(f"initial_state must be a sequence of finite numbers, got "
                                 f"{self.initial_state!r}") from None
            if not x0 or not all(math.isfinite(v) for v in x0):
                raise ValueError(f"initial_state must be finite numbers, got "
                                 f"{self.initial_state}")
            object.__setattr__(self, "initial_state", x0)
        if self.sensors is not None:
            if not isinstance(self.sensors, Sensors):
                raise ValueError(f"sensors must be a Sensors object, got {self.sensors!r}")
            self.sensors.check_delay(self.duration)
        object.__setattr__(self, "maneuver", maneuver(self.maneuver))
        if self.trajectory is not None and not isinstance(self.trajectory, Trajectory):
            raise ValueError(f"trajectory must be a Trajectory (smofdi.models.Trajectory or "
                             f"parse_trajectory('T:MACH:ALT,...')), got {self.trajectory!r}")
        if int(self.record_every) < 1:
            raise ValueError("record_every must be a positive integer")
        if self.first_step is not None and not (math.isfinite(self.first_step)
                                                and 0 < self.first_step <= self.dt):
            raise ValueError(f"first_step must be positive and at most dt ({self.dt:g} s), got "
                             f"{self.first_step}")
        if not (math.isfinite(self.step_growth) and self.step_growth > 1.0):
            raise ValueError(f"step_growth must be a finite ratio above 1, got "
                             f"{self.step_growth}")
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; choose one of {METHODS}")
        if self.output_dt is not None:
            if self.method != "dop853":
                raise ValueError("output_dt needs method='dop853' (its dense output); with "
                                 "'rk4' choose the samples with dt and record_every")
            if not (math.isfinite(self.output_dt) and 0 < self.output_dt <= self.duration):
                raise ValueError(f"output_dt must be positive and at most the duration, got "
                                 f"{self.output_dt}")
        interval = self.output_dt if self.output_dt is not None else \
            self.dt * int(self.record_every)
        if self.duration / interval > MAX_SAMPLES:
            raise ValueError(f"recording every {interval:g} s over {self.duration:g} s makes "
                             f"{self.duration / interval:.3g} samples, more than "
                             f"{MAX_SAMPLES:.0e}: record fewer (record_every, output_dt) or "
                             f"shorten the duration")

    def breakpoints(self) -> np.ndarray:
        """Times the step grid must land on: 0, the end, fault and manoeuvre switches."""
        return self._breakpoints.copy()

    @functools.cached_property
    def _breakpoints(self) -> np.ndarray:
        times = {0.0, float(self.duration)}
        for fault in self.faults:
            times.update((fault.start, fault.end))
        for component in self.maneuver.components:
            times.update(component.switch_times)
        return np.array(sorted(t for t in times if 0.0 <= t <= self.duration))

    def output_times(self, grid: np.ndarray) -> np.ndarray:
        """The recorded times for the step grid ``grid`` (see ``record_every``, ``output_dt``)."""
        if self.output_dt is None:
            times = grid[::int(self.record_every)]
        else:
            count = math.floor(self.duration / self.output_dt * (1 + 1e-12))
            times = np.arange(count + 1) * self.output_dt
        if times[-1] < grid[-1] - 1e-12 * self.duration:
            times = np.append(times, grid[-1])
        return times

    @property
    def _grid_points(self) -> np.ndarray:
        """The breakpoints and, with sensors, every frame time."""
        if self.sensors is None:
            return self._breakpoints
        return _grid_points(self._breakpoint_key, self.duration, self.sensors.frame_rate)

    def layout(self, max_step: float = math.inf
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(grid, restarts, frames)``: :meth:`time_grid`, :meth:`restarts` and
        :meth:`frame_steps` at once, computed once per distinct timing (campaign runs share
        a few); the arrays are shared, not to be written."""
        rate = None if self.sensors is None else self.sensors.frame_rate
        return _layout(self._breakpoint_key, min(self.dt, max_step), self.duration, rate,
                       self.first_step, self.step_growth)

    def plant_layout(self, step: float) -> tuple[np.ndarray, np.ndarray]:
        """``(grid, restarts)`` of the plant integrated apart from its observers: uniform
        steps of at most ``step`` between the breakpoints (frames play no part: the sensors
        are the observers' concern), shared like :meth:`layout`'s."""
        grid, restarts, _ = _layout(self._breakpoint_key, min(step, self.duration),
                                    self.duration, None)
        return grid, restarts

    @functools.cached_property
    def _breakpoint_key(self) -> tuple:
        return tuple(self._breakpoints.tolist())

    def time_grid(self, max_step: float = math.inf) -> np.ndarray:
        """Step times: uniform between breakpoints (and frame times, with sensors), or
        graded after each of them (``first_step``), no step longer than ``dt`` (or
        ``max_step``, the observers' step rule, when shorter)."""
        return self.layout(max_step)[0].copy()

    def restarts(self, grid: np.ndarray) -> np.ndarray:
        """For each step of ``grid``, whether it starts on a breakpoint or a frame."""
        return _restart_flags(grid, self._grid_points)

    def frame_steps(self, grid: np.ndarray) -> np.ndarray:
        """For each point of ``grid``, the number of the frame at that time (-1: none)."""
        rate = None if self.sensors is None else self.sensors.frame_rate
        return _frame_steps(grid, self.duration, rate)


@functools.lru_cache(maxsize=256)
def _grid_points(breakpoints: tuple, duration: float, rate: float) -> np.ndarray:
    frames, period = frame_times(duration, rate), 1.0 / rate
    points = np.array(breakpoints)
    after = np.clip(np.searchsorted(points, frames), 0, points.size - 1)
    near = np.abs(points[after] - frames) <= 1e-9 * period
    near |= np.abs(points[np.maximum(after - 1, 0)] - frames) <= 1e-9 * period
    return np.union1d(points, frames[~near])  # a frame on a breakpoint is that point


def _restart_flags(grid: np.ndarray, points: np.ndarray) -> np.ndarray:
    flags = np.zeros(grid.size - 1, dtype=bool)
    flags[np.searchsorted(grid, points[:-1])] = True
    return flags


def _frame_steps(grid: np.ndarray, duration: float, rate: float | None) -> np.ndarray:
    at = np.full(grid.size, -1, dtype=np.int64)
    if rate is not None:
        frames = frame_times(duration, rate)
        at[np.searchsorted(grid, frames - 1e-9 / rate)] = np.arange(frames.size)
    return at


@functools.lru_cache(maxsize=256)
def _layout(breakpoints: tuple, dt: float, duration: float, rate: float | None,
            first_step: float | None = None, growth: float = 1.2):
    points = (np.array(breakpoints) if rate is None
              else _grid_points(breakpoints, duration, rate))
    grid = (_uniform_pieces(points, dt) if first_step is None or first_step >= dt
            else _graded_pieces(points, dt, first_step, growth))
    return grid, _restart_flags(grid, points), _frame_steps(grid, duration, rate)
