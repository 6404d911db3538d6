"""LMI synthesis of the sliding-motion gain, eqs. (13)-(14), with cvxpy.

Variables ``P1 = P1' > 0``, ``P2 = P2' > 0``, ``Y = P1 L~`` (so ``L0 = P1^-1 Y N_E'``, which
keeps ``L0 E2 = 0``) and ``gamma^2``. The error-system matrix of the measured states is
``l_v = -a I`` (a stable symmetric negative definite matrix, as eq. (14) asks), with the
smallest ``a`` in 1, 2, 4, ... for which the LMI is feasible.

Two changes to eq. (13) as printed, both needed for a solvable strict LMI:

* the (3, 3) block is ``-gamma^2 I`` instead of ``0`` (a zero diagonal block can never be
  negative definite); ``gamma`` is then the L2 gain from ``eta`` to ``e_1`` (bounded-real
  lemma), and the synthesis minimises it;
* the (1, 1) block gains ``+ I`` (the performance output ``e_1``), which fixes the scale of the
  otherwise homogeneous problem.

Minimising ``gamma`` alone drives the sliding poles ``eig(A11 + L0 A21)`` towards minus
infinity (huge gains, a stiff observer); an LMI region keeps them in the disk
``|s| <= pole_radius``: ``[-r P1, P1 Ac; Ac' P1, -r P1] <= 0`` with ``Ac = A11 + L0 A21``
(Chilali & Gahinet 1996), and a decay-rate constraint ``P1 Ac + Ac' P1 <= -2 d P1`` keeps
them left of ``Re s = -d``. Invariant zeros that ``L0`` cannot move must lie in that region.

Every constraint carries an explicit margin ``Phi <= -eps I``, ``P_i >= eps I``; the solver
must report ``optimal``; every block is re-checked with ``eigvalsh`` after the solve and the
achieved margin is stored.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..errors import LMIError

__all__ = ["LMISolution", "solve_sliding_lmi", "phi_matrix", "SOLVERS"]

SOLVERS = ("CLARABEL", "SCS")


@functools.cache
def _installed() -> tuple[str, ...]:
    """cvxpy's installed solvers, asked once per process (each question imports and probes
    every solver: about 3 ms, paid twice per LMI solve otherwise)."""
    return tuple(cp.installed_solvers())


@dataclass(frozen=True)
class LMISolution:
    """Result of :func:`solve_sliding_lmi`.

    Attributes
    ----------
    P1, P2 : solved Lyapunov matrices
    L0 : (n-p, p)  sliding-motion gain, ``L0 E2 = 0``
    lv : (p, p)  ``-a I``
    gamma : float  L2 gain bound from eta to e1 (0 when no disturbance is left)
    margin : float  achieved ``min(-eig(Phi), eig(P1), eig(P2))``
    solver, status : str
    eps, pole_radius, decay_rate : the strictness margin and the sliding-pole region asked for
    """

    P1: np.ndarray
    P2: np.ndarray
    L0: np.ndarray
    lv: np.ndarray
    gamma: float
    margin: float
    solver: str
    status: str
    eps: float = 0.0
    pole_radius: float = np.inf
    decay_rate: float = 0.0


def phi_matrix(P1, P2, L0, lv, A11, A21, D1, D2, gamma, output_weight: bool = True):
    """The matrix ``Phi`` of eq. (13) (with the two changes above) for given values."""
    k, h = A11.shape[0], D1.shape[1]
    Ac = A11 + L0 @ A21
    Phi11 = P1 @ Ac + Ac.T @ P1 + (np.eye(k) if output_weight else 0.0)
    Phi12 = A21.T @ P2
    Phi13 = P1 @ (D1 + L0 @ D2)
    Phi22 = P2 @ lv + lv.T @ P2
    Phi23 = P2 @ D2
    Phi33 = -gamma**2 * np.eye(h)
    return np.block([[Phi11, Phi12, Phi13], [Phi12.T, Phi22, Phi23], [Phi13.T, Phi23.T, Phi33]])


def _region_holds(P1, Ac, radius: float, decay: float) -> bool:
    """Re-check of the pole-region LMIs at the solution (Chilali & Gahinet): the disk
    ``[-r P1, P1 Ac; Ac' P1, -r P1] <= 0`` and the decay rate ``P1 Ac + Ac' P1 + 2 d P1 <= 0``,
    to the solver's accuracy relative to ``P1``."""
    scale = np.max(np.linalg.eigvalsh(P1))
    disk = np.block([[-radius * P1, P1 @ Ac], [Ac.T @ P1, -radius * P1]])
    if np.max(np.linalg.eigvalsh(0.5 * (disk + disk.T))) > 1e-7 * radius * scale:
        return False
    if decay > 0:
        S = P1 @ Ac + Ac.T @ P1 + 2.0 * decay * P1
        if np.max(np.linalg.eigvalsh(0.5 * (S + S.T))) > 1e-7 * max(decay, 1.0) * scale:
            return False
    return True


def _solve_once(a, A11, A21, D1, D2, N_E, eps, solver, radius, decay):
    k, p, h, r = A11.shape[0], A21.shape[0], D1.shape[1], N_E.shape[1]
    P1 = cp.Variable((k, k), symmetric=True) if k else None
    P2 = cp.Variable((p, p), symmetric=True)
    Y = cp.Variable((k, r)) if k and r else None
    g2 = cp.Variable(nonneg=True) if h else None
    blocks = []
    if k:
        YA = Y @ N_E.T @ A21 if Y is not None else np.zeros((k, k))
        YD = Y @ N_E.T @ D2 if Y is not None else np.zeros((k, h))
        blocks.append([P1 @ A11 + YA + (P1 @ A11 + YA).T + np.eye(k), A21.T @ P2]
                      + ([P1 @ D1 + YD] if h else []))
    row2 = [(A21.T @ P2).T] if k else []
    row2 += [-2.0 * a * P2] + ([P2 @ D2] if h else [])
    blocks.append(row2)
    if h:
        row3 = ([(P1 @ D1 + YD).T] if k else []) + [(P2 @ D2).T, -g2 * np.eye(h)]
        blocks.append(row3)
    # cvxpy's PSD constraint holds the symmetric part (X + X')/2 already, and the blocks are
    # written symmetric: a second symmetrisation only doubled the expression tree (the conic
    # data are bit-identical without it, and the compilation takes a quarter less)
    Phi = cp.bmat(blocks)
    size = Phi.shape[0]
    constraints = [Phi << -eps * np.eye(size), P2 >> eps * np.eye(p)]
    if k:
        constraints.append(P1 >> eps * np.eye(k))
        PAc = P1 @ A11 + YA
        disk = cp.bmat([[-radius * P1, PAc], [PAc.T, -radius * P1]])
        constraints.append(disk << 0)
        if decay > 0:
            constraints.append(PAc + PAc.T + 2.0 * decay * P1 << 0)
    regulariser = cp.trace(P2) + (cp.trace(P1) if k else 0)
    objective = cp.Minimize(g2 + 1e-6 * regulariser if h else regulariser)
    problem = cp.Problem(objective, constraints)
    try:
        with warnings.catch_warnings():  # an inaccurate status is handled below
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=solver)
    except (cp.error.SolverError, ValueError) as exc:
        return None, f"{solver} failed: {exc}"
    if problem.status != cp.OPTIMAL:
        return None, f"{solver} status {problem.status}"
    values = (P1.value if k else np.zeros((0, 0)), P2.value,
              Y.value if Y is not None else np.zeros((k, r)),
              float(np.sqrt(max(g2.value, 0.0))) if h else 0.0)
    return values, problem.status


