"""Across the flight envelope: trims, LQR gains and a TS-fuzzy sliding mode observer bank
on a Mach x altitude grid, blended along a trajectory (the paper's Section 5.2, item 2).

At every vertex ``(Ma_a, H_b)`` of an :class:`EnvelopeGrid` the plant is trimmed, linearised
(eq. (4)) and given its own LQR gain and its own FDI scheme (detector and isolation bank of
Section 3, designed by the LMIs (13)-(14) at that vertex). Between vertices the flight
computer blends them with the membership functions of the scheduling variables, Mach and
altitude (known from air data):

.. math::
    \\mu_{ab}(Ma, H) = \\Lambda_a(Ma)\\, \\Lambda_b(H), \\qquad \\sum_{ab} \\mu_{ab} = 1,
    \\quad \\mu_{ab} \\ge 0

with ``Lambda`` the triangular (hat) functions of the grid, so that at most the four
vertices of the current cell are active and the blend is bilinear. The blended observer
of eq. (10) is

.. math:: \\dot{\\hat x} = \\sum \\mu_v \\left(A_v \\hat x + B_v u_c + L_v e_y + G_v \\nu
          \\right),\\qquad \\nu = \\rho(\\mu) \\frac{P_2(\\mu) e_y}{\\lVert P_2(\\mu) e_y
          \\rVert + \\sigma(\\mu)}

run by frames as the blend of the vertices' exact discretisations (equal to the local
observer at a vertex), together with the blended gain ``K(mu)`` and the operating point
of a finer trim table (:class:`TrimTable`; :func:`smofdi.simulation.core.apply_schedule`).

**Stability of the blend.** The linear part of the error dynamics is
``e' = (A(mu) - L(mu) C) e`` with ``A(mu) - L(mu) C = sum mu_v (A_v - L_v C)`` (``C`` is the
same everywhere), so one Lyapunov matrix ``P`` with

.. math:: P (A_v - L_v C) + (A_v - L_v C)^T P + 2 \\alpha P \\preceq 0, \\qquad P \\succeq I

at every vertex makes ``V = e' P e`` decay at the rate ``2 alpha`` for every blend, however
fast the weights vary (quadratic stability of the polytope). :func:`common_lyapunov` finds
the largest ``alpha`` by bisection on this LMI (cvxpy), over all the vertices or, where no
common ``P`` exists, over each cell's four (a cell-wise certificate: it holds while the
trajectory stays in a cell, and the weights are continuous across cell edges). Each
vertex's switching term is dissipative in that vertex's own ``P`` (Theorem 1); the common
``P`` does not certify the blended switching term, which is why every vertex's ``rho`` is
sized for the largest fault the surfaces make (eq. (24)) and the blend's reaching is
checked in simulation (no false alarm along the envelope map).
"""

from __future__ import annotations

import functools
import math
import operator
import threading
import warnings
from dataclasses import dataclass, field, replace

import cvxpy as cp
import numpy as np

from .closed_loop import ClosedLoop
from .design.lqr import design_lqr
from .detection.scheme import Diagnosis, FDIScheme, build_scheme
from .errors import TrimError
from .models.envelope import (
    DEFAULT_TRIM_GRID,
    EnvelopeGrid,
    TrimTable,
    trim_or_reason,
    trim_table,
)
from .models.hsv import HSVModel
from .models.trajectory import Trajectory
from .observers.discrete import discretise, layer_radius
from .processes import fork_map
from .simulation.records import LoopRecord, ScheduleRecord, kernel_array

__all__ = ["EnvelopeGrid", "ScheduledLoop", "FlightSchedule", "ScheduledScheme", "TrimTable",
           "Certificate", "common_lyapunov", "lyapunov_margin", "schedule_scheme",
           "scheduled_scheme_for", "DEFAULT_GRID", "DEFAULT_TRIM_GRID"]


