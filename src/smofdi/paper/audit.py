"""Audit of the numerical claims of Section 4: every published matrix checked by computation.

Each entry is ``{"claim", "published", "computed", "holds", "note"}``; nothing is typed in:
change a published matrix and the verdict follows.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from ..design.conditions import rank, rosenbrock_zeros

__all__ = ["audit_published", "entry", "AUDIT_TOLERANCE"]

#: Relative tolerance for identities between matrices printed to about four digits.
AUDIT_TOLERANCE = 2e-3


def entry(claim: str, published, computed, holds: bool, note: str = "") -> dict:
    def clean(value):
        if isinstance(value, np.ndarray):
            if np.iscomplexobj(value):
                return [[float(v.real), float(v.imag)] for v in value.ravel()]
            return value.tolist()
        if isinstance(value, (np.floating, np.integer)):
            return value.item()
        return value

    return {"claim": claim, "published": clean(published), "computed": clean(computed),
            "holds": bool(holds), "note": note}


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def _identity(claim: str, lhs: np.ndarray, rhs: np.ndarray, what: str) -> dict:
    error = _relative(lhs, rhs)
    return entry(claim, f"printed {what}", error, error <= AUDIT_TOLERANCE,
                 f"relative Frobenius error {error:.2e} (tolerance {AUDIT_TOLERANCE:g} for "
                 f"four printed digits)")


def _lmi_feasibility(A11, A21, D1, D2, L0, lv, repaired: bool) -> float:
    """Smallest ``t`` with ``Phi(P1, P2) <= t I``, ``P1, P2 >= I`` for the given ``L0, l_v``
    (``t < 0``: strictly feasible). ``repaired`` replaces the printed zero (3,3) block by
    ``-gamma^2 I`` with ``gamma`` free."""
    k, p, h = A11.shape[0], A21.shape[0], D1.shape[1]
    P1 = cp.Variable((k, k), symmetric=True)
    P2 = cp.Variable((p, p), symmetric=True)
    t = cp.Variable()
    Ac = A11 + L0 @ A21
    Dt = D1 + L0 @ D2
    g2 = cp.Variable(nonneg=True) if repaired else None
    corner = -g2 * np.eye(h) if repaired else np.zeros((h, h))
    Phi = cp.bmat([[P1 @ Ac + Ac.T @ P1, A21.T @ P2, P1 @ Dt],
                   [P2 @ A21, P2 @ lv + lv.T @ P2, P2 @ D2],
                   [Dt.T @ P1, D2.T @ P2, corner]])
    Phi = 0.5 * (Phi + Phi.T)
    constraints = [Phi << t * np.eye(k + p + h), P1 >> np.eye(k), P2 >> np.eye(p)]
    if repaired:
        constraints.append(g2 <= 1e6)
    problem = cp.Problem(cp.Minimize(t), constraints + [t >= -1e6])
    problem.solve(solver="CLARABEL")
    return float(t.value) if t.value is not None else float("nan")


def audit_published(system, *, tau: float = 0.006, kappa: float = 0.01) -> list[dict]:
    """Check the published Section 4 values of ``system`` (a LinearSystem with ``published``).

    ``tau`` and ``kappa`` are the most favourable bounds for eq. (24): the stuck value itself
    and the amplitude of ``eta``.
    """
    A, B, C, D = system.A, system.B, system.C, system.D
    pub = system.published
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    k = n - p
    out = []
    K = pub["K"]
    poles = np.linalg.eigvals(A - B @ K)
    out.append(entry("the published LQR gain K stabilises the published (A, B)",
                     "u_c = -K x stabilises the vehicle", poles, np.max(poles.real) < 0,
                     f"largest real part of eig(A - B K): {np.max(poles.real):.4g}"))
    ranks = {"rank B": rank(B), "rank C": rank(C), "rank CB": rank(C @ B)}
    holds = ranks["rank B"] == m and ranks["rank C"] == p and ranks["rank CB"] == ranks["rank B"]
    out.append(entry("Assumption 1: B and C full rank, rank(CB) = rank(B)",
                     "satisfied", ranks, holds, f"m = {m}, p = {p}"))
    zeros = rosenbrock_zeros(A, B, C) if p == m else np.array([])
    out.append(entry("Assumption 2: the invariant zeros of (A, B, C) are stable",
                     "satisfied", zeros, bool(np.all(zeros.real < 0)),
                     "finite eigenvalues of the Rosenbrock pencil [A B; C 0]; a zero with "
                     "Re s >= 0 means no stable sliding motion with E = B"))
    T1 = pub["T1"]
    T1i = np.linalg.inv(T1)
    out.append(_identity("T1 A T1^-1 = A_bar", T1 @ A @ T1i, pub["A_bar"], "A_bar"))
    out.append(_identity("T1 B = B_bar", T1 @ B, pub["B_bar"], "B_bar"))
    out.append(_identity("C T1^-1 = C_bar = [0 I]", C @ T1i, pub["C_bar"], "C_bar"))
    out.append(_identity("T1 D = D_bar", T1 @ D, pub["D_bar"], "D_bar"))
    L0, lv = pub["L0"], pub["lv"]
    out.append(_identity("T1 G = [-L0; I]", T1 @ pub["G"], np.vstack([-L0, np.eye(p)]),
                         "[-L0; I] from the printed L0"))
    out.append(_identity("T2 = [I L0; 0 I]", pub["T2"],
                         np.block([[np.eye(k), L0], [np.zeros((p, k)), np.eye(p)]]), "T2"))
    L = pub["L"]
    error_poles = np.linalg.eigvals(A - L @ C)
    out.append(entry("A - L C is Hurwitz (published L)", "stable error dynamics", error_poles,
                     np.max(error_poles.real) < 0,
                     f"largest real part {np.max(error_poles.real):.4g}"))
    B_bar = pub["B_bar"]
    decoupling = float(np.linalg.norm(L0 @ B_bar[k:]))
    out.append(entry("L0 B_bar2 = 0, so T2 B_bar = [0; B_bar2] (the fault stays out of the "
                     "sliding motion)", "T2 B_bar = [0; B_bar2]", decoupling,
                     decoupling <= AUDIT_TOLERANCE * np.linalg.norm(L0) * np.linalg.norm(B_bar),
                     "||L0 B_bar2||; non-zero means the published L0 lets the fault into e1"))
    lv_eigs = np.linalg.eigvals(lv)
    out.append(entry("(14): some P2 > 0 gives P2 l_v + l_v' P2 < 0 (l_v stable)",
                     "l_v stable SND", lv_eigs, bool(np.all(lv_eigs.real < 0)),
                     "holds iff l_v is Hurwitz (Lyapunov)"))
    A_bar = pub["A_bar"]
    A11, A21 = A_bar[:k, :k], A_bar[k:, :k]
    D_bar = pub["D_bar"]
    printed = _lmi_feasibility(A11, A21, D_bar[:k], D_bar[k:], L0, lv, repaired=False)
    out.append(entry("LMI (13) is feasible with the published l_v and L0 (as printed, zero "
                     "(3,3) block)", "feasible", printed, printed < 0,
                     "min t with Phi <= t I over P1, P2 >= I; t >= 0: not strictly feasible. "
                     "A zero diagonal block can never be negative definite"))
    repaired = _lmi_feasibility(A11, A21, D_bar[:k], D_bar[k:], L0, lv, repaired=True)
    out.append(entry("LMI (13) with the (3,3) block -gamma^2 I is feasible with the published "
                     "l_v and L0", "feasible", repaired, repaired < 0,
                     "the bounded-real repair used by smofdi's own design"))
    rho = float(pub["rho"])
    bound = (np.linalg.norm(A21, 2) * 0.0 + np.linalg.norm(B_bar[k:], 2) * tau
             + np.linalg.norm(D_bar[k:], 2) * kappa)
    out.append(entry("rho = 0.01 satisfies eq. (24)", rho, bound, rho >= bound,
                     f"lower bound of eq. (24) with Theta = 0, tau = {tau} (the stuck value), "
                     f"kappa = {kappa}, rho0 = 0: the most favourable case"))
    return out
