"""Explicit Runge-Kutta methods as data: Butcher tableaus with an optional dense output.

The compiled stepping loop of :mod:`smofdi.simulation.core` reads a :class:`Tableau`; a new
method is a new tableau, not a new loop. A step of size ``h`` from ``(t, y)`` evaluates the
stages

.. math:: k_i = f\\Big(t + c_i h,\\; y + h \\sum_{q < i} A_{iq} k_q\\Big),
          \\qquad y_{1} = y + h \\sum_i b_i k_i ,

and, where the method has one, the dense output (continuous extension)

.. math:: y(t + \\theta h) = y + h \\sum_q k_q \\sum_{d=1}^{D} P_{q,d-1} \\theta^d,
          \\qquad 0 \\le \\theta \\le 1,

which may need extra stages beyond the step's own (``dense_stages > stages``).
"""

from __future__ import annotations

from math import comb
from typing import NamedTuple

import numpy as np
from scipy.integrate._ivp import dop853_coefficients

__all__ = ["Tableau", "RK4", "DOP853", "TABLEAUS", "tableau"]


class Tableau(NamedTuple):
    """An explicit Runge-Kutta method.

    Attributes
    ----------
    A : (S, S) ndarray  stage coefficients (strictly lower triangular)
    b : (S,) ndarray  solution weights (zero beyond ``stages``)
    c : (S,) ndarray  stage times
    P : (S, D) ndarray  dense-output polynomial coefficients of ``theta**1 .. theta**D``
        (``D = 0``: no dense output)
    stages : int  stages of one step; the rows beyond serve the dense output
    fsal : bool  stage ``stages`` is ``f(t + h, y1)`` ("first same as last"): it is the next
        step's first stage where nothing changes between the steps
    """

    A: np.ndarray
    b: np.ndarray
    c: np.ndarray
    P: np.ndarray
    stages: int
    fsal: bool

    @property
    def dense(self) -> bool:
        return self.P.shape[1] > 0

    @property
    def dense_stages(self) -> int:
        """Stages needed for a step with dense output."""
        return self.A.shape[0] if self.dense else self.stages


def _array(values) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64)


RK4 = Tableau(
    A=_array([[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0],
              [0.0, 0.0, 1.0, 0.0]]),
    b=_array([1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0]),
    c=_array([0.0, 0.5, 0.5, 1.0]),
    P=np.zeros((4, 0)),
    stages=4, fsal=False)


def _dop853() -> Tableau:
    """Dormand & Prince's 8th-order pair with its 7th-order dense output (Hairer, Norsett &
    Wanner, Solving ODEs I, 1993, section II.10), from scipy's coefficients.

    scipy writes the interpolant in the nested form ``y + theta (F0 + (1 - theta) (F1 +
    theta (F2 + ... (1 - theta) (F5 + theta F6))))`` with ``F0 = h sum b k``,
    ``F1 = h k_0 - F0``, ``F2 = 2 F0 - h (k_12 + k_0)``, ``F3..F6 = h D k``; each ``F_r`` is
    linear in the stages, so expanding the products gives the power form ``P``.
    """
    S = dop853_coefficients.N_STAGES_EXTENDED  # 16
    stages = dop853_coefficients.N_STAGES  # 12
    b = np.zeros(S)
    b[:stages] = dop853_coefficients.B
    e0, e12 = np.eye(S)[0], np.eye(S)[stages]
    W = np.vstack([b, e0 - b, 2.0 * b - e12 - e0, dop853_coefficients.D])  # (7, S)
    degree = W.shape[0]
    # phi_r(theta) = theta^(1 + floor(r/2)) (1 - theta)^floor((r + 1)/2) -> powers 1..7
    Phi = np.zeros((degree, degree))
    for r in range(degree):
        a, m = 1 + r // 2, (r + 1) // 2
        for j in range(m + 1):  # theta^a (1 - theta)^m = sum_j C(m, j) (-1)^j theta^(a + j)
            Phi[r, a + j - 1] += comb(m, j) * (-1) ** j
    return Tableau(A=_array(dop853_coefficients.A), b=_array(b),
                   c=_array(dop853_coefficients.C), P=_array(W.T @ Phi), stages=stages,
                   fsal=True)


DOP853 = _dop853()

#: the integration methods of the simulation engine, by name
TABLEAUS: dict[str, Tableau] = {"rk4": RK4, "dop853": DOP853}


def tableau(method: str) -> Tableau:
    """The tableau of ``method`` (``"rk4"`` or ``"dop853"``)."""
    try:
        return TABLEAUS[method]
    except KeyError:
        raise ValueError(f"unknown method {method!r}; choose one of {tuple(TABLEAUS)}") from None