#: the default grid of the observers and gains: Mach 10-18 by 1, altitude 28-38 km by 2 km
DEFAULT_GRID = EnvelopeGrid()
@dataclass(frozen=True)
class ScheduledLoop:
    """Trim, linearisation and LQR at every vertex of ``grid`` (``None`` where no trim
    exists inside the coefficient set's range and the surfaces' travel; ``reasons`` says
    why). ``model`` is the vehicle and coefficient set, at its own condition."""

    grid: EnvelopeGrid
    model: HSVModel
    loops: tuple[ClosedLoop | None, ...]
    reasons: dict = field(default_factory=dict)
    trims: TrimTable | None = None

    @classmethod
    def design(cls, model: HSVModel | None = None, grid: EnvelopeGrid | None = None,
               vertices=None, Q=None, R=None, trim_grid: EnvelopeGrid | None = None
               ) -> ScheduledLoop:
        """Trim and design at every vertex of ``grid`` (or only at ``vertices``, the others
        left out with the reason ``"not designed"``); the trim table on ``trim_grid``
        (default :data:`DEFAULT_TRIM_GRID`)."""
        model = HSVModel.default() if model is None else model
        grid = DEFAULT_GRID if grid is None else grid
        wanted = set(range(grid.size)) if vertices is None else set(vertices)
        loops, reasons = [], {}
        for k, (mach, altitude) in enumerate(grid.vertices()):
            if k not in wanted:
                loops.append(None)
                reasons[k] = "not designed"
                continue
            local, point = trim_or_reason(model, mach, altitude)
            if isinstance(point, str):
                loops.append(None)
                reasons[k] = point
                continue
            linear = local.linearize(point)
            loops.append(ClosedLoop(local, point, linear, design_lqr(linear.A, linear.B, Q, R)))
        return cls(grid, model, tuple(loops), reasons,
                   trim_table(model) if trim_grid is None else TrimTable(model, trim_grid))

    def reference(self) -> int:
        """The designed vertex nearest to the model's own condition (Mach, then altitude
        scaled by the grid's spacing)."""
        c = self.model.condition
        best, score = None, math.inf
        span_m = max(self.grid.mach[-1] - self.grid.mach[0], 1.0)
        span_h = max(self.grid.altitude[-1] - self.grid.altitude[0], 1.0)
        for k, loop in enumerate(self.loops):
            if loop is None:
                continue
            mach, altitude = self.grid.vertex(k)
            d = ((mach - c.mach) / span_m) ** 2 + ((altitude - c.altitude) / span_h) ** 2
            if d < score:
                best, score = k, d
        if best is None:
            raise TrimError("no vertex of the envelope grid has a trim")
        return best

    def check_vertices(self, vertices) -> None:
        """``ValueError`` naming the first of ``vertices`` without a design and why."""
        for k in vertices:
            if self.loops[k] is None:
                mach, altitude = self.grid.vertex(k)
                raise ValueError(f"the schedule has no design at its vertex Mach {mach:g}, "
                                 f"{altitude:.0f} m: {self.reasons.get(k, 'not designed')}; "
                                 f"keep the trajectory in cells whose vertices all trim")


@dataclass(frozen=True)
class Certificate:
    """A common Lyapunov matrix of the blended linear error dynamics (module docstring).

    observer : name   vertices : the vertices it covers   feasible : found for all of them
    decay : the rate ``alpha`` [1/s]   P : the matrix (``None`` when infeasible)
    margin : the re-checked decay beyond ``alpha`` [1/s] (:func:`lyapunov_margin`)
    scope : ``"common"`` (one P over all vertices) or ``"cells"`` (one per cell)
    cells : with ``"cells"``, ``{cell vertices: (decay, margin)}``
    """

    observer: str
    vertices: tuple[int, ...]
    feasible: bool
    decay: float
    P: np.ndarray | None
    margin: float
    scope: str = "common"
    cells: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"observer": self.observer, "vertices": list(self.vertices),
                "feasible": self.feasible, "decay": self.decay, "margin": self.margin,
                "scope": self.scope,
                "cells": [{"vertices": list(k), "decay": d, "margin": m}
                          for k, (d, m) in self.cells.items()]}


#: the LMI's strictness ``P A + A' P + 2 alpha P <= -STRICTNESS ||A|| P`` (normalised units)
STRICTNESS = 1e-5


