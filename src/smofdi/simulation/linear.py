"""Linear plants with observers: ``xdot = A x + B u + D eta``, ``y = C x``.

:class:`LinearLoop` closes a state-feedback loop ``u_c = -K (x - x_ref) + u(t)`` around a
linear plant of any dimension with the faults of eq. (5), the uncertainty and any number of
observers, and returns the same :class:`SimulationResult` as the nonlinear engine (so the
detection scheme reads both). :func:`simulate_linear` is the single-observer, open-loop entry
point with an additive fault ``g(t)`` as in eq. (9). Time-dependent inputs are sampled once on
the step grid and its midpoints; the RK4 loop is compiled.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np

from .._validation import as_matrix, as_vector
from ..faults import fault_arrays
from ..observers.base import pack_observers
from .engine import BatchRunner
from .kernel import STATUS_COMPLETED, STATUS_DIVERGED, _fault_effect, _reference, measure, observers_rhs
from .results import SimulationResult, assemble_result
from .scenario import Scenario

__all__ = ["LinearLoop", "LinearSimulation", "simulate_linear"]


@numba.njit(cache=True, nogil=True, inline="always")
def _linear_rhs(a, s, noise_k, plant, signals, obs, ws, ds, rec):  # pragma: no cover
    (A, B, C, D, K) = plant
    (U, LAM, F, GX, H, XREF) = signals
    (xt, uc, y, xh, ey, w, nu) = ws
    (rec_uc, rec_u, rec_y, rec_xhat, rec_nu, rec_ey) = rec
    n, m = A.shape[0], B.shape[1]
    for j in range(n):
        xt[j] = s[j] - XREF[a, j]
    for i in range(m):  # u_c = u(t) - K (x - x_ref)
        acc = U[a, i]
        for j in range(n):
            acc -= K[i, j] * xt[j]
        uc[i] = acc
        rec_uc[i] = acc
    for i in range(m):  # eq. (5), plus the additive fault g of eq. (9)
        rec_u[i] = LAM[a, i] * uc[i] + F[a, i] + GX[a, i]
    for j in range(n):
        acc = 0.0
        for q in range(n):
            acc += A[j, q] * s[q]
        for i in range(m):
            acc += B[j, i] * rec_u[i]
        for k in range(H.shape[1]):
            acc += D[j, k] * H[a, k]
        ds[j] = acc
    measure(C, s[:n], noise_k, y, rec_y)
    observers_rhs(s, n, uc, y, obs, xh, ey, w, nu, ds, rec_xhat, rec_nu, rec_ey, True, True)


@numba.njit(cache=True, nogil=True)
def _linear_kernel(t, s0, noise, plant, signals, obs, bound, out_x, out_uc, out_u, out_y,
                   out_xhat, out_nu, out_ey):  # pragma: no cover
    n, m, p = plant[0].shape[0], plant[1].shape[1], plant[2].shape[0]
    no = obs[-1].shape[0]
    ns = s0.size
    ws = (np.empty(n), np.empty(m), np.empty(p), np.empty(n), np.empty(p), np.empty(p),
          np.empty(p))
    rec = (np.empty(m), np.empty(m), np.empty(p), np.empty((no, n)), np.empty((no, p)),
           np.empty((no, p)))
    scratch = (np.empty(m), np.empty(m), np.empty(p), np.empty((no, n)), np.empty((no, p)),
               np.empty((no, p)))
    s = s0.copy()
    k1, k2, k3, k4, tmp = np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns)
    steps = t.size - 1
    for k in range(steps + 1):
        a = 3 * k  # stage samples of step k: 3k (start), 3k + 1 (middle), 3k + 2 (end)
        noise_k = noise[min(k, steps - 1)]
        _linear_rhs(a, s, noise_k, plant, signals, obs, ws, k1, rec)
        out_x[k] = s[:n]
        out_uc[k] = rec[0]
        out_u[k] = rec[1]
        out_y[k] = rec[2]
        out_xhat[k] = rec[3]
        out_nu[k] = rec[4]
        out_ey[k] = rec[5]
        if k == steps:
            break
        h = t[k + 1] - t[k]
        for j in range(ns):
            tmp[j] = s[j] + 0.5 * h * k1[j]
        _linear_rhs(a + 1, tmp, noise_k, plant, signals, obs, ws, k2, scratch)
        for j in range(ns):
            tmp[j] = s[j] + 0.5 * h * k2[j]
        _linear_rhs(a + 1, tmp, noise_k, plant, signals, obs, ws, k3, scratch)
        for j in range(ns):
            tmp[j] = s[j] + h * k3[j]
        _linear_rhs(a + 2, tmp, noise_k, plant, signals, obs, ws, k4, scratch)
        bad = False
        for j in range(ns):
            s[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            if not np.isfinite(s[j]):
                bad = True
        for j in range(n):
            if abs(s[j]) > bound[j]:
                bad = True
        if bad:
            return STATUS_DIVERGED, k + 1, t[k + 1]
    return STATUS_COMPLETED, steps + 1, t[steps]


def _sample(function: Callable | None, times: np.ndarray, size: int, name: str) -> np.ndarray:
    if function is None:
        return np.zeros((times.size, size))
    values = np.array([np.broadcast_to(np.asarray(function(t), float), (size,)) for t in times])
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name}(t) returned a non-finite value")
    return values


def _stages(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stage times of RK4 on grid ``t`` (start, middle, end of every step, then the last
    point) and the midpoint of the step each belongs to (which decides fault windows)."""
    steps = t.size - 1
    times = np.empty(3 * steps + 1)
    times[0:-1:3], times[1::3], times[2::3] = t[:-1], 0.5 * (t[:-1] + t[1:]), t[1:]
    times[-1] = t[-1]
    mids = np.repeat(0.5 * (t[:-1] + t[1:]), 3)
    return times, np.append(mids, t[-1] + 1e-12)


