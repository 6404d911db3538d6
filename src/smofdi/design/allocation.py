"""Control allocation and the reconfiguration after an isolated actuator fault.

After a fault a surface ``i`` acts as ``lambda_i u_i + f_i`` (eq. (5): ``lambda = 0`` and
``f`` its position for a stuck surface, ``lambda`` its remaining effectiveness for a PLOE,
``f`` the offset for a bias). The flight computer then

1. checks that the surfaces left can hold the trim's moments against the failed one within
   part of their travel (the attainable-moment check: :func:`attainable` on the linear
   moments ``B_v``, the rows of ``B`` of the angular rates, :func:`moment_rows`;
   :func:`trim_surfaces` on the plant's own), which gives the trim commands ``u_t``;
2. designs the LQR of eq. (26) again for the surfaces left (:func:`redesigned_gain`), with
   the moments' derivative at ``u_t`` (:func:`effectiveness`);
3. allocates that gain's demanded moments over the surfaces about ``u_t``, within their
   travel: a box-constrained least-squares QP, solved by qpsolvers (daqp) in
   :func:`allocate` and inside the compiled loop by :mod:`smofdi.simulation.allocation`.

:func:`reconfigure` does all three and returns the :class:`Reconfiguration` the loop runs,
with the check's deficit and the poles of the reconfigured linear loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Allocation", "Reconfiguration", "allocate", "attainable", "moment_rows",
           "effectiveness", "reconfigure", "redesigned_gain", "regularisation",
           "trim_check", "trim_surfaces", "MODES"]

#: how a reconfiguration treats the surfaces it names: ``stuck`` (left out, its position
#: compensated), ``ploe`` (kept, scaled by lambda_hat), ``bias`` (kept, its offset
#: compensated), ``conservative`` (an ambiguous isolation: every candidate held still, the
#: others allocated) and ``lost`` (a fault of no known kind: the surface left out, its last
#: reconstructed position compensated)
MODES = ("stuck", "ploe", "bias", "conservative", "lost")

#: the allocation's pull towards the LQR's own command, relative to ``||B_v||_F^2``: small
#: enough that the moments are matched to ~1e-7 of their size, large enough that the QP is
#: strictly convex (a unique command where surfaces are redundant)
REGULARISATION = 1e-9

#: the attainable-moment check: the healthy surfaces cancel the failed one's moment when the
#: deficit is below this fraction of that moment (and 1e-9 in absolute terms)
FEASIBLE_FRACTION = 1e-3
#: and they must do it within this fraction of their travel about trim, the rest kept for
#: the regulation: a surface held near its limit can still act one way only (on the
#: winged-cone, a rudder stuck at 0.3 rad off trim leaves the other holding the trim at 85 %
#: of its travel, and it saturates regulating beta: the vehicle diverges)
TRAVEL_FRACTION = 0.8


def moment_rows(state_names) -> tuple[int, ...]:
    """The rows of ``B`` that are moments: those of the angular rates (``omega_*``) when the
    plant names them, else every row."""
    rows = tuple(i for i, name in enumerate(state_names) if str(name).startswith("omega"))
    return rows or tuple(range(len(state_names)))


def regularisation(Bv: np.ndarray) -> float:
    """The allocation's ``epsilon`` for the moment matrix ``Bv``."""
    return REGULARISATION * max(float(np.sum(np.asarray(Bv, float) ** 2)), 1e-300)


@dataclass(frozen=True)
class Allocation:
    """One solved allocation: the commands ``u (m,)``, the moments they make
    ``Bv (lam u + f)``, the demanded ``v`` and the ``deficit = v - moment`` (its norm:
    ``deficit_norm``); ``feasible`` when the deficit is within :data:`FEASIBLE_FRACTION` of
    the moment asked of the surfaces; ``solver`` the QP solver used."""

    u: np.ndarray
    moment: np.ndarray
    demanded: np.ndarray
    deficit: np.ndarray
    feasible: bool
    solver: str

    @property
    def deficit_norm(self) -> float:
        return float(np.linalg.norm(self.deficit))


def _bounds(lower, upper, m: int) -> tuple[np.ndarray, np.ndarray]:
    lower = np.broadcast_to(np.asarray(lower, float), (m,)).copy()
    upper = np.broadcast_to(np.asarray(upper, float), (m,)).copy()
    if np.any(lower > upper) or not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ValueError(f"allocation bounds must be finite with lower <= upper, got lower "
                         f"{lower.tolist()}, upper {upper.tolist()}")
    return lower, upper