def lyapunov_margin(P: np.ndarray, matrices, decay: float) -> float:
    """The certificate checked without the solver: the decay rate [1/s] that ``V = e' P e``
    achieves beyond ``decay`` at the worst of ``matrices``, ``min_v -lambda_max((Q_v +
    Q_v') / 2) - decay`` with ``Q_v = R A_v R^-1``, ``P = R' R`` (positive: ``P A_v + A_v' P
    + 2 decay P < 0`` at every vertex; ``-inf`` when ``P`` is not positive definite)."""
    P = 0.5 * (P + P.T)
    try:
        R = np.linalg.cholesky(P).T
    except np.linalg.LinAlgError:
        return -math.inf
    worst = math.inf
    for A in matrices:
        Q = R @ np.linalg.solve(R.T, A.T).T  # R A R^-1
        worst = min(worst, -float(np.max(np.linalg.eigvalsh(0.5 * (Q + Q.T)))))
    return worst - decay


def common_lyapunov(matrices, *, iterations: int = 10, solver: str = "CLARABEL"
                    ) -> tuple[np.ndarray | None, float]:
    """The largest decay ``alpha`` (bisection, ``iterations`` halvings of ``[0, min_v
    -max Re eig A_v]``) with one ``P >= I`` for which ``P A_v + A_v' P + 2 alpha P < 0`` at
    every ``A_v`` of ``matrices``; returns ``(P, alpha)``, or ``(None, 0)`` when not even
    ``alpha = 0`` is feasible.

    The observers' error matrices are stiff and badly scaled (the weakly observable
    ``gamma_v`` row carries gains of thousands), so the LMI is solved in the coordinates
    that balance their mean (``scipy.linalg.matrix_balance``, a diagonal similarity ``S``:
    ``P = S^-T P_s S^-1``). A solution counts only with the solver's status ``optimal``
    and when :func:`lyapunov_margin` re-checks it positive in the original coordinates."""
    import scipy.linalg

    matrices = [np.asarray(A, float) for A in matrices]
    n = matrices[0].shape[0]
    upper = min(-float(np.max(np.linalg.eigvals(A).real)) for A in matrices)
    if upper <= 0:
        return None, 0.0
    _, (scale, _) = scipy.linalg.matrix_balance(sum(matrices) / len(matrices), permute=False,
                                                separate=True)
    S, S_inv = np.diag(scale), np.diag(1.0 / scale)
    balanced = [S_inv @ A @ S for A in matrices]
    unit = max(np.linalg.norm(A, 2) for A in balanced)

    X = cp.Variable((n, n), symmetric=True)  # P in the balanced coordinates
    rate = cp.Parameter(nonneg=True)  # 2 alpha / unit: one problem, re-solved (DPP)
    constraints = [X >> np.eye(n)]
    for A in balanced:
        M = A / unit  # the LMI is homogeneous in P: a scaled one is better conditioned
        L = X @ M + M.T @ X + rate * X
        # strict, relative to P: a margin the re-check in the original (badly scaled)
        # coordinates can still see; an absolute 1e-9 I is lost in their rounding
        constraints.append(0.5 * (L + L.T) << -STRICTNESS * X)
    problem = cp.Problem(cp.Minimize(cp.trace(X)), constraints)

    def solve(alpha: float):
        rate.value = 2.0 * alpha / unit
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver)
        except (cp.error.SolverError, ValueError):
            return None
        if problem.status != cp.OPTIMAL:
            return None
        value = S_inv.T @ (0.5 * (X.value + X.value.T)) @ S_inv
        return value if lyapunov_margin(value, matrices, alpha) > 0 else None

    best = solve(0.0)
    if best is None:
        return None, 0.0
    low, high = 0.0, upper
    for _ in range(iterations):
        middle = 0.5 * (low + high)
        P = solve(middle)
        if P is None:
            high = middle
        else:
            best, low = P, middle
    return best, low


