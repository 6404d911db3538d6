"""Existence conditions of the sliding mode observer (Assumptions 1-2; Edwards & Spurgeon).

For ``xdot = A x + B u + E g``, ``y = C x`` an observer that slides on ``e_y = 0`` and
reconstructs ``g`` exists iff

1. ``C`` has full row rank ``p`` and ``E`` full column rank ``q`` (Assumption 1);
2. ``rank(C E) = rank(E)`` (the matching condition; so ``q <= p``);
3. every invariant zero of ``(A, E, C)`` lies in the open left half-plane (Assumption 2:
   ``rank [sI - A, E; C, 0] = n + q`` for ``Re s >= 0``).

The invariant zeros are computed as the unobservable modes of ``(A11, N_E' A21)`` in the
canonical form (Edwards & Spurgeon 1998, Sliding Mode Control: Theory and Applications,
Section 6.2), which holds for any ``p >= q``; for ``p = q`` they are also the finite
eigenvalues of the Rosenbrock pencil, see :func:`rosenbrock_zeros`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..errors import ConditionError

__all__ = ["check_ranks", "unobservable_modes", "rosenbrock_zeros", "check_detectable",
           "rank"]


def rank(M: np.ndarray, tol: float | None = None) -> int:
    """Numerical rank by SVD, relative tolerance ``max(shape) * eps * sigma_max``."""
    if M.size == 0:
        return 0
    sv = np.linalg.svd(M, compute_uv=False)
    tol = max(M.shape) * np.finfo(float).eps * 1e3 * sv[0] if tol is None else tol
    return int(np.sum(sv > tol))


def check_ranks(C: np.ndarray, E: np.ndarray, what: str) -> None:
    """Conditions 1 and 2; raises :class:`ConditionError` with the numbers and a fix."""
    p, q = C.shape[0], E.shape[1]
    rc = rank(C)
    if rc < p:
        raise ConditionError(
            "rank", f"C must have full row rank: rank(C) = {rc} < p = {p}. Remove the "
            f"redundant measurement(s)")
    re = rank(E)
    if re < q:
        sv = np.linalg.svd(E, compute_uv=False)
        raise ConditionError(
            "rank", f"the unknown-input matrix ({what}) must have full column rank: rank = {re} "
            f"< q = {q} (singular values {np.array2string(sv, precision=3)}); some columns are "
            f"dependent (e.g. two surfaces with the same effect). Merge or drop them")
    if q > p:
        raise ConditionError(
            "matching", f"more unknown inputs ({what}: q = {q}) than outputs (p = {p}): "
            f"rank(CE) = rank(E) cannot hold. Use fewer unknown inputs or more outputs")
    rce = rank(C @ E)
    if rce < re:
        raise ConditionError(
            "matching", f"matching condition fails for {what}: rank(CE) = {rce} < rank(E) = "
            f"{re}. The unknown inputs do not all appear in the measurements: measure more "
            f"states or use fewer unknown inputs")


def unobservable_modes(A11: np.ndarray, A21: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Eigenvalues of ``A11`` that ``A21`` does not observe (all of them when ``A21`` is empty).

    Computed from an orthonormal basis ``N`` of the unobservable subspace (null space of the
    observability matrix), as ``eig(N' A11 N)``.
    """
    k = A11.shape[0]
    if k == 0:
        return np.zeros(0, dtype=complex)
    if A21.shape[0] == 0:
        return np.linalg.eigvals(A11)
    blocks, M = [], A21
    for _ in range(k):
        blocks.append(M)
        M = M @ A11
    O = np.vstack(blocks)
    scale = max(1.0, np.linalg.norm(O, 2))
    N = scipy.linalg.null_space(O, rcond=tol * scale / max(np.linalg.norm(O, 2), 1e-300))
    if N.shape[1] == 0:
        return np.zeros(0, dtype=complex)
    return np.linalg.eigvals(N.T @ A11 @ N)


def rosenbrock_zeros(A: np.ndarray, E: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Finite generalised eigenvalues of ``[A E; C 0] - s [I 0; 0 0]`` (square ``p = q``)."""
    n, q, p = A.shape[0], E.shape[1], C.shape[0]
    if p != q:
        raise ValueError("the Rosenbrock pencil is square only when p = q")
    M = np.block([[A, E], [C, np.zeros((p, q))]])
    N = np.block([[np.eye(n), np.zeros((n, q))], [np.zeros((p, n)), np.zeros((p, q))]])
    values = scipy.linalg.eigvals(M, N)
    return values[np.isfinite(values)]


def check_detectable(A: np.ndarray, C: np.ndarray, tol: float = 1e-9) -> None:
    """PBH test of ``(A, C)``: every mode with ``Re s >= 0`` is observable."""
    n = A.shape[0]
    for s in np.linalg.eigvals(A):
        if s.real >= -tol:
            sv = np.linalg.svd(np.vstack([A - s * np.eye(n), C]), compute_uv=False)
            if sv[-1] <= tol * max(1.0, sv[0]):
                raise ConditionError(
                    "detectability", f"(A, C) is not detectable: the mode s = {s:.4g} is "
                    f"unstable and not seen by the outputs. Measure a state that shows it")