def allocate(Bv, v, lower, upper, *, lam=None, f=None, preferred=None, epsilon=None,
             solver: str = "daqp") -> Allocation:
    """Allocate the moments ``v (k,)`` over ``m`` surfaces: ``u = argmin 1/2 ||Bv (lam u +
    f) - v||^2 + epsilon/2 ||u - preferred||^2`` within ``lower <= u <= upper``, by qpsolvers
    (``solver``: ``daqp``, ``osqp``, ``clarabel`` ...).

    Bv : (k, m)   lam, f : (m,) effectiveness and fixed part (default 1 and 0)
    preferred : (m,) the command to stay near where surfaces are redundant (default 0)
    epsilon : default :func:`regularisation` of ``Bv``
    """
    import qpsolvers

    Bv = np.atleast_2d(np.asarray(Bv, float))
    k, m = Bv.shape
    v = np.broadcast_to(np.asarray(v, float), (k,))
    lam = np.ones(m) if lam is None else np.broadcast_to(np.asarray(lam, float), (m,))
    f = np.zeros(m) if f is None else np.broadcast_to(np.asarray(f, float), (m,))
    preferred = np.zeros(m) if preferred is None else np.asarray(preferred, float)
    lower, upper = _bounds(lower, upper, m)
    eps = regularisation(Bv) if epsilon is None else float(epsilon)
    A = Bv * lam  # Bv Lambda
    # 1/2 u'Hu + g'u with H = Lambda Bv'Bv Lambda + eps I, g = Lambda Bv'(Bv f - v) - eps u_p
    H = A.T @ A + eps * np.eye(m)
    g = A.T @ (Bv @ f - v) - eps * preferred
    u = qpsolvers.solve_qp(H, g, lb=lower, ub=upper, solver=solver)
    if u is None:
        raise RuntimeError(f"the allocation QP ({solver}) found no solution")
    u = np.clip(np.asarray(u, float), lower, upper)
    moment = Bv @ (lam * u + f)
    deficit = v - moment
    asked = float(np.linalg.norm(v - Bv @ f))
    feasible = bool(np.linalg.norm(deficit) <= max(FEASIBLE_FRACTION * asked, 1e-9))
    return Allocation(u, moment, v, deficit, feasible, solver)


def attainable(Bv, lower, upper, *, lam, f, travel: float = TRAVEL_FRACTION,
               solver: str = "daqp") -> Allocation:
    """The attainable-moment check of a reconfiguration: can the surfaces, within the
    fraction ``travel`` of ``[lower, upper]`` (deviations from trim; a held surface, with
    ``lower == upper``, stays where it is held), hold the trim's moments, ``Bv (lam u + f) =
    0``, against the failed surfaces' fixed part ``f``? ``feasible`` says so; the
    ``deficit`` is the moment they cannot make."""
    Bv = np.atleast_2d(np.asarray(Bv, float))
    lower, upper = _bounds(lower, upper, Bv.shape[1])
    moving = lower != upper
    lower[moving] *= travel
    upper[moving] *= travel
    return allocate(Bv, np.zeros(Bv.shape[0]), lower, upper, lam=lam, f=f, solver=solver)