def certify(name: str, matrices: dict[int, np.ndarray], grid: EnvelopeGrid) -> Certificate:
    """The certificate of observer ``name`` from its error matrices ``A_v - L_v C`` at the
    vertices (keys): one common P, else one per cell."""
    vertices = tuple(sorted(matrices))
    P, decay = common_lyapunov([matrices[k] for k in vertices])
    if P is not None:
        return Certificate(name, vertices, True, decay, P,
                           lyapunov_margin(P, [matrices[k] for k in vertices], decay))
    cells, feasible = {}, True
    na = len(grid.altitude)
    for a in range(max(len(grid.mach) - 1, 1)):
        for b in range(max(na - 1, 1)):
            corner = sorted({a * na + b, min(a + 1, len(grid.mach) - 1) * na + b,
                             a * na + min(b + 1, na - 1),
                             min(a + 1, len(grid.mach) - 1) * na + min(b + 1, na - 1)})
            if not all(k in matrices for k in corner):
                continue
            Pc, dc = common_lyapunov([matrices[k] for k in corner], iterations=6)
            margin = (lyapunov_margin(Pc, [matrices[k] for k in corner], dc)
                      if Pc is not None else -math.inf)
            cells[tuple(corner)] = (dc, margin)
            feasible &= Pc is not None
    return Certificate(name, vertices, feasible, min((d for d, _ in cells.values()),
                                                     default=0.0), None,
                       min((m for _, m in cells.values()), default=-math.inf), "cells", cells)


#: [Hz] how often the flight computer updates the blend (FlightSchedule.schedule_rate)
SCHEDULE_RATE = 10.0