@numba.njit(cache=True)
def _sample_faults(times, mids, kind, actuator, start, end, p1, p2, limit, LAM, F
                   ):  # pragma: no cover
    zeros = np.zeros(LAM.shape[1])
    for a in range(times.size):
        _fault_effect(mids[a], times[a], kind, actuator, start, end, p1, p2, zeros, limit,
                      LAM[a], F[a])


@numba.njit(cache=True)
def _sample_reference(times, rk, rs, ra, rt, rp, XREF):  # pragma: no cover
    for a in range(times.size):
        _reference(times[a], rk, rs, ra, rt, rp, XREF[a])


def _fault_signals(faults, times, mids, m, limit):
    """lambda and f of eq. (5) at the stage times (windows decided at the step midpoints)."""
    fa = fault_arrays(faults)
    LAM, F = np.ones((times.size, m)), np.zeros((times.size, m))
    _sample_faults(times, mids, fa["kind"], fa["actuator"], fa["start"], fa["end"], fa["p1"],
                   fa["p2"], float(limit), LAM, F)
    return LAM, F


@dataclass(frozen=True)
class LinearLoop(BatchRunner):
    """``xdot = A x + B u + D eta``, ``u = lambda u_c + f`` (eq. (5)), ``u_c = -K (x - x_ref)``,
    with observers; the state is the deviation from the operating point.

    ``position_limit`` is used only by hard-over faults (the deviation they stick at).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray
    observers: tuple = ()
    bound: float = 1e3
    position_limit: float = math.radians(20.0)
    _forms: tuple = field(default=(), repr=False)

    def __post_init__(self):
        A = as_matrix("A", self.A)
        n = A.shape[0]
        B = as_matrix("B", self.B, (n, None))
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", as_matrix("C", self.C, (None, n)))
        object.__setattr__(self, "D", as_matrix("D", self.D, (n, None)))
        object.__setattr__(self, "K", as_matrix("K", self.K, (B.shape[1], n)))
        object.__setattr__(self, "observers", tuple(self.observers))
        object.__setattr__(self, "_forms", tuple(o.observer_form() for o in self.observers))

    @property
    def max_step(self) -> float:
        from ..design.smo import step_limit

        return min([step_limit(f) for f in self._forms], default=np.inf)

    def run(self, scenario: Scenario, u: Callable | None = None, g: Callable | None = None
            ) -> SimulationResult:
        """Integrate one scenario; ``u(t)`` adds an open-loop input, ``g(t)`` an additive fault."""
        n, m, p = self.A.shape[0], self.B.shape[1], self.C.shape[0]
        x0 = np.asarray(scenario.initial_state, float)
        if x0.size != n:
            raise ValueError(f"initial_state has {x0.size} entries, the plant has {n} states")
        t = scenario.time_grid(self.max_step)
        steps = t.size - 1
        stages, mids = _stages(t)
        unc = scenario.uncertainty
        if len(unc.amplitude) != self.D.shape[1]:
            raise ValueError(f"scenario uncertainty has {len(unc.amplitude)} channels but D has "
                             f"{self.D.shape[1]} columns")
        H = np.array(unc.amplitude) * np.sin(np.outer(stages, unc.frequency) + np.array(unc.phase))
        LAM, F = _fault_signals(scenario.faults, stages, mids, m, self.position_limit)
        arrays = scenario.maneuver.arrays()
        XREF = np.zeros((stages.size, n))
        inside = mids + (stages - mids) * (1.0 - 1e-9)  # references switch between steps
        _sample_reference(inside, *arrays, XREF)
        signals = (_sample(u, stages, m, "u"), LAM, F, _sample(g, stages, m, "g"),
                   H.reshape(stages.size, -1), XREF)
        if scenario.noise_std is not None:
            std = np.asarray(scenario.noise_std, float)
            if std.size != p:
                raise ValueError(f"noise_std needs {p} entries (one per output), got {std.size}")
            noise = np.random.default_rng(scenario.seed).standard_normal((steps, p)) * std
        else:
            noise = np.zeros((steps, p))
        y0 = self.C @ x0
        z0 = [np.linalg.lstsq(f.Hz, np.linalg.pinv(f.C) @ y0 - f.Hy @ y0, rcond=None)[0]
              for f in self._forms]
        no = len(self._forms)
        T = steps + 1
        out = (np.empty((T, n)), np.empty((T, m)), np.empty((T, m)), np.empty((T, p)),
               np.empty((T, no, n)), np.empty((T, no, p)), np.empty((T, no, p)))
        status, recorded, t_end = _linear_kernel(
            t, np.concatenate([x0] + z0), noise, (self.A, self.B, self.C, self.D, self.K),
            signals, pack_observers(self._forms, n, m, p), np.full(n, float(self.bound)), *out)
        r = slice(0, recorded)
        x, uc, uu, y, xhat, nu, ey = (o[r] for o in out)
        return assemble_result(scenario, self._forms, t[r], x, np.zeros(n), y, uc, uu, xhat, nu,
                               ey, status == STATUS_DIVERGED, t_end, f"|x| > {self.bound:g}")


@dataclass(frozen=True)
class LinearSimulation:
    """Time-first arrays of :func:`simulate_linear`.

    t (T,), x (T, n), xhat (T, n), y (T, p), e_y (T, p), nu (T, p), fault_estimate (T, q),
    fault (T, m) the true additive fault ``g``, dt the step used.
    """

    t: np.ndarray
    x: np.ndarray
    xhat: np.ndarray
    y: np.ndarray
    e_y: np.ndarray
    nu: np.ndarray
    fault_estimate: np.ndarray
    fault: np.ndarray
    dt: float


def simulate_linear(A, B, C, design, *, t_final: float, x0, u: Callable | None = None,
                    fault: Callable | None = None, eta: Callable | None = None, D=None,
                    dt: float | None = None, xhat0=None, check_step: bool = True
                    ) -> LinearSimulation:
    """Simulate the linear plant (9) with the observer (10)-(11) of ``design``.

    Parameters
    ----------
    A (n, n), B (n, m), C (p, n) : the plant (may differ from the design model)
    design : SMODesign
    t_final : float  [s]
    x0 : (n,)  initial plant state; ``xhat0`` the observer's (default zeros)
    u, fault, eta : callables of t returning (m,), (m,), (h,)  known input, additive actuator
        fault ``g`` of eq. (9), uncertainty
    D : (n, h)  uncertainty matrix (default the design's)
    dt : float  step; default the step rule of :func:`smofdi.design.smo.step_limit`, at most
        ``t_final / 2000``
    check_step : refuse a ``dt`` beyond the step rule (numerical chattering)
    """
    A = as_matrix("A", A)
    n = A.shape[0]
    B = as_matrix("B", B, (n, None))
    C = as_matrix("C", C, (None, n))
    m, p = B.shape[1], C.shape[0]
    D = design.D if D is None else as_matrix("D", D, (n, None))
    if design.L.shape != (n, p):
        raise ValueError(f"design is for n = {design.L.shape[0]}, p = {design.L.shape[1]}; the "
                         f"plant has n = {n}, p = {p}")
    x0 = as_vector("x0", x0, n)
    xhat0 = np.zeros(n) if xhat0 is None else as_vector("xhat0", xhat0, n)
    if not (np.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final must be positive, got {t_final}")
    limit = design.max_step()
    if dt is None:
        dt = min(limit, t_final / 2000.0)
    elif check_step and dt > limit:
        raise ValueError(f"dt = {dt:g} s exceeds the chattering-free step {limit:.3g} s of this "
                         f"design (2/|lambda| of the observer inside the boundary layer, "
                         f"rho/sigma = {design.rho / design.sigma:.3g}); use a smaller dt or a "
                         f"wider boundary layer sigma")
    steps = max(1, int(np.ceil(t_final / dt - 1e-9)))
    t = np.linspace(0.0, t_final, steps + 1)
    stages, _ = _stages(t)
    h = D.shape[1]
    signals = (_sample(u, stages, m, "u"), np.ones((stages.size, m)), np.zeros((stages.size, m)),
               _sample(fault, stages, m, "fault"), _sample(eta, stages, h, "eta"),
               np.zeros((stages.size, n)))
    form = design.observer_form()
    T = steps + 1
    out = (np.empty((T, n)), np.empty((T, m)), np.empty((T, m)), np.empty((T, p)),
           np.empty((T, 1, n)), np.empty((T, 1, p)), np.empty((T, 1, p)))
    _linear_kernel(t, np.concatenate([x0, xhat0]), np.zeros((steps, p)),
                   (A, B, C, np.ascontiguousarray(D), np.zeros((m, n))), signals,
                   pack_observers([form], n, m, p), np.full(n, np.inf), *out)
    x, _, _, y, xhat, nu, ey = out
    nu = nu[:, 0]
    return LinearSimulation(t=t, x=x, xhat=xhat[:, 0], y=y, e_y=ey[:, 0], nu=nu,
                            fault_estimate=nu @ design.W.T, fault=signals[3][::3], dt=float(t[1]))
