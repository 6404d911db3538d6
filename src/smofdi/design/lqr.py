"""LQR state feedback ``u_c = -K x`` on the deviation from trim (Section 2.3, Section 4)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from ..errors import DesignError
from ..models.linear_system import system_matrices
from ..validation import as_matrix

__all__ = ["LQRDesign", "design_lqr", "default_weights", "check_stabilisable"]

#: Bryson's rule scales of the default weights: the deviation at which each state or input
#: costs one unit. Rates 0.05 rad/s, angles 0.5 deg, deflections 2 deg.
DEFAULT_STATE_SCALE = np.array([0.05, 0.05, 0.05] + [math.radians(0.5)] * 3)
DEFAULT_INPUT_SCALE = np.full(4, math.radians(2.0))


@dataclass(frozen=True)
class LQRDesign:
    """Result of :func:`design_lqr`.

    Attributes
    ----------
    K : (m, n) ndarray  gain of ``u_c = -K x``
    P : (n, n) ndarray  stabilising solution of ``A'P + PA - P B R^-1 B' P + Q = 0``
    poles : (n,) complex ndarray  eigenvalues of ``A - B K``
    Q, R : weights used
    """

    K: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    Q: np.ndarray
    R: np.ndarray


def default_weights(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's-rule ``Q = diag(1/x_max^2)``, ``R = diag(1/u_max^2)`` (see the scales above)."""
    if n == DEFAULT_STATE_SCALE.size and m == DEFAULT_INPUT_SCALE.size:
        return np.diag(DEFAULT_STATE_SCALE**-2.0), np.diag(DEFAULT_INPUT_SCALE**-2.0)
    return np.eye(n), np.eye(m)


def check_stabilisable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> None:
    """PBH test: ``rank [A - s I, B] = n`` for every eigenvalue ``s`` with ``Re s >= 0``."""
    n = A.shape[0]
    for s in np.linalg.eigvals(A):
        if s.real >= -tol:
            M = np.hstack([A - s * np.eye(n), B])
            sv = np.linalg.svd(M, compute_uv=False)
            if sv[-1] <= tol * max(1.0, sv[0]):
                raise DesignError(
                    f"(A, B) is not stabilisable: the mode at s = {s:.4g} is unstable and "
                    f"not reachable from the inputs (PBH rank test). Add an input that acts "
                    f"on it or change the model"
                )


def design_lqr(A, B=None, Q=None, R=None) -> LQRDesign:
    """LQR gain by ``control.lqr`` for the linearised plant.

    Parameters
    ----------
    A : (n, n) array_like, or a ``control.StateSpace`` (its inputs other than ``eta*``)
    B : (n, m) array_like
    Q : (n, n) array_like, optional  state weight (default :func:`default_weights`)
    R : (m, m) array_like, optional  input weight

    Raises
    ------
    DesignError
        When ``(A, B)`` is not stabilisable or the weights are not symmetric
        (``Q >= 0``, ``R > 0``).
    """
    try:
        if isinstance(A, control.StateSpace):
            A, B, _, _ = system_matrices(A)
        else:
            A, B, _, _ = system_matrices(A, B, np.zeros((0, np.shape(A)[0])))
    except ValueError as exc:
        raise DesignError(str(exc)) from None
    n, m = B.shape
    Q0, R0 = default_weights(n, m)
    Q = Q0 if Q is None else as_matrix("Q", Q, (n, n))
    R = R0 if R is None else as_matrix("R", R, (m, m))
    if not np.allclose(Q, Q.T) or np.min(np.linalg.eigvalsh(Q)) < -1e-12:
        raise DesignError("Q must be symmetric positive semidefinite")
    if not np.allclose(R, R.T) or np.min(np.linalg.eigvalsh(R)) <= 0:
        raise DesignError("R must be symmetric positive definite")
    check_stabilisable(A, B)
    K, P, poles = control.lqr(A, B, Q, R)
    K, P = np.asarray(K), np.asarray(P)
    if np.max(np.real(poles)) >= 0:
        raise DesignError(
            f"LQR closed loop is not stable (pole {poles[np.argmax(poles.real)]:.4g}); "
            f"(Q^(1/2), A) may have an unobservable mode on the imaginary axis: add weight on it"
        )
    for array in (K, P, Q, R):
        array.setflags(write=False)
    return LQRDesign(K=K, P=P, poles=np.asarray(poles), Q=Q, R=R)
