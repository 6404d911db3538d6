"""Baseline observers the literature compares the SMO against.

* Luenberger: ``xhat' = A xhat + B u + L (y - C xhat)`` with ``L`` by pole placement
  (``scipy.signal.place_poles`` on the dual pair).
* Steady-state Kalman filter: the same form with ``L`` from ``control.lqe`` for process
  noise through ``D`` (the uncertainty) and measurement noise.
* Unknown-input observer (Chen & Patton 1999, Robust Model-Based Fault Diagnosis, Ch. 3):
  ``z' = F z + T B u + K y``, ``xhat = z + H y`` with ``H = E (CE)^+``, ``T = I - H C``,
  ``F = T A - K1 C``, ``K = K1 + F H``; its output error is decoupled from the unknown input
  ``E d`` (here the uncertainty ``D eta``).

Each returns a :class:`LinearObserver` that plugs into the simulation engines, and accepts
a ``control.StateSpace`` in place of the matrices (its ``eta*`` inputs are ``D`` / ``E``).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.signal import place_poles

from ..errors import DesignError
from ..models.linear_system import system_matrices
from ..observers.form import ObserverForm

__all__ = ["LinearObserver", "luenberger", "kalman", "unknown_input_observer",
           "default_poles"]


@dataclass(frozen=True)
class LinearObserver:
    """An observer without switching term; ``poles`` are the designed error-dynamics poles."""

    name: str
    kind: str
    form: ObserverForm
    poles: np.ndarray

    def observer_form(self) -> ObserverForm:
        return self.form

    @property
    def error_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.form.F)


def default_poles(n: int, fastest: float = 6.0) -> np.ndarray:
    """Distinct real poles from -1 to ``-fastest`` rad/s."""
    return -np.linspace(1.0, fastest, n)


def _check(A, B, C, D=None, what: str = "D"):
    """The matrices, from ``(A, B, C[, D])`` or a ``control.StateSpace`` as ``A``."""
    try:
        A, B, C, D = system_matrices(A, B, C, D)
    except ValueError as exc:
        raise DesignError(str(exc)) from None
    return A, B, C, D


def _form(name, F, Bu, Ky, Hy, C) -> ObserverForm:
    n, p = F.shape[0], C.shape[0]
    return ObserverForm(F=F, Bu=Bu, Ky=Ky, Gn=np.zeros((n, p)), Hz=np.eye(n), Hy=Hy, C=C,
                        P2=np.eye(p), rho=0.0, sigma=1.0, W=None, name=name)


def luenberger(A, B=None, C=None, poles=None, name: str = "luenberger") -> LinearObserver:
    """Pole-placement observer; ``poles`` default :func:`default_poles`."""
    A, B, C, _ = _check(A, B, C)
    n, p = A.shape[0], C.shape[0]
    poles = default_poles(n) if poles is None else np.asarray(poles)
    try:
        L = place_poles(A.T, C.T, poles).gain_matrix.T
    except ValueError as exc:
        raise DesignError(f"Luenberger poles cannot be placed: {exc}") from None
    return LinearObserver(name, "luenberger", _form(name, A - L @ C, B, L, np.zeros((n, p)), C),
                          poles)


def kalman(A, B=None, C=None, D=None, process_noise=1.0, measurement_noise=1e-6,
           name: str = "kalman") -> LinearObserver:
    """Steady-state Kalman filter: process noise of intensity ``process_noise`` through ``D``,
    white measurement noise of intensity ``measurement_noise`` on each output (a number for
    all, or one per output)."""
    A, B, C, D = _check(A, B, C, D)
    if D.shape[1] == 0:
        raise DesignError("the Kalman filter needs the process-noise distribution D")
    Qn = np.atleast_2d(process_noise) * np.eye(D.shape[1])
    intensity = np.broadcast_to(np.asarray(measurement_noise, float), (C.shape[0],))
    if not np.all(np.isfinite(intensity) & (intensity > 0)):
        raise DesignError(f"measurement_noise must be positive, got {measurement_noise!r}")
    Rn = np.diag(intensity)
    try:
        L, _, poles = control.lqe(A, D, C, Qn, Rn)
    except Exception as exc:  # python-control raises several types for a bad pair
        raise DesignError(f"Kalman gain cannot be computed: {exc}") from None
    L = np.asarray(L)
    n, p = A.shape[0], C.shape[0]
    return LinearObserver(name, "kalman", _form(name, A - L @ C, B, L, np.zeros((n, p)), C),
                          np.asarray(poles))


def unknown_input_observer(A, B=None, C=None, E=None, poles=None, name: str = "uio"
                           ) -> LinearObserver:
    """Full-order UIO decoupled from ``E d`` (Chen & Patton); needs ``rank(CE) = rank(E)`` and
    a detectable ``(T A, C)``. With a ``control.StateSpace`` its ``eta*`` inputs are ``E``."""
    A, B, C, E = _check(A, B, C, E)
    n = A.shape[0]
    if E.shape[1] == 0:
        raise DesignError("the unknown-input observer needs the unknown-input matrix E")
    CE = C @ E
    if np.linalg.matrix_rank(CE) < np.linalg.matrix_rank(E):
        raise DesignError("UIO needs rank(CE) = rank(E): the unknown input must show in y")
    H = E @ np.linalg.pinv(CE)  # H C E = E
    T = np.eye(n) - H @ C  # T E = 0
    A1 = T @ A
    poles = default_poles(n) if poles is None else np.asarray(poles)
    try:
        K1 = place_poles(A1.T, C.T, poles).gain_matrix.T
    except ValueError as exc:
        raise DesignError(f"UIO poles cannot be placed for (T A, C): {exc}") from None
    F = A1 - K1 @ C
    K = K1 + F @ H
    return LinearObserver(name, "uio", _form(name, F, T @ B, K, H, C), poles)