def trim_surfaces(moments, lower, upper, *, lam, f, start, travel: float = TRAVEL_FRACTION
                  ) -> Allocation:
    """The attainable-moment check on the plant's own moments: the commands ``u`` within
    the fraction ``travel`` of ``[lower, upper]`` (held surfaces stay put) that bring
    ``moments(lam u + f)`` (the moment rows of the plant's derivative at the trim state, as a
    function of the applied deflections' deviation from trim) closest to zero, by
    ``scipy.optimize.least_squares`` from ``start``. On the linear design model this is
    :func:`attainable`; on the nonlinear vehicle the surfaces' moments are not linear in the
    deflection, and a stuck surface's compensation computed on ``B`` alone leaves the loop,
    which has no integral action, off trim."""
    import scipy.optimize

    lam, f = np.asarray(lam, float), np.asarray(f, float)
    lower, upper = _bounds(lower, upper, lam.size)
    moving = (lower != upper) & (lam > 0)
    lo, hi = lower[moving] * travel, upper[moving] * travel
    u = np.where(lower == upper, lower, np.clip(np.asarray(start, float), lower, upper))

    def residual(w):
        trial = u.copy()
        trial[moving] = w
        return np.asarray(moments(lam * trial + f), float)

    asked = residual(u[moving] * 0.0 if moving.any() else np.zeros(0))
    if moving.any():
        # the moments are not convex in the deflections (a rudder's pitch grows with its
        # square): from the linear solution, from trim and from every corner of half the
        # travel, the best fit
        corners = np.array(np.meshgrid(*[(-0.5, 0.5)] * int(moving.sum()))).reshape(
            int(moving.sum()), -1).T
        starts = [np.clip(u[moving], lo, hi), np.zeros(int(moving.sum()))]
        starts += [np.where(c < 0, -c * lo, c * hi) for c in corners]
        best = None
        for w0 in starts:
            w0 = np.clip(w0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
            fit = scipy.optimize.least_squares(residual, w0, bounds=(lo, hi), xtol=1e-14,
                                               ftol=1e-14, gtol=1e-14)
            if best is None or fit.cost < best.cost - 1e-15:
                best = fit
        u[moving] = best.x
    deficit = -residual(u[moving])
    feasible = bool(np.linalg.norm(deficit) <= max(FEASIBLE_FRACTION * np.linalg.norm(asked),
                                                   1e-9))
    return Allocation(u, -deficit, np.zeros_like(deficit), deficit, feasible,
                      "scipy.optimize.least_squares")


def trim_check(Bv, lower, upper, *, lam, f, moments=None) -> Allocation:
    """The attainable-moment check: :func:`attainable` on the linear moments ``Bv`` and,
    with the plant's ``moments``, :func:`trim_surfaces` from that linear solution."""
    check = attainable(Bv, lower, upper, lam=lam, f=f)
    if moments is None:
        return check
    return trim_surfaces(moments, lower, upper, lam=lam, f=f, start=check.u)


@dataclass(frozen=True)
class Reconfiguration:
    """The fault-tolerant command a flight computer switches to at ``engage`` (s).

    actuators : the surfaces it names (1-based): the isolated one, or the candidates of an
        ambiguous isolation
    mode : one of :data:`MODES`
    lam, f : (m,) the allocation's model of the surfaces, eq. (5) (deviations from trim)
    trim : (m,) the commands that hold the trim's moments with the surfaces as they now
        work (the check's solution): the allocation works about them
    lower, upper : (m,) the commands' bounds (the travel about trim; equal: held)
    Bv : (k, m) the moment rows of B   epsilon : the regularisation
    K : (m, n) the gain whose moments are allocated: the LQR of eq. (26) designed again for
        the surfaces as they now work (zero rows for those left out), or the nominal one
    redesigned : whether ``K`` was designed again
    transition : s over which the command is blended from the LQR's (bumpless)
    check : the attainable-moment :class:`Allocation` (``feasible``, ``deficit``)
    poles : the poles of the reconfigured linear loop while no limit binds
        (``A - B diag(lam) M K`` with ``M`` the allocation's linear map)
    """

    engage: float
    actuators: tuple[int, ...]
    mode: str
    lam: np.ndarray
    f: np.ndarray
    trim: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    Bv: np.ndarray
    epsilon: float
    K: np.ndarray
    redesigned: bool
    transition: float
    check: Allocation
    poles: np.ndarray

    @property
    def feasible(self) -> bool:
        return self.check.feasible

    @property
    def stable(self) -> bool:
        return bool(np.all(self.poles.real < 0))

    @property
    def demand(self) -> np.ndarray:
        """``d (m,)``: the demanded moments are ``v = Bv diag(d) u_K``, ``u_K = -K (x - x_ref)``:
        the surfaces as they now work for a redesigned gain, all of them for the nominal
        one (whose command assumes every surface healthy)."""
        return self.lam.copy() if self.redesigned else np.ones_like(self.lam)

    @property
    def H(self) -> np.ndarray:
        A = self.Bv * self.lam
        return A.T @ A + self.epsilon * np.eye(self.lam.size)

    def to_dict(self) -> dict:
        return {"engaged_at": self.engage, "actuator": list(self.actuators), "mode": self.mode,
                "feasible": self.feasible, "moment_deficit": self.check.deficit.tolist(),
                "moment_deficit_norm": self.check.deficit_norm,
                "lambda": self.lam.tolist(), "fixed_part": self.f.tolist(),
                "trim_commands": self.trim.tolist(),
                "held": [int(i + 1) for i in np.flatnonzero(self.lower == self.upper)],
                "lqr_redesigned": self.redesigned,
                "stable_linear_loop": self.stable,
                "largest_pole_real_part": float(np.max(self.poles.real))}


def _poles(A, B, K, Bv, lam, demand, lower, upper, epsilon) -> np.ndarray:
    """Poles of ``x' = A x + B diag(lam) u``, ``u = M u_0``, ``u_0 = -K x``, with ``M`` the
    unconstrained allocation's map on the surfaces that are not held (the allocation of
    ``v = Bv diag(lam) u_0``, eq. as in :mod:`smofdi.simulation.allocation`)."""
    m = lam.size
    free = lower != upper
    Af = Bv[:, free] * lam[free]
    H = Af.T @ Af + epsilon * np.eye(int(free.sum()))
    M = np.zeros((m, m))
    # u_F = H^-1 (Lambda_F Bv_F' Bv D + eps E_F) u_0 (the fixed part only shifts the trim)
    M[free] = np.linalg.solve(H, Af.T @ (Bv * demand) + epsilon * np.eye(m)[free])
    return np.linalg.eigvals(A - B @ np.diag(lam) @ M @ K)


def effectiveness(moments, deflection, step: float = 1e-6) -> np.ndarray:
    """``d moments / d deflection`` (k, m) at ``deflection`` by central differences: the
    moment rows of ``B`` where the surfaces sit."""
    deflection = np.asarray(deflection, float)
    columns = []
    for i in range(deflection.size):
        e = np.zeros(deflection.size)
        e[i] = step
        columns.append((np.asarray(moments(deflection + e)) - np.asarray(moments(deflection - e)))
                       / (2.0 * step))
    return np.column_stack(columns)


def redesigned_gain(A, B, lam, free, Q, R) -> np.ndarray:
    """The LQR of eq. (26) for the surfaces left: ``(A, B diag(lam))`` on the ``free``
    surfaces with lambda > 0, the same weights ``Q, R`` (their rows and columns); zero rows
    for the others. A surface the loop has lost no longer helps, so the nominal gain asks
    the others for moments they make only with much larger deflections (a stuck body flap
    leaves the rudders' 0.127 rad/s^2 per rad of pitch): designed again, the gain trades
    that authority against its weight instead of saturating the surfaces."""
    m = B.shape[1]
    used = np.flatnonzero(free & (lam > 0))
    K = np.zeros((m, A.shape[0]))
    if used.size:
        from .lqr import design_lqr

        design = design_lqr(A, B[:, used] * lam[used], Q, np.asarray(R)[np.ix_(used, used)])
        K[used] = design.K
    return K


def reconfigure(A, B, K, *, engage: float, actuators, mode: str, lam, f, lower, upper,
                state_names, transition: float = 0.1, held=None, Q=None, R=None,
                moments=None) -> Reconfiguration:
    """The :class:`Reconfiguration` of a linear design model (``A (n, n), B (n, m)``, LQR
    gain ``K (m, n)``) after a diagnosis.

    lam, f : (m,) the surfaces as the diagnosis estimates them (deviations from trim)
    lower, upper : (m,) the travel about trim   held : {actuator (1-based): command} held
        still (the candidates of a conservative reconfiguration)
    Q, R : the LQR's weights: the gain is designed again for the surfaces left
        (:func:`redesigned_gain`); without them the nominal ``K``'s moments are allocated
        (which restores the fault-free loop exactly where the surfaces left can make them)
    moments : the plant's moments at trim as a function of the applied deflections'
        deviation (:func:`trim_surfaces`; default the linear ``Bv u``)
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if not (np.isfinite(transition) and transition >= 0):
        raise ValueError(f"transition must be >= 0 s, got {transition}")
    A, B, K = (np.asarray(M, float) for M in (A, B, K))
    m = B.shape[1]
    lam = np.broadcast_to(np.asarray(lam, float), (m,)).copy()
    f = np.broadcast_to(np.asarray(f, float), (m,)).copy()
    lower, upper = _bounds(lower, upper, m)
    for actuator, value in (held or {}).items():
        value = float(np.clip(value, lower[actuator - 1], upper[actuator - 1]))
        lower[actuator - 1] = upper[actuator - 1] = value
    rows = list(moment_rows(state_names))
    Bv = B[rows]
    check = trim_check(Bv, lower, upper, lam=lam, f=f, moments=moments)
    if moments is not None:
        # the moments' effectiveness where the surfaces now sit: the allocation and the gain
        # work about the new trim
        B = B.copy()
        B[rows] = Bv = effectiveness(moments, lam * check.u + f)
    eps = regularisation(Bv)
    redesigned = Q is not None and R is not None
    if redesigned:
        K = redesigned_gain(A, B, lam, lower != upper, Q, R)
    poles = _poles(A, B, K, Bv, lam, lam if redesigned else np.ones(m), lower, upper, eps)
    return Reconfiguration(float(engage), tuple(int(a) for a in actuators), mode, lam, f,
                           check.u.copy(), lower, upper, Bv, eps, K, redesigned,
                           float(transition), check, poles)