@dataclass(frozen=True, eq=False)
class FlightSchedule:
    """What a scheduled flight computer blends (the simulator's ``schedule``): the trim
    table ``trims``, the vertices' gains ``K (V, m, n)`` and observer forms (in the
    simulator's observer order; ``None`` at a vertex without a design), on ``grid``.
    ``condition`` is the flight condition of a scenario without a trajectory.
    ``schedule_rate`` [Hz]: the blend of the gain and the observers is updated at this rate
    (the weights held between updates, a whole number of frames; the operating point is
    the trim table's at every frame). The flight condition moves little in 0.1 s (Mach
    0.01 on the trajectories here, 1 % of a cell), and the blend of five observers' four
    vertices at every frame would cost twice the rest of the flight computer."""

    grid: EnvelopeGrid
    trims: TrimTable
    K: np.ndarray
    forms: tuple
    condition: Trajectory
    reasons: dict = field(default_factory=dict)
    schedule_rate: float = SCHEDULE_RATE
    _discrete: dict = field(default_factory=dict, repr=False)

    def weights(self, trajectory: Trajectory | None, times) -> tuple[np.ndarray, np.ndarray]:
        """The vertices and weights ``(T, 4)`` at ``times`` along ``trajectory`` (``None``:
        the fixed :attr:`condition`); ``ValueError`` where a weighted vertex has no design."""
        trajectory = self.condition if trajectory is None else trajectory
        mach, altitude = trajectory.at(times)
        vertex, weight = self.grid.membership(mach, altitude)
        missing = (weight > 0) & ~np.array([f is not None for f in self.forms])[vertex]
        if missing.any():
            t, q = np.argwhere(missing)[0]
            m, h = self.grid.vertex(vertex[t, q])
            raise ValueError(
                f"at t = {np.atleast_1d(times)[t]:g} s the trajectory (Mach {mach[t]:g}, "
                f"{altitude[t]:.0f} m) needs the schedule's vertex Mach {m:g}, {h:.0f} m, "
                f"which has no design: {self.reasons.get(int(vertex[t, q]), 'not designed')}")
        return vertex, weight

    def update_times(self, times) -> np.ndarray:
        """The time of the blend in force at each of ``times``: its last update, at the
        schedule rate."""
        rate = self.schedule_rate
        return np.floor(np.asarray(times, float) * rate + 1e-9) / rate

    def discrete(self, period: float):
        """The vertices' observers discretised at ``period``, stacked ``(V, O, nz, .)``."""
        key = round(float(period), 15)
        if key not in self._discrete:
            designed = [f for f in self.forms if f is not None]
            observers = len(designed[0])
            nz = max(f.nz for f in designed[0])
            m, n = self.K.shape[1], self.K.shape[2]
            p = designed[0][0].C.shape[0]
            V = len(self.forms)
            stacks = {name: np.zeros((V, observers, nz, size)) for name, size in
                      (("F", nz), ("Bu", m), ("Ky", p), ("Gn", p), ("Ky1", p))}
            P2, rho, sigma = np.zeros((V, observers, p, p)), np.zeros((V, observers)), \
                np.zeros((V, observers))
            shift = np.zeros((observers, nz, n))
            for v, forms in enumerate(self.forms):
                if forms is None:
                    continue
                for o, form in enumerate(forms):
                    d = discretise(form, period)
                    if layer_radius(d) >= 1.0:
                        mach, altitude = self.grid.vertex(v)
                        raise ValueError(f"observer {form.name!r} at the vertex Mach {mach:g}, "
                                         f"{altitude:.0f} m cannot run at {1 / period:g} Hz "
                                         f"(its boundary layer is unstable at that frame); "
                                         f"design the schedule for the frame rate")
                    k = form.nz
                    for name, value in (("F", d.Phi), ("Bu", d.Gu), ("Ky", d.Gy0),
                                        ("Gn", d.Gn), ("Ky1", d.Gy1)):
                        stacks[name][v, o, :k] = value
                    P2[v, o], rho[v, o] = form.P2, form.rho
                    sigma[v, o] = max(form.sigma, 1e-300)
                    shift[o, :k] = np.linalg.pinv(form.Hz)
            self._discrete[key] = (stacks, P2, rho, sigma, shift)
        return self._discrete[key]

    def record(self, scenario, frame_times: np.ndarray, period: float, simulator
               ) -> ScheduleRecord:
        """The :class:`ScheduleRecord` of one run (its own scratch)."""
        names = tuple(f.name for f in simulator.forms)
        designed = next(f for f in self.forms if f is not None)
        if tuple(f.name for f in designed) != names:
            raise ValueError(f"the schedule's observers {[f.name for f in designed]} are not "
                             f"the simulator's {list(names)}")
        vertex, weight, x_op, u_op = self.along(scenario.trajectory, frame_times)
        stacks, P2, rho, sigma, shift = self.discrete(period)
        m, n = self.K.shape[1], self.K.shape[2]
        a = kernel_array
        return ScheduleRecord(
            a(vertex, np.int64), a(weight), a(x_op), a(u_op), a(self.K),
            a(stacks["F"]), a(stacks["Bu"]), a(stacks["Ky"]), a(stacks["Gn"]), a(stacks["Ky1"]),
            a(P2), a(rho), a(sigma), a(shift), np.zeros(n + m))

    def operating_point(self, trajectory: Trajectory | None, times):
        """The trim table's ``x_op (T, n)``, ``u_op (T, m)`` at ``times``."""
        trajectory = self.condition if trajectory is None else trajectory
        return self.trims.operating_points(*trajectory.at(times))

    def along(self, trajectory: Trajectory | None, times):
        """What the flight computer holds at each of ``times`` along ``trajectory``: the
        blend's ``vertex, weight`` (:meth:`weights` at :meth:`update_times`) and the operating
        point ``x_op, u_op`` (:meth:`operating_point`). The last one asked for in this thread
        is kept: a run's record and its diagnosis ask for the same (1 ms of a 7 ms run)."""
        times = np.asarray(times, float)
        last = getattr(_LAST_ALONG, "value", None)
        if last is not None and last[0] is self and last[1] is trajectory \
                and np.array_equal(last[2], times):
            return last[3]
        along = (*self.weights(trajectory, self.update_times(times)),
                 *self.operating_point(trajectory, times))
        for array in along:  # shared by the runs that fly the same: nobody writes them
            array.setflags(write=False)
        _LAST_ALONG.value = (self, trajectory, times.copy(), along)
        return along

    def loop_record(self, loop: LoopRecord, record: ScheduleRecord) -> LoopRecord:
        """The run's own loop record, at the blend of its first frame."""
        w, v = record.weight[0], record.vertex[0]
        # copies: the loop's operating point moves along the run (the kernel writes it every
        # frame), the record's first row stays what it was
        return LoopRecord(
            np.array(record.x_op[0]), np.array(record.u_op[0]),
            kernel_array(np.einsum("k,kij->ij", w, self.K[v])), loop.C, loop.D, loop.bound)


