"""The closed-loop simulation engine: checked entry points around the compiled kernel.

``Simulator`` couples the nonlinear plant, the LQR law ``u_c = -K (x - x_trim)``, the faults
of eq. (5), the uncertainty ``D eta`` and any number of observers. ``run`` integrates with
fixed-step RK4 or DOP853 (steps land on every fault and manoeuvre time); ``run_batch`` runs many
scenarios on several cores (the kernel releases the GIL); ``run_reference`` integrates the
same closed loop with scipy's ``solve_ivp`` at tight tolerance, assembled in plain Python from
the public model and fault objects, for checking.
"""

from __future__ import annotations

import copy
import functools
import itertools
import math
import os
import threading
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from .._validation import as_matrix
from ..faults import ActuatorLimits, fault_arrays
from ..models.hsv import N_INPUTS, N_STATES, HSVModel
from ..models.linearize import PAPER_C, PAPER_D
from ..models.trim import TrimPoint
from ..observers.base import Observer, ObserverForm, pack_observers
from .kernel import (
    DOP853_ROWS,
    RK4_ROWS,
    STATUS_DIVERGED,
    buffers,
    run_kernel,
    run_kernel_dop853,
)
from .results import SimulationResult, Status, assemble_result
from .scenario import Scenario, Uncertainty

__all__ = ["Simulator", "DEFAULT_BOUND"]

#: A run has diverged when a deviation from trim exceeds this: rates 5 rad/s, angles 60 deg.
DEFAULT_BOUND = np.array([5.0, 5.0, 5.0] + [math.radians(60.0)] * 3)


