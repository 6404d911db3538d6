"""The interface through which observers run inside the simulation loop.

Every observer of this package (the sliding mode observer of eqs. (10)-(11), Luenberger,
Kalman, unknown-input) is a linear system driven by the command ``u_c`` and the measurement
``y``, plus an optional unit-vector injection:

.. math::
    \\dot z = F z + B_u u_c + K_y y + G_n \\nu, \\qquad
    \\hat x = H_z z + H_y y, \\qquad e_y = y - C \\hat x, \\qquad
    \\nu = \\rho \\frac{P_2 e_y}{\\lVert P_2 e_y \\rVert + \\sigma}

with ``rho = 0`` for observers without a switching term. All signals are deviations from the
trim point. The fault estimate is ``g_hat = W nu`` when the observer gives one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["ObserverForm", "Observer", "pack_observers"]


@dataclass(frozen=True)
class ObserverForm:
    """Matrices of the generic observer above (shapes: n states, m inputs, p outputs, nz
    observer states).

    Attributes
    ----------
    F : (nz, nz)   Bu : (nz, m)   Ky : (nz, p)   Gn : (nz, p)
    Hz : (n, nz)   Hy : (n, p)    C : (p, n)     P2 : (p, p)
    rho, sigma : float   switching gain and boundary layer of eq. (11)
    W : (q, p) or None   reconstruction ``g_hat = W nu``
    name : str
    """

    F: np.ndarray
    Bu: np.ndarray
    Ky: np.ndarray
    Gn: np.ndarray
    Hz: np.ndarray
    Hy: np.ndarray
    C: np.ndarray
    P2: np.ndarray
    rho: float
    sigma: float
    W: np.ndarray | None = None
    name: str = "observer"

    @property
    def nz(self) -> int:
        return self.F.shape[0]

    def stiffness(self) -> float:
        """Largest |eigenvalue| of the observer's linear part inside the boundary layer,
        ``F - (rho/sigma) G_n P_2 C H_z`` (the rate an explicit step must resolve)."""
        M = self.F.copy()
        if self.rho > 0:
            M = M - (self.rho / self.sigma) * self.Gn @ self.P2 @ self.C @ self.Hz
        return float(np.max(np.abs(np.linalg.eigvals(M)))) if M.size else 0.0


@runtime_checkable
class Observer(Protocol):
    """Anything with a name and an :class:`ObserverForm`."""

    name: str

    def observer_form(self) -> ObserverForm: ...


def pack_observers(forms, n: int, m: int, p: int) -> tuple:
    """The observers' matrices stacked (zero-padded to the largest ``nz``) in the tuple
    layout the compiled kernels read: ``(F, Bu, Ky, Gn, Hz, Hy, Ez, Ey, P2, rho, sigma, nz)``
    with ``Ez = C Hz`` and ``Ey = I - C Hy``, so that ``e_y = Ey y - Ez z`` without xhat."""
    no = len(forms)
    nz = max([f.nz for f in forms], default=1)
    F = np.zeros((no, nz, nz))
    Bu = np.zeros((no, nz, m))
    Ky, Gn = np.zeros((no, nz, p)), np.zeros((no, nz, p))
    Hz, Hy = np.zeros((no, n, nz)), np.zeros((no, n, p))
    Ez, Ey, P2 = np.zeros((no, p, nz)), np.zeros((no, p, p)), np.zeros((no, p, p))
    for o, f in enumerate(forms):
        k = f.nz
        F[o, :k, :k], Bu[o, :k], Ky[o, :k], Gn[o, :k] = f.F, f.Bu, f.Ky, f.Gn
        Hz[o, :, :k], Hy[o], P2[o] = f.Hz, f.Hy, f.P2
        Ez[o, :, :k], Ey[o] = f.C @ f.Hz, np.eye(p) - f.C @ f.Hy
    rho = np.array([f.rho for f in forms], dtype=float)
    sigma = np.array([max(f.sigma, 1e-300) for f in forms], dtype=float)
    return (F, Bu, Ky, Gn, Hz, Hy, Ez, Ey, P2, rho, sigma,
            np.array([f.nz for f in forms], dtype=np.int64))
