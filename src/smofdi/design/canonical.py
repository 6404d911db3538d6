"""The observer canonical form of Section 3.1: ``x -> T1 x`` with ``C T1^-1 = [0 I_p]`` and
``T1 E = [0; E2]``.

Construction: ``T0 = [N_C'; C]`` with ``N_C`` an orthonormal basis of ``null(C)`` gives
``C T0^-1 = [0 I]`` and ``T0 E = [E1; E2]`` with ``E2 = C E`` of full column rank (matching
condition); then ``T1 = [I, -E1 E2^+; 0, I] T0`` clears the top block while keeping
``C T1^-1 = [0 I]``. The design gain ``L0`` must satisfy ``L0 E2 = 0`` (so that ``T2`` keeps
the fault out of the sliding motion), i.e. ``L0 = L~ N_E'`` with ``N_E`` an orthonormal basis
of the left null space of ``E2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ["CanonicalForm", "canonical_form"]


@dataclass(frozen=True)
class CanonicalForm:
    """Matrices in the coordinates ``T1 x`` (``n - p`` unmeasured, then ``p`` measured).

    Attributes
    ----------
    T1 : (n, n)
    A_bar, B_bar, C_bar, D_bar, E_bar : ``T1 A T1^-1, T1 B, C T1^-1, T1 D, T1 E``
    E2 : (p, q)  bottom block of ``E_bar``
    N_E : (p, p - q)  orthonormal basis of ``{w : w' E2 = 0}``
    """

    T1: np.ndarray
    A_bar: np.ndarray
    B_bar: np.ndarray
    C_bar: np.ndarray
    D_bar: np.ndarray
    E_bar: np.ndarray
    E2: np.ndarray
    N_E: np.ndarray

    @property
    def n(self) -> int:
        return self.A_bar.shape[0]

    @property
    def p(self) -> int:
        return self.C_bar.shape[0]

    def blocks(self):
        """``(A11, A12, A21, A22)`` of eq. (13)'s partition."""
        k = self.n - self.p
        A = self.A_bar
        return A[:k, :k], A[:k, k:], A[k:, :k], A[k:, k:]

    def split(self, M: np.ndarray):
        """Top ``n - p`` and bottom ``p`` rows of a matrix in these coordinates."""
        k = self.n - self.p
        return M[:k], M[k:]


def canonical_form(A, B, C, D, E) -> CanonicalForm:
    """Compute ``T1`` and the transformed matrices (conditions must already hold)."""
    n, p = A.shape[0], C.shape[0]
    N_C = scipy.linalg.null_space(C)  # n x (n - p), orthonormal
    T0 = np.vstack([N_C.T, C])
    E0 = T0 @ E
    E1, E2 = E0[: n - p], E0[n - p:]
    clear = np.eye(n)
    clear[: n - p, n - p:] = -E1 @ np.linalg.pinv(E2)
    T1 = clear @ T0
    T1_inv = np.linalg.inv(T1)
    A_bar = T1 @ A @ T1_inv
    C_bar = C @ T1_inv
    E_bar = T1 @ E
    N_E = scipy.linalg.null_space(E2.T) if E2.shape[1] else np.eye(p)
    return CanonicalForm(T1=T1, A_bar=A_bar, B_bar=T1 @ B, C_bar=C_bar, D_bar=T1 @ D,
                         E_bar=E_bar, E2=E_bar[n - p:], N_E=N_E)