_LAST_ALONG = threading.local()

#: [s] the window ``[alarm - 1.5, alarm - 0.5]`` whose mean injection and output error (the
#: blended model's mismatch with the plant: the trim table's and the linear models'
#: interpolation, steady before the fault) the isolation and the estimate take off
BASELINE = (1.5, 0.5)


@dataclass(frozen=True)
class ScheduledScheme(FDIScheme):
    """An FDI scheme blended over the envelope (module docstring): ``schemes`` the vertex
    schemes (``None`` where none), ``loop`` the scheduled loop, :attr:`certificates` by
    observer (computed when first asked for: a campaign does not need them).
    The fields of :class:`~smofdi.detection.scheme.FDIScheme` are the reference vertex's.

    Detection uses the blended detector's injection against a threshold calibrated on
    trajectories; after an alarm the isolation, the estimate and a second fault are read with
    the scheme frozen at the blend of the alarm (:meth:`local_scheme`: the schedule's
    matrices move little over the isolation and estimation windows) and the operating point
    there, less the injection's and output error's mean before the fault (:data:`BASELINE`).
    """

    loop: ScheduledLoop | None = None
    schemes: tuple = ()
    flight: FlightSchedule | None = None

    @functools.cached_property
    def certificates(self) -> dict[str, Certificate]:
        """A :class:`Certificate` per observer name (:func:`certify` over the designed
        vertices)."""
        out = {}
        for o, name in enumerate(d.name for d in self.observers()):
            matrices = {}
            for k, scheme in enumerate(self.schemes):
                if scheme is not None:
                    d = scheme.observers()[o]
                    matrices[k] = d.A - d.L @ d.C
            out[name] = certify(name, matrices, self.loop.grid)
        return out

    def simulator(self):
        """The simulator of the scheduled loop (a flight computer blending by frames)."""
        reference = self.loop.loops[self.loop.reference()]
        return replace(reference.simulator(observers=self.observers()), schedule=self.flight)

    def simulator_for(self, loop=None):
        """:meth:`simulator` (the scheme carries its own loop; ``loop`` is not used)."""
        return self.simulator()

    def _weights(self, result):
        """The blend's weights at each sample, as the flight computer held them."""
        return self.flight.along(result.scenario.trajectory, result.t)[:2]

    def residual_vector(self, result) -> np.ndarray:
        """The blended detector's ``nu - E2_eta g_hat_eta``: the per-vertex projection
        ``E2_eta W_eta`` weighted as the flight computer weighted the observers."""
        from .detection.residuals import uncertainty_columns

        nu = result.observers[self.detector.name].nu
        columns = uncertainty_columns(self.detector)
        if not columns.size:
            return nu
        vertex, weight = self._weights(result)
        # the blend is held between the schedule's updates: blended once per update
        change = np.ones(vertex.shape[0], dtype=bool)
        change[1:] = np.any(weight[1:] != weight[:-1], axis=1) \
            | np.any(vertex[1:] != vertex[:-1], axis=1)
        first = np.flatnonzero(change)
        M = self._uncertainty_projections
        blended = np.einsum("tk,tkpq->tpq", weight[first], M[vertex[first]])
        return nu - np.einsum("tpq,tq->tp", blended[np.cumsum(change) - 1], nu)

    @functools.cached_property
    def _uncertainty_projections(self) -> np.ndarray:
        """``E2_eta W_eta`` of each vertex's detector, ``(V, p, p)`` (0 where none)."""
        from .detection.residuals import uncertainty_columns

        columns = uncertainty_columns(self.detector)
        p = self.detector.C.shape[0]
        M = np.zeros((len(self.schemes), p, p))
        for v, scheme in enumerate(self.schemes):
            if scheme is not None:
                d = scheme.detector
                M[v] = d.E2[:, columns] @ d.W[columns]
        return M

    def diagnose(self, result, steady_after: float | None = None, isolation=None
                 ) -> Diagnosis:
        residual, threshold, alarms = self.alarms(result)
        if not alarms or not self.bank:
            return self._diagnosis(result, residual, threshold, alarms, steady_after,
                                   isolation)
        vertex, weight = self._weights(result)
        k = min(int(np.searchsorted(result.t, alarms[0].time)), result.t.size - 1)
        local = self.local_scheme(vertex[k], weight[k])
        t, onset = result.t, alarms[0].time
        before = (t >= max(self.settings.arming_time, onset - BASELINE[0])) \
            & (t <= onset - BASELINE[1])
        observers = dict(result.observers)
        for design in local.observers():
            observer = observers[design.name]
            nu, e_y = observer.nu, observer.e_y
            if np.count_nonzero(before) >= 10:  # the blend's own mismatch, before the fault
                nu, e_y = nu - nu[before].mean(axis=0), e_y - e_y[before].mean(axis=0)
            observers[design.name] = replace(observer, nu=nu, e_y=e_y,
                                             fault_estimate=nu @ design.W.T)
        u_op = self.flight.along(result.scenario.trajectory, result.t)[3]
        local_result = replace(result, observers=observers, u_trim=u_op[k], u_op_track=u_op)
        return local._diagnosis(local_result, residual, threshold, alarms, steady_after,
                                isolation)

    def local_scheme(self, vertex, weight) -> FDIScheme:
        """The scheme frozen at one blend of the vertices (``vertex``, ``weight`` (4,)):
        the vertex of the largest weight, with every observer's ``E2`` and ``W`` blended.
        ``E2 = C E`` does not depend on a vertex's canonical coordinates (``C T1^-1 =
        [0 I]``), so its blend is the blended model's, and ``W = E2^+`` follows it."""
        base = self.schemes[int(vertex[np.argmax(weight)])]

        def blended(design, index):
            E2 = sum(w * self.schemes[int(v)].observers()[index].E2
                     for v, w in zip(vertex, weight, strict=True) if w > 0)
            return replace(design, W=np.linalg.pinv(E2),
                           canonical=replace(design.canonical, E2=E2))

        designs = [blended(d, i) for i, d in enumerate(base.observers())]
        by_name = {d.name: d for d in designs}
        return replace(base, detector=by_name[base.detector.name],
                       bank={i: by_name[d.name] for i, d in base.bank.items()},
                       pairs={key: by_name[d.name] for key, d in base.pairs.items()},
                       threshold=self.threshold, settings=self.settings)

    def summary(self) -> dict:
        """The grid, the designed vertices, the ones without a trim and the certificates."""
        grid = self.loop.grid
        return {"grid": grid.to_dict(),
                "designed": [list(grid.vertex(k)) for k, s in enumerate(self.schemes)
                             if s is not None],
                "without_design": {f"Mach {grid.vertex(k)[0]:g}, {grid.vertex(k)[1]:.0f} m":
                                   why for k, why in self.loop.reasons.items()},
                "certificates": {name: c.to_dict() for name, c in self.certificates.items()}}