class BatchRunner:
    """``run_batch`` for anything with ``run(scenario)`` and ``failed(scenario, exc)``."""

    def run_batch(self, scenarios: Iterable[Scenario], workers: int | None = None
                  ) -> list[SimulationResult]:
        """Run many scenarios on ``workers`` threads (default: all cores).

        A run that raises is returned with status ``failed`` and the reason; the others
        complete. The compiled kernels release the GIL, so threads run in parallel.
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
        n = len(scenario.initial_state)
        p = self.C.shape[0]
        m = self.K.shape[0]
        return SimulationResult(
            np.zeros(0), np.zeros((0, n)), np.zeros(n), np.zeros((0, p)),
            np.zeros((0, m)), np.zeros((0, m)), np.zeros((0, 0), dtype=bool), {},
            Status.FAILED, f"{type(exc).__name__}: {exc}", 0.0, scenario)


@dataclass(frozen=True)
class Simulator(BatchRunner):
    """Plant + LQR + faults + uncertainty (+ noise) + observers.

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
    """

    model: HSVModel
    trim: TrimPoint
    K: np.ndarray
    C: np.ndarray = field(default_factory=lambda: PAPER_C.copy())
    D: np.ndarray = field(default_factory=lambda: PAPER_D.copy())
    observers: tuple = ()
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    bound: np.ndarray = field(default_factory=lambda: DEFAULT_BOUND.copy())

    def __post_init__(self):
        object.__setattr__(self, "K", _kernel_array(as_matrix("K", self.K, (N_INPUTS, N_STATES))))
        object.__setattr__(self, "C", _kernel_array(as_matrix("C", self.C, (None, N_STATES))))
        object.__setattr__(self, "D", _kernel_array(as_matrix("D", self.D, (N_STATES, None))))
        object.__setattr__(self, "observers", tuple(self.observers))
        forms = []
        for observer in self.observers:
            if not isinstance(observer, Observer):
                raise ValueError(f"{observer!r} is not an observer: it needs a name and "
                                 f"observer_form()")
            form = observer.observer_form()
            self._check_form(form)
            forms.append(form)
        names = [f.name for f in forms]
        if len(set(names)) != len(names):
            raise ValueError(f"observer names must be unique, got {names}")
        object.__setattr__(self, "_forms", tuple(forms))
        object.__setattr__(self, "_packed", self._pack())
        from ..design.smo import step_limit

        object.__setattr__(self, "_max_step",
                           min([step_limit(f) for f in forms], default=np.inf))
        # observers start from the first measurement: z(0) = Hz^+ (C^+ - Hy) y(0)
        object.__setattr__(self, "_z0", tuple(
            np.linalg.pinv(f.Hz) @ (np.linalg.pinv(f.C) - f.Hy) for f in forms))

    def with_model(self, model: HSVModel) -> Simulator:
        """The same loop and observers around another plant (a dispersed model of the same
        vehicle: same state layout); the observers are not re-validated or re-packed."""
        if not isinstance(model, HSVModel):
            raise ValueError(f"with_model needs an HSVModel, got {type(model).__name__}")
        other = copy.copy(self)
        object.__setattr__(other, "model", model)
        if model.flight_table is self.model.flight_table:  # only the parameters differ
            packed = {**self._packed, "plant_static": (
                (_kernel_array(model.params),) + self._packed["plant_static"][1:])}
        else:
            packed = other._pack()
        object.__setattr__(other, "_packed", packed)
        return other

    # ------------------------------------------------------------------ packing
    def _check_form(self, form: ObserverForm) -> None:
        p = self.C.shape[0]
        nz = form.nz
        expected = {"F": (nz, nz), "Bu": (nz, N_INPUTS), "Ky": (nz, p), "Gn": (nz, p),
                    "Hz": (N_STATES, nz), "Hy": (N_STATES, p), "C": (p, N_STATES), "P2": (p, p)}
        for name, shape in expected.items():
            value = getattr(form, name)
            if value.shape != shape:
                raise ValueError(f"observer {form.name!r}: {name} must have shape {shape}, got "
                                 f"{value.shape}")

    def _pack(self):
        t = self.model.flight_table
        return {
            "plant_static": tuple(_kernel_array(a) for a in (
                self.model.params, t.poly, t.group_channel, t.group_index,
                np.asarray(self.trim.x, float), np.asarray(self.trim.u, float), self.D)),
            "obs": pack_observers(self._forms, N_STATES, N_INPUTS, self.C.shape[0]),
        }

    def _arrays(self, scenario: Scenario):
        h = self.D.shape[1]
        unc = scenario.uncertainty
        if len(unc.amplitude) != h:
            raise ValueError(f"scenario uncertainty has {len(unc.amplitude)} channels but D has "
                             f"{h} columns")
        plant = self._packed["plant_static"] + _scenario_arrays(unc)
        lim = self.limits
        faults = _scenario_arrays(scenario.faults) + (
            float(lim.position), float(lim.rate), float(lim.time_constant))
        ctrl = (self.K, self.C) + _scenario_arrays(scenario.maneuver)
        return plant, faults, ctrl

    def _noise(self, scenario: Scenario, steps: int) -> np.ndarray:
        p = self.C.shape[0]
        if scenario.noise_std is None:
            return np.zeros((max(steps, 1), p))
        std = np.asarray(scenario.noise_std, dtype=float)
        if std.size != p:
            raise ValueError(f"noise_std needs {p} entries (one per output), got {std.size}")
        rng = np.random.default_rng(scenario.seed)
        return rng.standard_normal((max(steps, 1), p)) * std

    @property
    def max_step(self) -> float:
        """The largest step the observers allow (see :func:`smofdi.design.smo.step_limit`);
        :meth:`run` shortens a scenario's ``dt`` to it."""
        return self._max_step

    def initial_state(self, scenario: Scenario) -> np.ndarray:
        """Plant at trim + the scenario's deviation; observers start from the first
        measurement (``x_hat(0) = C^+ y(0)``: measured states known, the others at trim)."""
        deviation = np.asarray(scenario.initial_state, float)
        parts = [np.asarray(self.trim.x, float) + deviation]
        if self.limits.time_constant > 0:
            parts.append(np.zeros(N_INPUTS))
        y0 = self.C @ deviation
        parts.extend(z0 @ y0 for z0 in self._z0)
        return np.concatenate(parts)

    # ------------------------------------------------------------------ running
    def run(self, scenario: Scenario) -> SimulationResult:
        """Integrate one scenario in the compiled kernel (``scenario.method``: RK4 or
        DOP853)."""
        t_grid = scenario.time_grid(self.max_step)
        steps = t_grid.size - 1
        if scenario.method == "rk4":
            every = int(scenario.record_every)
            count = steps // every + 2
        else:
            t_out = scenario.output_times(t_grid)
            count = t_out.size
        no = len(self._forms)
        p = self.C.shape[0]
        out_t = np.empty(count)
        out_x = np.empty((count, N_STATES))
        out_uc, out_u = np.empty((count, N_INPUTS)), np.empty((count, N_INPUTS))
        out_y = np.empty((count, p))
        out_xhat = np.empty((count, no, N_STATES))
        out_nu, out_ey = np.empty((count, no, p)), np.empty((count, no, p))
        outputs = (out_t, out_x, out_uc, out_u, out_y, out_xhat, out_nu, out_ey)
        plant, faults, ctrl = self._arrays(scenario)
        obs = self._packed["obs"] if no else None  # None compiles an observer-free loop
        s0, noise = self.initial_state(scenario), self._noise(scenario, steps)
        rows = RK4_ROWS if scenario.method == "rk4" else DOP853_ROWS
        bufs = _scratch(p, self.D.shape[1], no, s0.size, rows)
        if scenario.method == "rk4":
            status, recorded, t_end = run_kernel(
                t_grid, s0, noise, plant, faults, ctrl, obs, self.bound, every, bufs, *outputs)
        else:
            restart = scenario.restarts(t_grid)
            status, recorded, t_end = run_kernel_dop853(
                t_grid, restart, s0, noise, plant, faults, ctrl, obs, self.bound, t_out, bufs,
                *outputs)
        r = slice(0, recorded)
        return self._result(scenario, out_t[r], out_x[r], out_y[r], out_uc[r], out_u[r],
                            out_xhat[r], out_nu[r], out_ey[r], status, t_end)

    def _result(self, scenario, t, x, y, uc, u, xhat, nu, ey, status, t_end):
        return assemble_result(scenario, self._forms, t, x, self.trim.x, y, uc, u, xhat, nu, ey,
                               status == STATUS_DIVERGED, t_end,
                               f"non-finite or a deviation beyond {self.bound.tolist()}")

    # ------------------------------------------------------------------ reference mode
    def run_reference(self, scenario: Scenario, method: str = "Radau", rtol: float = 1e-10,
                      atol: float = 1e-12, times: Sequence[float] | None = None
                      ) -> SimulationResult:
        """The same closed loop by ``scipy.integrate.solve_ivp`` at tight tolerance.

        Built independently of the kernel: the plant is :meth:`HSVModel.dynamics`, the faults
        act through their own ``effect`` methods, the integration restarts at every
        breakpoint. Signals are reported at ``times`` (default: the engine's recorded grid).
        """
        model: HSVModel = self.model
        x_trim, u_trim = np.asarray(self.trim.x, float), np.asarray(self.trim.u, float)
        grid = scenario.time_grid(self.max_step)
        noise = self._noise(scenario, grid.size - 1)
        times = scenario.output_times(grid) if times is None else np.asarray(times, float)
        lim = self.limits
        unc = scenario.uncertainty
        comps = scenario.maneuver.components
        forms = self._forms
        n_act = N_INPUTS if lim.time_constant > 0 else 0

        def reference_state(t):
            xref = np.zeros(N_STATES)
            for c in comps:
                dt = t - c.start
                if dt < 0:
                    continue
                j = model.state_names.index(c.state)
                if c.kind == "doublet":
                    xref[j] += c.amplitude if dt < c.width else (-c.amplitude if dt < 2 * c.width
                                                                 else 0.0)
                else:
                    xref[j] += c.amplitude * math.sin(2 * math.pi * c.frequency * dt)
            return xref

        def signals(t, tm, s):
            x = s[:N_STATES]
            xt = x - x_trim
            uc = -self.K @ (xt - reference_state(t))
            position = s[N_STATES:N_STATES + n_act] if n_act else uc
            lam, f = np.ones(N_INPUTS), np.zeros(N_INPUTS)
            for fault in scenario.faults:
                if fault.active(tm):
                    i = fault.actuator - 1
                    lam[i], f[i] = fault.apply(lam[i], f[i], t, u_trim[i], lim.position)
            u_abs = np.clip(u_trim + lam * position + f, -lim.position, lim.position)
            k = min(np.searchsorted(grid, tm, side="right") - 1, noise.shape[0] - 1)
            y = self.C @ xt + noise[k]
            return xt, uc, u_abs, y

        def rhs(t, s, tm):
            xt, uc, u_abs, y = signals(t, tm, s)
            eta = np.array(unc.amplitude) * np.sin(np.array(unc.frequency) * t
                                                   + np.array(unc.phase))
            parts = [model.dynamics(t, s[:N_STATES], u_abs) + self.D @ eta]
            if n_act:
                a = s[N_STATES:N_STATES + n_act]
                parts.append(np.clip((uc - a) / lim.time_constant, -lim.rate, lim.rate))
            offset = N_STATES + n_act
            for form in forms:
                z = s[offset:offset + form.nz]
                parts.append(_observer_derivative(form, z, uc, y))
                offset += form.nz
            return np.concatenate(parts)

        # Integration pieces: between breakpoints, and between noise samples when there is
        # noise (it is held constant over each engine step).
        cuts = grid if scenario.noise_std is not None else scenario.breakpoints()
        s = self.initial_state(scenario)
        pieces_t, pieces_s = [], []
        status, t_end = Status.COMPLETED, float(grid[-1])
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            tm = 0.5 * (a + b)
            inside = times[(times >= a) & (times < b)] if b < grid[-1] else \
                times[(times >= a) & (times <= b)]
            solution = solve_ivp(rhs, (a, b), s, method=method, rtol=rtol, atol=atol,
                                 dense_output=True, args=(tm,))
            if solution.status < 0 or not np.all(np.isfinite(solution.y[:, -1])):
                status, t_end = Status.DIVERGED, float(solution.t[-1])
                break
            if inside.size:
                pieces_t.append(inside)
                pieces_s.append(solution.sol(inside).T)
            s = solution.y[:, -1]
            if np.any(np.abs(s[:N_STATES] - x_trim) > self.bound):
                status, t_end = Status.DIVERGED, float(b)
                break
        t = np.concatenate(pieces_t) if pieces_t else np.zeros(0)
        S = np.concatenate(pieces_s) if pieces_s else np.zeros((0, s.size))
        rows = [signals(ti, _midpoint(grid, ti), si) for ti, si in zip(t, S, strict=True)]
        uc = np.array([r[1] for r in rows]).reshape(-1, N_INPUTS)
        u = np.array([r[2] - u_trim for r in rows]).reshape(-1, N_INPUTS)
        y = np.array([r[3] for r in rows]).reshape(-1, self.C.shape[0])
        no, p = len(forms), self.C.shape[0]
        xhat, nu, ey = np.zeros((t.size, no, N_STATES)), np.zeros((t.size, no, p)), \
            np.zeros((t.size, no, p))
        offset = N_STATES + n_act
        for o, form in enumerate(forms):
            for k in range(t.size):
                z = S[k, offset:offset + form.nz]
                xhat[k, o], ey[k, o], nu[k, o] = _observer_outputs(form, z, y[k])
            offset += form.nz
        code = STATUS_DIVERGED if status is Status.DIVERGED else 0
        return self._result(scenario, t, S[:, :N_STATES], y, uc, u, xhat, nu, ey, code, t_end)


