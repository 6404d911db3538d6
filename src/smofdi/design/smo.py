"""Sliding mode observer design, Section 3: conditions, canonical form, LMIs, gains, rho.

The observer, eqs. (10)-(11):

.. math::
    \\dot{\\hat x} = A \\hat x + B u_c + L (y - \\hat y) + G \\nu, \\qquad
    \\nu = \\rho \\frac{P_2 e_y}{\\lVert P_2 e_y \\rVert + \\sigma}

with ``G = T1^-1 [-L0; I]``, ``L = (T2 T1)^-1 [A~12; A~22 - l_v]`` so that
``A - L C`` has the eigenvalues of ``A11 + L0 A21`` (the sliding motion) and of ``l_v``.
On the sliding surface the equivalent output injection reconstructs the unknown input:
``g_hat = E2^+ nu`` (Edwards, Spurgeon & Patton 2000).

``P2`` in ``nu`` is the LMI solution scaled to unit largest eigenvalue (``P2_unit``), so that
``sigma`` is a length in output units; the direction of ``P2 e_y`` is unchanged.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from .._validation import as_matrix
from ..errors import ConditionError, DesignError
from ..observers.base import ObserverForm
from .canonical import CanonicalForm, canonical_form
from .conditions import check_detectable, check_ranks, rank, unobservable_modes
from .lmi import LMISolution, solve_sliding_lmi

__all__ = ["SMODesign", "design_smo", "UnknownInput", "parse_unknown_input", "step_limit",
           "DEFAULT_BOUNDS"]

#: Default bounds of eq. (24): tau >= ||g|| (fault), kappa >= ||eta|| (the paper's 0.01 sin t),
#: Theta >= ||e1|| after the transient, rho0 the reaching margin.
DEFAULT_BOUNDS = {"tau": 0.05, "kappa": 0.01, "Theta": 0.01, "rho0": 0.01}


@dataclass(frozen=True)
class UnknownInput:
    """Which signals the observer treats as unknown inputs ``E g``.

    ``actuators``: 1-based actuator columns of ``B``; ``uncertainty``: include ``D``.
    """

    actuators: tuple[int, ...]
    uncertainty: bool = False

    def matrix(self, B: np.ndarray, D: np.ndarray) -> np.ndarray:
        parts = [B[:, [i - 1 for i in self.actuators]]] if self.actuators else []
        if self.uncertainty:
            parts.append(D)
        if not parts:
            raise DesignError("the unknown-input set is empty: name actuators or the uncertainty")
        return np.hstack(parts)

    def describe(self) -> str:
        items = []
        if self.actuators:
            items.append("actuators " + ",".join(str(i) for i in self.actuators))
        if self.uncertainty:
            items.append("uncertainty D")
        return " + ".join(items)

    def spec(self) -> str:
        parts = []
        if self.actuators:
            parts.append("actuators:" + ",".join(str(i) for i in self.actuators))
        if self.uncertainty:
            parts.append("uncertainty")
        return "+".join(parts)


def parse_unknown_input(spec, m: int) -> UnknownInput:
    """``"actuators"`` (all columns of B, the paper's choice), ``"actuators:1,2"``,
    ``"uncertainty"``, or a ``+``-joined combination such as ``"actuators:1,2+uncertainty"``."""
    if isinstance(spec, UnknownInput):
        return spec
    actuators: tuple[int, ...] = ()
    uncertainty = False
    for part in str(spec).replace(" ", "").split("+"):
        name, _, columns = part.partition(":")
        if name == "actuators":
            if columns:
                try:
                    actuators = tuple(int(c) for c in columns.split(","))
                except ValueError:
                    raise DesignError(f"unknown-input spec {spec!r}: actuator numbers must be "
                                      f"integers, e.g. actuators:1,2") from None
            else:
                actuators = tuple(range(1, m + 1))
            bad = [i for i in actuators if not 1 <= i <= m]
            if bad or len(set(actuators)) != len(actuators):
                raise DesignError(f"unknown-input spec {spec!r}: actuators must be distinct "
                                  f"numbers in 1..{m}")
        elif name == "uncertainty" and not columns:
            uncertainty = True
        else:
            raise DesignError(f"unknown-input spec {spec!r} not understood; use 'actuators', "
                              f"'actuators:1,2', 'uncertainty' or a '+' combination")
    return UnknownInput(actuators, uncertainty)


@dataclass(frozen=True)
class SMODesign:
    """A sliding mode observer and its diagnostics (all matrices read-only).

    Attributes
    ----------
    A, B, C, D : the design model
    unknown_input : UnknownInput  and ``E`` its matrix
    T1, A_bar, B_bar, C_bar, D_bar, E_bar : canonical form (Section 3.1)
    L0, lv, P1, P2 : LMI solution of (13)-(14)
    T2 : ``[I L0; 0 I]``
    L, G : observer gains of eq. (10)
    rho, sigma : switching gain (eq. (24) unless given) and boundary layer of eq. (11)
    W : reconstruction matrix, ``g_hat = W nu``
    sliding_poles : eig(A11 + L0 A21)   error_poles : eig(A - L C)
    invariant_zeros : zeros of (A, E, C)
    gamma, lmi_margin, solver : LMI diagnostics
    bounds : the tau, kappa, Theta, rho0 used for rho
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    unknown_input: UnknownInput
    T1: np.ndarray
    A_bar: np.ndarray
    B_bar: np.ndarray
    C_bar: np.ndarray
    D_bar: np.ndarray
    E_bar: np.ndarray
    L0: np.ndarray
    lv: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    T2: np.ndarray
    L: np.ndarray
    G: np.ndarray
    rho: float
    sigma: float
    W: np.ndarray
    sliding_poles: np.ndarray
    error_poles: np.ndarray
    invariant_zeros: np.ndarray
    gamma: float
    lmi_margin: float
    solver: str
    bounds: dict = field(default_factory=dict)
    name: str = "smo"

    @property
    def P2_unit(self) -> np.ndarray:
        return self.P2 / np.max(np.linalg.eigvalsh(self.P2))

    def observer_form(self) -> ObserverForm:
        """Eq. (10) as the engine's generic observer (``z = x_hat``)."""
        n, p = self.A.shape[0], self.C.shape[0]
        return ObserverForm(
            F=self.A - self.L @ self.C, Bu=self.B, Ky=self.L, Gn=self.G, Hz=np.eye(n),
            Hy=np.zeros((n, p)), C=self.C, P2=self.P2_unit, rho=self.rho, sigma=self.sigma,
            W=self.W, name=self.name)

    def max_step(self) -> float:
        """Largest RK4 step of the step rule, see :func:`step_limit`."""
        return step_limit(self.observer_form())

    def reconstruction_bound(self, fault_norm: float) -> float:
        r"""Bound on ``||g_hat - g||`` for a constant fault of norm ``fault_norm`` once the
        sliding motion has settled (``e1 -> 0``, no ``eta``), from the boundary layer.

        Inside the layer ``0 = l_v e2 + E2 g - nu`` and ``nu = rho P e2 / (||P e2|| + sigma)``
        (``P = P2_unit``), so ``g_hat - g = W l_v e2`` with
        ``||P e2|| = sigma ||nu|| / (rho - ||nu||)``:

        .. math:: \lVert \hat g - g \rVert \le \lVert W \rVert \lVert l_v \rVert
                  \lVert P^{-1} \rVert \frac{\sigma \bar\nu}{\rho - \bar\nu},
                  \qquad \bar\nu = 1.01 \lVert E_2 \rVert \lVert g \rVert

        Returns ``inf`` when ``rho <= nu_bar`` (the switching gain cannot hold the sliding).
        """
        k = self.A.shape[0] - self.C.shape[0]
        E2 = self.E_bar[k:]
        nu_bar = 1.01 * np.linalg.norm(E2, 2) * fault_norm
        if self.rho <= nu_bar:
            return np.inf
        P = self.P2_unit
        return float(np.linalg.norm(self.W, 2) * np.linalg.norm(self.lv, 2)
                     * np.linalg.norm(np.linalg.inv(P), 2) * self.sigma * nu_bar
                     / (self.rho - nu_bar))

    def with_gains(self, rho: float | None = None, sigma: float | None = None,
                   name: str | None = None) -> SMODesign:
        """The same design with another switching gain, boundary layer or name."""
        from dataclasses import replace

        return replace(self, rho=self.rho if rho is None else float(rho),
                       sigma=self.sigma if sigma is None else float(sigma),
                       name=self.name if name is None else name)

    def to_dict(self) -> dict:
        """Every attribute as JSON-ready lists (complex numbers as ``[re, im]``)."""
        def encode(value, complex_=False):
            if isinstance(value, np.ndarray):
                if complex_ or np.iscomplexobj(value):
                    value = value.astype(complex)
                    return [[float(v.real), float(v.imag)] for v in value.ravel()]
                return value.tolist()
            return value

        keys = ("T1", "A_bar", "B_bar", "C_bar", "D_bar", "E_bar", "L0", "lv", "P1", "P2", "T2",
                "L", "G", "W", "rho", "sigma", "sliding_poles", "error_poles", "invariant_zeros",
                "gamma", "lmi_margin", "solver")
        payload = {key: encode(getattr(self, key), key.endswith(("poles", "zeros")))
                   for key in keys}
        payload["unknown_input"] = self.unknown_input.spec()
        payload["bounds"] = dict(self.bounds)
        payload["max_step"] = self.max_step()
        return payload


def step_limit(form: ObserverForm) -> float:
    """Step rule against chattering: ``dt <= 2 / |lambda|_max`` of the observer's linear part
    inside the boundary layer, ``F - (rho/sigma) G_n P2 C`` (so ``dt`` scales with
    ``sigma / rho``).

    Inside the layer the injection is linear with gain ``rho / sigma``. RK4's amplification
    factor ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` is positive for every real ``z`` but
    exceeds 1 in modulus past ``z = -2.785``: a longer step makes the layer unstable, the
    output error leaves it, and the saturated injection then switches from step to step
    (numerical chattering) or the discrete loop settles on a spurious equilibrium with a wrong
    reconstruction. ``|z| <= 2`` keeps every eigenvalue of the closed left half-plane inside
    the stability region (``|R(z)| <= 0.75`` on the half-circle ``|z| = 2``) and, for the real
    ones of a sliding mode observer, ``R(z)`` in ``[1/3, 1)``: a monotone, chatter-free decay.
    Outside the layer the unit-vector injection has the smaller gain ``rho / ||P2 e_y||``.
    """
    stiffness = form.stiffness()
    return 2.0 / stiffness if stiffness > 0 else np.inf


def _check(A, C, E, what: str) -> CanonicalForm:
    check_ranks(C, E, what)
    check_detectable(A, C)
    return canonical_form(A, np.zeros((A.shape[0], 0)), C, np.zeros((A.shape[0], 0)), E)


def _zeros(form: CanonicalForm) -> np.ndarray:
    A11, _, A21, _ = form.blocks()
    return unobservable_modes(A11, form.N_E.T @ A21)


def feasible_alternatives(A, B, C, D, limit: int = 4) -> list[str]:
    """Unknown-input choices (largest first) that meet the existence conditions."""
    m = B.shape[1]
    found = []
    choices = [UnknownInput((), True)] + [UnknownInput(cols, unc) for size in range(m, 0, -1)
                                          for cols in itertools.combinations(range(1, m + 1), size)
                                          for unc in (True, False)]
    choices.sort(key=lambda u: -(len(u.actuators) + u.uncertainty))
    for choice in choices:
        E = choice.matrix(B, D)
        try:
            form = _check(A, C, E, choice.describe())
            zeros = _zeros(form)
        except ConditionError:
            continue
        if np.all(zeros.real < 0):
            found.append(choice.spec())
        if len(found) >= limit:
            break
    return found


def design_smo(A, B, C, D=None, *, unknown_input="actuators", rho: float | None = None,
               sigma: float = 0.001, bounds: dict | None = None, solver: str | None = None,
               lv_rate: float | None = None, eps: float = 1e-6, pole_radius: float = 20.0,
               decay_rate: float | None = None, name: str = "smo") -> SMODesign:
    """Design the sliding mode observer of Section 3 for ``(A, B, C, D)``.

    Parameters
    ----------
    A : (n, n), B : (n, m), C : (p, n), D : (n, h) or None  (the uncertainty matrix of eq. (4))
    unknown_input : spec  see :func:`parse_unknown_input`; default all actuators (the paper)
    rho : float, optional  switching gain; default the bound of eq. (24) from ``bounds``
    sigma : float  boundary layer of eq. (11)
    bounds : dict  ``tau, kappa, Theta, rho0`` of eq. (24) (defaults :data:`DEFAULT_BOUNDS`)
    solver : ``"CLARABEL"`` or ``"SCS"`` (default: Clarabel, SCS as fallback)
    lv_rate : ``a`` of ``l_v = -a I`` (default: smallest feasible power of two)
    eps : LMI strictness margin
    pole_radius : sliding poles are placed in the disk ``|s| <= pole_radius`` [rad/s]
    decay_rate : and left of ``Re s = -decay_rate`` (default: 0.5 rad/s, or half the slowest
        invariant zero). A weakly observable mode needs large gains to be moved far.

    Raises
    ------
    ConditionError
        When a condition of :mod:`smofdi.design.conditions` fails; the message gives the
        numbers (ranks, the offending invariant zero) and, for the default choice, the
        unknown-input choices that would be feasible.
    LMIError
        When the LMI synthesis fails.
    """
    A = as_matrix("A", A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise DesignError(f"A must be square, got shape {A.shape}")
    B = as_matrix("B", B, (n, None))
    C = as_matrix("C", C, (None, n))
    D = np.zeros((n, 0)) if D is None else as_matrix("D", D, (n, None))
    if not (np.isfinite(sigma) and sigma > 0):
        raise DesignError(f"sigma (boundary layer) must be positive, got {sigma}")
    choice = parse_unknown_input(unknown_input, B.shape[1])
    E = choice.matrix(B, D)
    what = choice.describe()
    default = isinstance(unknown_input, str) and unknown_input == "actuators"

    def fail(error: ConditionError):
        if default:
            options = feasible_alternatives(A, B, C, D)
            hint = (f" Feasible unknown-input choices: {', '.join(options)}." if options
                    else " No subset of the actuators (with or without D) is feasible.")
            raise ConditionError(error.condition, str(error) + hint) from None
        raise error

    try:
        form = _check(A, C, E, what)
    except ConditionError as error:
        fail(error)
    zeros = _zeros(form)
    unstable = zeros[zeros.real >= 0]
    if unstable.size:
        fail(ConditionError(
            "minimum-phase", f"(A, E, C) with E = {what} has invariant zero(s) "
            f"{np.array2string(unstable, precision=4)} outside the open left half-plane, so no "
            f"sliding motion is stable (Assumption 2). Use fewer unknown inputs or more outputs"))
    # the disturbance the LMI must attenuate: D, unless it is itself an unknown input
    residual = np.zeros((n, 0)) if choice.uncertainty else D
    T1 = form.T1
    D_bar_res = T1 @ residual
    k = n - C.shape[0]
    A11, A12, A21, A22 = form.blocks()
    D1, D2 = D_bar_res[:k], D_bar_res[k:]
    # decay of the sliding motion: 0.5 rad/s, or half the slowest fixed (invariant) zero's
    if decay_rate is None:
        decay = 0.5 if zeros.size == 0 else min(0.5, 0.5 * float(np.min(-zeros.real)))
    else:
        decay = float(decay_rate)
    lmi: LMISolution = solve_sliding_lmi(A11, A21, D1, D2, form.N_E, solver=solver, eps=eps,
                                         lv_rate=lv_rate, pole_radius=pole_radius,
                                         decay_rate=decay)
    L0, lv = lmi.L0, lmi.lv
    p = C.shape[0]
    # T2 = [I L0; 0 I] and the transformed blocks (proof of Theorem 1)
    T2 = np.block([[np.eye(k), L0], [np.zeros((p, k)), np.eye(p)]])
    At11 = A11 + L0 @ A21
    At12 = -At11 @ L0 + A12 + L0 @ A22
    At22 = -A21 @ L0 + A22
    l = np.vstack([At12, At22 - lv])  # l1 = A~12 decouples e1 from e2; l2 = A~22 - l_v
    L = np.linalg.solve(T2 @ T1, l)  # l = T2 T1 L
    G = np.linalg.solve(T1, np.vstack([-L0, np.eye(p)]))  # T1 G = [-L0; I]
    E2 = form.E2
    W = np.linalg.pinv(E2)  # g_hat = E2^+ nu on the sliding surface
    used = {**DEFAULT_BOUNDS, **(bounds or {})}
    unknown_keys = set(used) - set(DEFAULT_BOUNDS)
    if unknown_keys:
        raise DesignError(f"unknown bound(s) {sorted(unknown_keys)}; use {sorted(DEFAULT_BOUNDS)}")
    if rho is None:  # eq. (24)
        rho = (np.linalg.norm(A21, 2) * used["Theta"] + np.linalg.norm(E2, 2) * used["tau"]
               + (np.linalg.norm(D2, 2) if D2.size else 0.0) * used["kappa"] + used["rho0"])
    elif not (np.isfinite(rho) and rho > 0):
        raise DesignError(f"rho must be positive, got {rho}")
    arrays = dict(T1=T1, A_bar=form.A_bar, B_bar=T1 @ B, C_bar=form.C_bar, D_bar=T1 @ D,
                  E_bar=form.E_bar, T2=T2, L=L, G=G, W=W)
    for array in list(arrays.values()) + [A, B, C, D, E]:
        array.setflags(write=False)
    return SMODesign(
        A=A, B=B, C=C, D=D, E=E, unknown_input=choice, L0=L0, lv=lv, P1=lmi.P1, P2=lmi.P2,
        rho=float(rho), sigma=float(sigma), sliding_poles=np.linalg.eigvals(At11),
        error_poles=np.linalg.eigvals(A - L @ C), invariant_zeros=zeros, gamma=lmi.gamma,
        lmi_margin=lmi.margin, solver=lmi.solver, bounds=used, name=name, **arrays)


__all__ += ["feasible_alternatives", "rank"]