def _vertex_scheme(local: ClosedLoop, **options) -> FDIScheme:
    """:func:`~smofdi.detection.scheme.build_scheme` at one vertex's loop."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_scheme(local.linear, position_limit=local.position_limit, **options)


def schedule_scheme(loop: ScheduledLoop, *, sensors=None, multiple_faults: bool = False,
                    trim_cells=(), **options) -> ScheduledScheme:
    """The :class:`ScheduledScheme` of ``loop``: :func:`~smofdi.detection.scheme.build_scheme`
    at every designed vertex (same options everywhere) and the flight schedule; the trim
    table's vertices ``trim_cells`` are trimmed beside the designs rather than when a flight
    first needs them. The jobs run on forked processes
    (:func:`smofdi.processes.fork_map`): a vertex's LMI syntheses spend their time in cvxpy's
    Python compilation and a trim in scipy's, which threads would not overlap; on 2 cores
    the ten vertices and 63 trims of the ``trajectory`` campaign take 0.8 s against 1.3 s in
    turn. Its observers are linear at each vertex: the plant's known nonlinearity
    (``known_nonlinearity``, :mod:`smofdi.observers.form`) is taken about one trim point,
    which a schedule moves."""
    if options.pop("known_nonlinearity", None):
        raise ValueError("a scheduled flight computer's observers are linear at each vertex: "
                         "known_nonlinearity needs a single design point (leave out "
                         "scheduled)")
    options["known_nonlinearity"] = False
    designed = [k for k, local in enumerate(loop.loops) if local is not None]
    cells = loop.trims.missing(trim_cells)
    tasks = [functools.partial(_vertex_scheme, loop.loops[k], sensors=sensors,
                               multiple_faults=multiple_faults, **options) for k in designed]
    tasks += [functools.partial(loop.trims.solve, k) for k in cells]
    done = fork_map(operator.call, tasks)
    built = dict(zip(designed, done[:len(designed)], strict=True))
    loop.trims.fill(dict(zip(cells, done[len(designed):], strict=True)))
    schemes: list = [built.get(k) for k in range(len(loop.loops))]
    reference = schemes[loop.reference()]
    names = [d.name for d in reference.observers()]
    for k, scheme in enumerate(schemes):
        if scheme is not None and [d.name for d in scheme.observers()] != names:
            mach, altitude = loop.grid.vertex(k)
            raise ValueError(f"the vertex Mach {mach:g}, {altitude:.0f} m has observers "
                             f"{[d.name for d in scheme.observers()]}, the reference vertex "
                             f"{names}: the schedule cannot blend them")
    n, m = reference.detector.A.shape[0], reference.detector.B.shape[1]
    V = loop.grid.size
    K = np.zeros((V, m, n))  # 0 where none
    forms = []
    for k, (local, scheme) in enumerate(zip(loop.loops, schemes, strict=True)):
        if local is None:
            forms.append(None)
            continue
        K[k] = local.lqr.K
        forms.append(tuple(d.observer_form() for d in scheme.observers()))
    c = loop.model.condition
    flight = FlightSchedule(loop.grid, loop.trims, K, tuple(forms),
                            Trajectory.point(c.mach, c.altitude), dict(loop.reasons))
    fields = {f: getattr(reference, f) for f in ("detector", "bank", "settings", "threshold",
                                                 "unavailable", "position_limit", "pairs")}
    return ScheduledScheme(**fields, loop=loop, schemes=tuple(schemes), flight=flight)


def scheduled_scheme_for(model: HSVModel, trajectory: Trajectory | None, duration: float, *,
                         sensors=None, grid: EnvelopeGrid | None = None,
                         multiple_faults: bool = False, mach_offset=(0.0, 0.0),
                         altitude_offset=(0.0, 0.0), **options) -> ScheduledScheme:
    """The scheduled scheme of ``model`` designed at the vertices of ``grid`` (default
    :data:`DEFAULT_GRID`) that a flight along ``trajectory`` (``None``: the model's own
    condition), shifted by any offset in the given ranges, can reach."""
    grid = DEFAULT_GRID if grid is None else grid
    c = model.condition
    trajectory = Trajectory.point(c.mach, c.altitude) if trajectory is None else trajectory
    mach, altitude = trajectory.at(np.union1d(np.linspace(0.0, duration, 401),
                                              [t for t in trajectory.time if t <= duration]))
    box = (mach.min() + mach_offset[0], mach.max() + mach_offset[1],
           altitude.min() + altitude_offset[0], altitude.max() + altitude_offset[1])
    vertices = grid.box_vertices(*box)
    loop = ScheduledLoop.design(model, grid, vertices)
    loop.check_vertices(vertices)
    try:  # the trim table's vertices the flights will need
        cells = loop.trims.grid.box_vertices(*box)
    except ValueError:  # the box leaves the trim table: a flight there names the point
        cells = []
    return schedule_scheme(loop, sensors=sensors, multiple_faults=multiple_faults,
                           trim_cells=cells, **options)
