"""Simulation of a linear plant with a sliding mode observer, for any dimension.

``xdot = A x + B (u + g) + D eta``, ``y = C x`` with the observer of eqs. (10)-(11) built from
an :class:`~smofdi.design.smo.SMODesign`. Fixed-step RK4 in a compiled loop; ``u``, ``g``
(``fault``) and ``eta`` are functions of time evaluated once on the step grid and its
midpoints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from .._validation import as_matrix, as_vector

__all__ = ["LinearSimulation", "simulate_linear"]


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


@numba.njit(cache=True, nogil=True)
def _derivative(s, u, g, eta, A, B, C, D, L, G, P2, rho, sigma, out, rec):  # pragma: no cover
    n, p = A.shape[0], C.shape[0]
    x, xh = s[:n], s[n:]
    y = C @ x
    e_y = y - C @ xh
    w = P2 @ e_y
    norm = np.sqrt(np.sum(w * w))
    nu = rho * w / (norm + sigma)  # eq. (11)
    out[:n] = A @ x + B @ (u + g) + D @ eta  # eq. (9)
    out[n:] = A @ xh + B @ u + L @ e_y + G @ nu  # eq. (10)
    rec[:p] = y
    rec[p:2 * p] = e_y
    rec[2 * p:] = nu


@numba.njit(cache=True, nogil=True)
def _run(t, s0, U, Gf, H, A, B, C, D, L, G, P2, rho, sigma, X, R):  # pragma: no cover
    ns = s0.size
    s = s0.copy()
    k1, k2, k3, k4 = np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns)
    scratch = np.empty(R.shape[1])
    steps = t.size - 1
    for k in range(steps + 1):
        X[k] = s
        a = 2 * k
        _derivative(s, U[a], Gf[a], H[a], A, B, C, D, L, G, P2, rho, sigma, k1, R[k])
        if k == steps:
            break
        h = t[k + 1] - t[k]
        _derivative(s + 0.5 * h * k1, U[a + 1], Gf[a + 1], H[a + 1], A, B, C, D, L, G, P2, rho,
                    sigma, k2, scratch)
        _derivative(s + 0.5 * h * k2, U[a + 1], Gf[a + 1], H[a + 1], A, B, C, D, L, G, P2, rho,
                    sigma, k3, scratch)
        _derivative(s + h * k3, U[a + 2], Gf[a + 2], H[a + 2], A, B, C, D, L, G, P2, rho, sigma,
                    k4, scratch)
        s = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _sample(function: Callable | None, times: np.ndarray, size: int, name: str) -> np.ndarray:
    if function is None:
        return np.zeros((times.size, size))
    values = np.array([np.broadcast_to(np.asarray(function(t), float), (size,)) for t in times])
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name}(t) returned a non-finite value")
    return values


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

    Returns
    -------
    LinearSimulation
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
                         f"design (1/|lambda| of the observer inside the boundary layer, "
                         f"rho/sigma = {design.rho / design.sigma:.3g}); use a smaller dt or a "
                         f"wider boundary layer sigma")
    steps = max(1, int(np.ceil(t_final / dt - 1e-9)))
    t = np.linspace(0.0, t_final, steps + 1)
    h = t[1] - t[0]
    stages = np.linspace(0.0, t_final, 2 * steps + 1)
    U = _sample(u, stages, m, "u")
    Gf = _sample(fault, stages, m, "fault")
    H = _sample(eta, stages, D.shape[1], "eta")
    X = np.empty((steps + 1, 2 * n))
    R = np.empty((steps + 1, 3 * p))
    form = design.observer_form()
    _run(t, np.concatenate([x0, xhat0]), U, Gf, H, A, B, C, np.ascontiguousarray(D),
         np.ascontiguousarray(design.L), np.ascontiguousarray(design.G),
         np.ascontiguousarray(form.P2), float(design.rho), float(design.sigma), X, R)
    nu = R[:, 2 * p:]
    return LinearSimulation(t=t, x=X[:, :n], xhat=X[:, n:], y=R[:, :p], e_y=R[:, p:2 * p], nu=nu,
                            fault_estimate=nu @ design.W.T, fault=Gf[::2], dt=float(h))