def solve_sliding_lmi(A11, A21, D1, D2, N_E, *, solver: str | None = None, eps: float = 1e-6,
                      lv_rate: float | None = None, pole_radius: float = 20.0,
                      decay_rate: float = 0.0) -> LMISolution:
    """Solve (13)-(14) for ``P1, P2, L0`` with ``l_v = -a I``.

    Parameters
    ----------
    A11 : (n-p, n-p), A21 : (p, n-p)  blocks of ``A_bar``
    D1 : (n-p, h), D2 : (p, h)  disturbance not in the unknown-input matrix
    N_E : (p, p-q)  left null space of ``E2``
    solver : ``"CLARABEL"`` or ``"SCS"``; default Clarabel, then SCS
    eps : strictness margin
    lv_rate : ``a`` of ``l_v = -a I``; default the smallest feasible power of two
    pole_radius : the sliding poles are placed in ``|s| <= pole_radius`` [rad/s]
    decay_rate : and left of ``Re s = -decay_rate``

    Raises
    ------
    LMIError
        When no solver returns an optimal, re-checked solution; names the statuses.
    """
    solvers = (solver.upper(),) if solver else SOLVERS
    for name in solvers:
        if name not in _installed():
            if solver:
                raise LMIError(f"solver {solver!r} is not installed; installed: "
                               f"{list(_installed())}")
    rates = (float(lv_rate),) if lv_rate is not None else tuple(2.0**i for i in range(15))
    statuses = []
    k, p = A11.shape[0], A21.shape[0]
    for a in rates:
        for name in solvers:
            values, status = _solve_once(a, A11, A21, D1, D2, N_E, eps, name, pole_radius,
                                         decay_rate)
            if values is None:
                statuses.append(f"a={a:g}: {status}")
                continue
            P1, P2, Y, gamma = values
            P1, P2 = 0.5 * (P1 + P1.T), 0.5 * (P2 + P2.T)
            L0 = np.linalg.solve(P1, Y) @ N_E.T if k and Y.size else np.zeros((k, p))
            lv = -a * np.eye(p)
            Phi = phi_matrix(P1, P2, L0, lv, A11, A21, D1, D2, gamma * (1 + 1e-9))
            margins = [-np.max(np.linalg.eigvalsh(Phi)), np.min(np.linalg.eigvalsh(P2))]
            if k:
                margins.append(np.min(np.linalg.eigvalsh(P1)))
            if k and not _region_holds(P1, A11 + L0 @ A21, pole_radius, decay_rate):
                statuses.append(f"a={a:g}: {name} pole-region re-check failed")
                continue
            margin = float(min(margins))
            if margin <= 0:
                statuses.append(f"a={a:g}: {name} optimal but the re-check failed "
                                f"(margin {margin:.3g})")
                continue
            for array in (P1, P2, L0, lv):
                array.setflags(write=False)
            return LMISolution(P1, P2, L0, lv, gamma, margin, name, status, eps, pole_radius,
                               decay_rate)
    raise LMIError("the sliding-motion LMI (13)-(14) is infeasible or unsolved: "
                   + "; ".join(statuses[-4:]))