_THREAD = threading.local()


@functools.lru_cache(maxsize=4096)
def _scenario_arrays(part) -> tuple:
    """Kernel arrays of a frozen scenario part (uncertainty, faults or manoeuvre), built once
    per distinct value: campaigns repeat the same few."""
    if isinstance(part, Uncertainty):
        return (np.array(part.amplitude), np.array(part.frequency), np.array(part.phase))
    if isinstance(part, tuple):
        fa = fault_arrays(part)
        return (fa["kind"], fa["actuator"], fa["start"], fa["end"], fa["p1"], fa["p2"])
    return part.arrays()


def _kernel_array(a: np.ndarray) -> np.ndarray:
    """``a`` as a writeable C-contiguous array (a copy only when needed): numba compiles a
    kernel per array type, and read-only is a type of its own, so every run must pass the
    same kind (a read-only gain would cost a second ~40 s compile)."""
    return np.require(a, requirements=["C", "W"])


def _scratch(p: int, h: int, no: int, ns: int, rows: int) -> tuple:
    """This thread's kernel buffers for these sizes (the kernels overwrite them each run)."""
    cache = getattr(_THREAD, "buffers", None)
    if cache is None:
        cache = _THREAD.buffers = {}
    key = (p, h, no, ns, rows)
    if key not in cache:
        cache[key] = buffers(N_STATES, N_INPUTS, p, h, no, ns, rows)
    return cache[key]


def _midpoint(grid: np.ndarray, t: float) -> float:
    """Midpoint of the step a sample at ``t`` belongs to: the one it starts, within the
    kernels' tolerance of 1e-9 steps (``t`` may be off a step time by rounding)."""
    tolerance = 1e-9 * np.min(np.diff(grid))
    k = min(max(np.searchsorted(grid, t + tolerance, side="right") - 1, 0), grid.size - 2)
    return 0.5 * (grid[k] + grid[k + 1])


def _observer_outputs(form: ObserverForm, z, y):
    xhat = form.Hz @ z + form.Hy @ y
    e_y = y - form.C @ xhat
    w = form.P2 @ e_y
    nu = form.rho * w / (np.linalg.norm(w) + form.sigma) if form.rho > 0 else np.zeros_like(w)
    return xhat, e_y, nu


def _observer_derivative(form: ObserverForm, z, uc, y):
    _, _, nu = _observer_outputs(form, z, y)
    return form.F @ z + form.Bu @ uc + form.Ky @ y + form.Gn @ nu
