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

import functools
import itertools
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConditionError, DesignError
from ..models.linear_system import system_matrices
from ..observers.discrete import boundary_layer
from ..observers.form import ObserverForm, step_limit
from .canonical import CanonicalForm, canonical_form
from .conditions import check_detectable, check_ranks, unobservable_modes
from .lmi import LMISolution, solve_sliding_lmi

__all__ = ["SMODesign", "design_smo", "UnknownInput", "parse_unknown_input", "DEFAULT_BOUNDS",
           "feasible_alternatives", "feasible_choices", "check_bounds"]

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


@functools.lru_cache(maxsize=64)
def _interval_relation(lv_bytes: bytes, size: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Gamma)`` of the boundary layer's relation over an interval ``dt``:
    ``Phi = e^{l_v dt}``, ``Gamma = l_v^-1 (Phi - I)`` (see
    :meth:`SMODesign.equivalent_input`); ``l_v`` given by its bytes (a design's records
    share a few spacings, so each pair is computed once)."""
    import scipy.linalg

    lv = np.frombuffer(lv_bytes).reshape(size, size)
    Phi = scipy.linalg.expm(lv * dt)
    Gamma = np.linalg.solve(lv, Phi - np.eye(size))
    Phi.setflags(write=False)
    Gamma.setflags(write=False)
    return Phi, Gamma


@dataclass(frozen=True)
class SMODesign:
    """A sliding mode observer and its diagnostics (all matrices read-only), nested as
    scipy's ``place_poles`` result: the gains at the top, the canonical form and the LMI
    solution they come from in ``canonical`` and ``lmi``.

    Attributes
    ----------
    A, B, C, D : the design model (``D`` the uncertainty distribution)
    unknown_input : UnknownInput  and ``E`` its matrix
    canonical : CanonicalForm  ``T1`` and the matrices in its coordinates (Section 3.1)
    lmi : LMISolution  ``P1, P2, L0, l_v``, ``gamma`` and the margin of (13)-(14)
    T2 : ``[I L0; 0 I]``
    L, G : observer gains of eq. (10)
    rho, sigma : switching gain (eq. (24) unless given) and boundary layer of eq. (11)
    W : reconstruction matrix, ``g_hat = W nu``
    sliding_poles : eig(A11 + L0 A21)   error_poles : eig(A - L C)
    invariant_zeros : zeros of (A, E, C)
    bounds : the tau, kappa, Theta, rho0 used for rho
    frame_rate : the flight computer's frame rate the boundary layer is designed for
        (``None``: the continuous-time observer of the paper)
    known_nonlinearity : the observer also takes the plant's nonlinearity in its measured
        states and in the commands of the surfaces outside its unknown input, ``phi(y, u)``
        (see :mod:`smofdi.observers.form`; the same gains ``L``, ``G``: the error dynamics
        the LMIs were solved for lose the known part of the model error)
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    unknown_input: UnknownInput
    canonical: CanonicalForm
    lmi: LMISolution
    T2: np.ndarray
    L: np.ndarray
    G: np.ndarray
    rho: float
    sigma: float
    W: np.ndarray
    sliding_poles: np.ndarray
    error_poles: np.ndarray
    invariant_zeros: np.ndarray
    bounds: dict = field(default_factory=dict)
    name: str = "smo"
    frame_rate: float | None = None
    known_nonlinearity: bool = False

    @property
    def E2(self) -> np.ndarray:
        """The bottom ``p`` rows of ``T1 E``."""
        return self.canonical.E2

    @property
    def P2_unit(self) -> np.ndarray:
        P2 = self.lmi.P2
        return P2 / np.max(np.linalg.eigvalsh(P2))

    def observer_form(self) -> ObserverForm:
        """Eq. (10) as the engine's generic observer (``z = x_hat``); with
        ``known_nonlinearity``, ``x_hat' = ... + phi(y, u)``: ``Bw = I``, ``Ky = L - A C^+``
        and the surfaces outside the unknown input taken through the plant, their columns
        left out of ``Bu`` (:mod:`smofdi.observers.form`)."""
        n, p = self.A.shape[0], self.C.shape[0]
        Bu, Ky, Bw, through = self.B, self.L, None, None
        if self.known_nonlinearity:
            m = self.B.shape[1]
            through = np.array([i + 1 not in self.unknown_input.actuators for i in range(m)])
            Bu = np.where(through[None, :], 0.0, self.B)
            Ky, Bw = self.L - self.A @ np.linalg.pinv(self.C), np.eye(n)
        return ObserverForm(
            F=self.A - self.L @ self.C, Bu=Bu, Ky=Ky, Gn=self.G, Hz=np.eye(n),
            Hy=np.zeros((n, p)), C=self.C, P2=self.P2_unit, rho=self.rho, sigma=self.sigma,
            W=self.W, name=self.name, Bw=Bw, plant_inputs=through)

    def to_iosys(self, state_names=None, input_names=None, output_names=None):
        """This observer as a python-control ``NonlinearIOSystem`` block: inputs the
        measurement ``y`` and the command ``u``, outputs ``xhat``, ``nu`` and the residual
        ``||e_y||`` (see :func:`smofdi.observers.form.observer_iosys`)."""
        from ..observers.form import observer_iosys

        return observer_iosys(self.observer_form(), state_names, input_names, output_names)

    def equivalent_input(self, nu: np.ndarray, e_y: np.ndarray, t: np.ndarray | None = None
                         ) -> np.ndarray:
        """The reconstruction ``g_hat`` (q columns) from the injection and the output error.

        Inside the boundary layer ``e2' = l_v e2 + E2 g - nu`` (``e2 = e_y``, as
        ``C T1^-1 = [0 I]``). Without ``t``: at a steady ``e2``, ``E2 g = nu - l_v e2``,
        so ``g_hat = W (nu - l_v e_y)`` (T rows); ``W nu`` alone lags ``g`` by
        ``W l_v e2`` (the bound of :meth:`reconstruction_bound`). With the sample times
        ``t``: the relation over each interval ``[t_k, t_k+1]`` with ``g`` constant,
        ``e_k+1 = Phi e_k + Gamma (E2 g - nu_k)``, ``Phi = e^{l_v dt}``,
        ``Gamma = l_v^-1 (Phi - I)``, gives ``E2 g_k = Gamma^-1 (e_k+1 - Phi e_k) + nu_k``
        (T - 1 rows, the last sample has no successor). It is exact for the observer run by
        frames (``nu`` held over the frame) and takes ``nu_k`` as the interval's mean of the
        two ends in continuous time. A ramping ``g`` (a loop winding a stuck surface's
        command up) no longer lags by the layer's time constant; the sample noise of each
        row is larger, but it telescopes out of a mean over a window."""
        nu = np.asarray(nu, float)
        e_y = np.asarray(e_y, float)
        lv = self.lmi.lv
        if t is None:
            return (nu - e_y @ lv.T) @ self.W.T
        t = np.asarray(t, float)
        held = nu[:-1] if self.frame_rate is not None else 0.5 * (nu[:-1] + nu[1:])
        out = np.empty((max(t.size - 1, 0), self.W.shape[0]))
        steps = np.round(np.diff(t), 12)
        spacings = np.unique(steps)
        key = np.ascontiguousarray(lv, float).tobytes()
        for dt in spacings:
            if spacings.size == 1:  # a uniform record: every row, without gathering them
                rows, after = slice(None), e_y[1:]
            else:
                rows = np.flatnonzero(steps == dt)
                after = e_y[rows + 1]
            Phi, Gamma = _interval_relation(key, lv.shape[0], float(dt))
            jump = after - e_y[:-1][rows] @ Phi.T
            out[rows] = (np.linalg.solve(Gamma, jump.T).T + held[rows]) @ self.W.T
        return out

    def max_step(self) -> float:
        """Largest RK4 step of the step rule, see :func:`smofdi.observers.step_limit`."""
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
        nu_bar = 1.01 * np.linalg.norm(self.E2, 2) * fault_norm
        if self.rho <= nu_bar:
            return np.inf
        P = self.P2_unit
        return float(np.linalg.norm(self.W, 2) * np.linalg.norm(self.lmi.lv, 2)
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
        """Every attribute as JSON-ready lists (complex numbers as ``[re, im]``), the canonical
        form and the LMI solution nested."""
        def encode(value, complex_=False):
            if isinstance(value, np.ndarray):
                if complex_ or np.iscomplexobj(value):
                    value = value.astype(complex)
                    return [[float(v.real), float(v.imag)] for v in value.ravel()]
                return value.tolist()
            if isinstance(value, np.floating):
                return float(value)
            return value

        def table(obj, keys):
            return {key: encode(getattr(obj, key), key.endswith(("poles", "zeros")))
                    for key in keys}

        payload = table(self, ("T2", "L", "G", "W", "rho", "sigma", "sliding_poles",
                               "error_poles", "invariant_zeros", "frame_rate"))
        payload["canonical"] = table(self.canonical, ("T1", "A_bar", "B_bar", "C_bar", "D_bar",
                                                      "E_bar"))
        payload["lmi"] = table(self.lmi, ("P1", "P2", "L0", "lv", "gamma", "margin", "solver",
                                          "eps", "pole_radius", "decay_rate"))
        payload["unknown_input"] = self.unknown_input.spec()
        payload["bounds"] = dict(self.bounds)
        payload["max_step"] = self.max_step()
        return payload


def _check(A, B, C, D, E, what: str) -> CanonicalForm:
    """Conditions 1 and 2 and detectability; then the canonical form."""
    check_ranks(C, E, what)
    check_detectable(A, C)
    return canonical_form(A, B, C, D, E)


def _zeros(form: CanonicalForm) -> np.ndarray:
    A11, _, A21, _ = form.blocks()
    return unobservable_modes(A11, form.N_E.T @ A21)


def _unstable(zeros: np.ndarray, A: np.ndarray) -> np.ndarray:
    """The zeros outside the open left half-plane; a zero within rounding of the imaginary
    axis (``|Re s| <= 1e-9 ||A||``) counts as on it, so not stable (Assumption 2)."""
    tolerance = 1e-9 * max(1.0, float(np.linalg.norm(A, 2)))
    return zeros[zeros.real >= -tolerance]


def feasible_choices(A, B, C, D):
    """Unknown-input choices (largest first) that meet the existence conditions, one by one
    as they are checked."""
    m = B.shape[1]
    choices = [UnknownInput((), True)] + [UnknownInput(cols, unc) for size in range(m, 0, -1)
                                          for cols in itertools.combinations(range(1, m + 1), size)
                                          for unc in (True, False)]
    choices.sort(key=lambda u: -(len(u.actuators) + u.uncertainty))
    for choice in choices:
        if choice.uncertainty and D.shape[1] == 0:
            continue
        E = choice.matrix(B, D)
        try:
            form = _check(A, B, C, D, E, choice.describe())
            zeros = _zeros(form)
        except ConditionError:
            continue
        if _unstable(zeros, A).size == 0:
            yield choice.spec()


def feasible_alternatives(A, B, C, D, limit: int = 4) -> list[str]:
    """Unknown-input choices (largest first) that meet the existence conditions."""
    return list(itertools.islice(feasible_choices(A, B, C, D), limit))


def check_bounds(bounds: dict | None) -> dict:
    """The bounds of eq. (24), defaults filled in; each must be a finite number >= 0."""
    used = {**DEFAULT_BOUNDS, **(bounds or {})}
    unknown = sorted(set(used) - set(DEFAULT_BOUNDS))
    if unknown:
        raise DesignError(f"unknown bound(s) {unknown}; use {sorted(DEFAULT_BOUNDS)}")
    for key, value in used.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                or not np.isfinite(value) or value < 0:
            raise DesignError(f"bound {key} of eq. (24) must be a finite number >= 0, got "
                              f"{value!r}")
        used[key] = float(value)
    return used


def _conditions(A, B, C, D, choice: UnknownInput, default: bool):
    """Conditions 1-3 for ``E`` of ``choice``: the canonical form and the invariant zeros.
    A failure of the default choice lists the feasible alternatives."""
    E = choice.matrix(B, D)
    what = choice.describe()

    def fail(error: ConditionError):
        if default:
            options = feasible_alternatives(A, B, C, D)
            hint = (f" Feasible unknown-input choices: {', '.join(options)}." if options
                    else " No subset of the actuators (with or without D) is feasible.")
            raise ConditionError(error.condition, str(error) + hint) from None
        raise error

    try:
        form = _check(A, B, C, D, E, what)
    except ConditionError as error:
        fail(error)
    zeros = _zeros(form)
    unstable = _unstable(zeros, A)
    if unstable.size:
        fail(ConditionError(
            "minimum-phase", f"(A, E, C) with E = {what} has invariant zero(s) "
            f"{np.array2string(unstable, precision=4)} outside the open left half-plane, so no "
            f"sliding motion is stable (Assumption 2). Use fewer unknown inputs or more outputs"))
    return E, form, zeros


def _gains(form: CanonicalForm, lmi: LMISolution):
    """``T2``, ``L`` and ``G`` of eq. (10) from ``L0`` and ``l_v`` (proof of Theorem 1):
    ``L = (T2 T1)^-1 [A~12; A~22 - l_v]`` decouples ``e1`` from ``e2``, ``T1 G = [-L0; I]``."""
    k, p = form.n - form.p, form.p
    L0, lv = lmi.L0, lmi.lv
    A11, A12, A21, A22 = form.blocks()
    T2 = np.block([[np.eye(k), L0], [np.zeros((p, k)), np.eye(p)]])
    At11 = A11 + L0 @ A21
    At12 = -At11 @ L0 + A12 + L0 @ A22
    At22 = -A21 @ L0 + A22
    L = np.linalg.solve(T2 @ form.T1, np.vstack([At12, At22 - lv]))
    G = np.linalg.solve(form.T1, np.vstack([-L0, np.eye(p)]))
    return T2, L, G, np.linalg.eigvals(At11)


def _switching_gain(form: CanonicalForm, D_residual: np.ndarray, bounds: dict) -> float:
    """Eq. (24): ``rho >= ||A21|| Theta + ||E2|| tau + ||D2|| kappa + rho0``."""
    _, _, A21, _ = form.blocks()
    D2 = (form.T1 @ D_residual)[form.n - form.p:]
    return float(np.linalg.norm(A21, 2) * bounds["Theta"] + np.linalg.norm(form.E2, 2)
                 * bounds["tau"] + (np.linalg.norm(D2, 2) if D2.size else 0.0) * bounds["kappa"]
                 + bounds["rho0"])


def design_smo(A, B=None, C=None, D=None, *, unknown_input="actuators",
               rho: float | None = None, sigma: float = 0.001, bounds: dict | None = None,
               solver: str | None = None, lv_rate: float | None = None, eps: float = 1e-6,
               pole_radius: float = 20.0, decay_rate: float | None = None, name: str = "smo",
               uncertainty=None, frame_rate: float | None = None,
               layer_gain: float | None = None) -> SMODesign:
    """Design the sliding mode observer of Section 3 for ``(A, B, C, D)``.

    Parameters
    ----------
    A : (n, n), B : (n, m), C : (p, n), D : (n, h) or None  (the uncertainty matrix of eq. (4));
        or a ``control.StateSpace`` as ``A`` whose inputs named ``eta*`` (or listed in
        ``uncertainty``) are the uncertainty and whose feedthrough is zero
    unknown_input : spec  see :func:`parse_unknown_input`; default all actuators (the paper)
    rho : float, optional  switching gain; default the bound of eq. (24) from ``bounds``
    sigma : float  boundary layer of eq. (11)
    layer_gain : float, optional  [1/s] give the boundary layer as ``sigma = rho /
        layer_gain`` instead: the injection's gain inside the layer (which sets how fast the
        output error is held and so the integration step) stays the same whatever ``rho``
        the bounds call for, and a larger ``rho`` only widens the layer
    bounds : dict  ``tau, kappa, Theta, rho0`` of eq. (24) (defaults :data:`DEFAULT_BOUNDS`)
    solver : ``"CLARABEL"`` or ``"SCS"`` (default: Clarabel, SCS as fallback)
    lv_rate : ``a`` of ``l_v = -a I`` (default: smallest feasible power of two)
    eps : LMI strictness margin
    pole_radius : sliding poles are placed in the disk ``|s| <= pole_radius`` [rad/s]
    decay_rate : and left of ``Re s = -decay_rate`` (default: 0.5 rad/s, or half the slowest
        invariant zero). A weakly observable mode needs large gains to be moved far.
    frame_rate : [Hz] run as a discrete-time observer at this frame rate: ``sigma`` is raised
        to the chatter-free boundary layer of that frame,
        ``2 rho (e^{aT} - 1) / a`` (``l_v = -a I``, ``T = 1 / frame_rate``; derived in
        :mod:`smofdi.observers.discrete`)

    Raises
    ------
    ConditionError
        When a condition of :mod:`smofdi.design.conditions` fails; the message gives the
        numbers (ranks, the offending invariant zero) and, for the default choice, the
        unknown-input choices that would be feasible.
    LMIError
        When the LMI synthesis fails.
    """
    # validate
    try:
        A, B, C, D = system_matrices(A, B, C, D, uncertainty=uncertainty)
    except ValueError as exc:
        raise DesignError(str(exc)) from None
    if not (np.isfinite(sigma) and sigma > 0):
        raise DesignError(f"sigma (boundary layer) must be positive, got {sigma}")
    if rho is not None and not (np.isfinite(rho) and rho > 0):
        raise DesignError(f"rho must be positive, got {rho}")
    if layer_gain is not None and not (np.isfinite(layer_gain) and layer_gain > 0):
        raise DesignError(f"layer_gain must be a positive number of 1/s, got {layer_gain}")
    used = check_bounds(bounds)
    choice = parse_unknown_input(unknown_input, B.shape[1])
    if choice.uncertainty and D.shape[1] == 0:
        raise DesignError("the unknown input names the uncertainty, but the system has no D")
    # conditions
    default = isinstance(unknown_input, str) and unknown_input == "actuators"
    E, form, zeros = _conditions(A, B, C, D, choice, default)
    # LMI (13)-(14): the disturbance to attenuate is D, unless it is itself an unknown input
    residual = np.zeros((A.shape[0], 0)) if choice.uncertainty else D
    k = form.n - form.p
    D1, D2 = np.split(form.T1 @ residual, [k])
    A11, _, A21, _ = form.blocks()
    if decay_rate is None:  # 0.5 rad/s, or half the slowest fixed (invariant) zero's
        decay = 0.5 if zeros.size == 0 else min(0.5, 0.5 * float(np.min(-zeros.real)))
    else:
        decay = float(decay_rate)
    lmi = solve_sliding_lmi(A11, A21, D1, D2, form.N_E, solver=solver, eps=eps,
                            lv_rate=lv_rate, pole_radius=pole_radius, decay_rate=decay)
    # gains and the switching gain of eq. (24)
    T2, L, G, sliding_poles = _gains(form, lmi)
    W = np.linalg.pinv(form.E2)  # g_hat = E2^+ nu on the sliding surface
    rho = _switching_gain(form, residual, used) if rho is None else float(rho)
    if layer_gain is not None:
        sigma = rho / float(layer_gain)
    if frame_rate is not None:
        if not (np.isfinite(frame_rate) and frame_rate > 0):
            raise DesignError(f"frame_rate must be a positive number of Hz, got {frame_rate}")
        a = float(np.max(-np.linalg.eigvals(lmi.lv).real))
        sigma = max(float(sigma), boundary_layer(rho, a, 1.0 / frame_rate))
        frame_rate = float(frame_rate)
    for array in (A, B, C, D, E, T2, L, G, W, *(getattr(form, f) for f in (
            "T1", "A_bar", "B_bar", "C_bar", "D_bar", "E_bar", "E2", "N_E"))):
        array.setflags(write=False)
    return SMODesign(A=A, B=B, C=C, D=D, E=E, unknown_input=choice, canonical=form, lmi=lmi,
                     T2=T2, L=L, G=G, rho=rho, sigma=float(sigma), W=W,
                     sliding_poles=sliding_poles, error_poles=np.linalg.eigvals(A - L @ C),
                     invariant_zeros=zeros, bounds=used, name=name, frame_rate=frame_rate)
