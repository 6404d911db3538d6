"""The flight computer's control allocation after a reconfiguration, compiled.

After an isolated fault the demanded moments ``v = B_v D u_K`` of the controller's command
``u_K`` are re-allocated over the surfaces as they now work (``Lambda = diag(lambda_hat)``,
eq. (5)), about the commands ``u_t`` that hold the trim's moments with the failed surface
where it is:

.. math::
    \\min_u \\; \\tfrac12 \\lVert B_v \\Lambda (u - u_t) - v \\rVert^2
        + \\tfrac{\\epsilon}{2} \\lVert u - u_t - u_K \\rVert^2
    \\quad \\text{s.t.} \\quad \\underline u \\le u \\le \\overline u,

a strictly convex quadratic programme ``min 1/2 u'Hu + g'u`` over a box with ``H = Lambda
B_v' B_v Lambda + epsilon I`` and ``g = -Lambda B_v' (B_v Lambda u_t + v) - epsilon (u_t +
u_K)``. With at most
four surfaces it is solved exactly inside the loop by :func:`box_qp`: its Karush-Kuhn-Tucker
conditions are necessary and sufficient, so the one assignment of every variable to *free*,
*at its lower bound* or *at its upper bound* whose equality-constrained solution is inside
the box with multipliers of the right sign is the unique minimiser, the same point a QP
solver returns (the tests check it against daqp and OSQP through qpsolvers). The free
assignment is tried first: while no limit binds, one linear solve.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["box_qp", "MAX_VARIABLES"]

#: the largest box QP :func:`box_qp` enumerates (3^4 = 81 active sets)
MAX_VARIABLES = 4


@numba.njit(cache=True, nogil=True)
def _solve(M, b, count, x):  # pragma: no cover - compiled
    """Solve ``M[:count, :count] x = b[:count]`` in place by Gaussian elimination with partial
    pivoting (``M`` and ``b`` are overwritten); false when singular."""
    for c in range(count):
        pivot = c
        for r in range(c + 1, count):
            if abs(M[r, c]) > abs(M[pivot, c]):
                pivot = r
        if M[pivot, c] == 0.0:
            return False
        if pivot != c:
            for k in range(count):
                M[c, k], M[pivot, k] = M[pivot, k], M[c, k]
            b[c], b[pivot] = b[pivot], b[c]
        for r in range(c + 1, count):
            ratio = M[r, c] / M[c, c]
            for k in range(c, count):
                M[r, k] -= ratio * M[c, k]
            b[r] -= ratio * b[c]
    for c in range(count - 1, -1, -1):
        acc = b[c]
        for k in range(c + 1, count):
            acc -= M[c, k] * x[k]
        x[c] = acc / M[c, c]
    return True


@numba.njit(cache=True, nogil=True)
def box_qp(H, g, lower, upper, x, work, best, state, index):  # pragma: no cover - compiled
    """``x = argmin 1/2 x'Hx + g'x`` subject to ``lower <= x <= upper`` (``H`` symmetric
    positive definite, ``m <= MAX_VARIABLES``; a variable with ``lower == upper`` is held
    there). Scratch: ``work (m, m + 2)``, ``best (m,)``, ``state, index (m,)`` int64.
    Returns the number of the active-set assignment tried (1: no limit binds); 0 when no
    assignment met the conditions to rounding, and then ``x`` is the feasible candidate of
    least cost."""
    m = g.shape[0]
    scale = 0.0
    for i in range(m):
        scale = max(scale, abs(H[i, i]))
    tol = 1e-9 * max(scale, 1e-300)
    free_count = 0
    for i in range(m):
        if lower[i] == upper[i]:
            state[i] = 1  # held
        else:
            index[free_count] = i
            free_count += 1
    total = 1
    for _ in range(free_count):
        total *= 3
    best_cost = np.inf
    for code in range(total):
        rest = code
        for q in range(free_count):  # 0 free, 1 at the lower bound, 2 at the upper bound
            state[index[q]] = rest % 3
            rest //= 3
        count = 0
        for i in range(m):  # the fixed variables, and the free ones' system
            if state[i] == 1:
                x[i] = lower[i]
            elif state[i] == 2:
                x[i] = upper[i]
        for i in range(m):
            if state[i] != 0:
                continue
            acc = -g[i]
            for k in range(m):
                if state[k] != 0:
                    acc -= H[i, k] * x[k]
            c = 0
            for k in range(m):
                if state[k] == 0:
                    work[count, c] = H[i, k]
                    c += 1
            work[count, m] = acc
            count += 1
        if count > 0:
            for r in range(count):
                work[r, m + 1] = work[r, m]
            rhs = work[:, m + 1]
            sol = work[:, m]
            if not _solve(work, rhs, count, sol):
                continue
            c = 0
            for i in range(m):
                if state[i] == 0:
                    x[i] = sol[c]
                    c += 1
        feasible = True
        for i in range(m):
            span = 1e-12 * max(1.0, abs(lower[i]), abs(upper[i]))
            if x[i] < lower[i] - span or x[i] > upper[i] + span:
                feasible = False
        if not feasible:
            continue
        optimal = True
        cost = 0.0
        for i in range(m):
            grad = g[i]
            for k in range(m):
                grad += H[i, k] * x[k]
            cost += x[i] * (g[i] + 0.5 * (grad - g[i]))
            held = lower[i] == upper[i]
            if not held and ((state[i] == 1 and grad < -tol) or (state[i] == 2 and grad > tol)):
                optimal = False
        if optimal:
            return code + 1
        if cost < best_cost:
            best_cost = cost
            for i in range(m):
                best[i] = x[i]
    for i in range(m):
        x[i] = best[i] if best_cost < np.inf else min(max(0.0, lower[i]), upper[i])
    return 0
