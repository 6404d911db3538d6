"""Equilibrium (trim) of the nonlinear HSV model: all six derivatives of eq. (1) zero."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from ..errors import TrimError
from .hsv import INPUT_NAMES, STATE_NAMES, HSVModel

__all__ = ["TrimSpec", "TrimPoint", "trim"]


@dataclass(frozen=True)
class TrimSpec:
    """Which states and inputs the trim may choose, and the values of the others.

    The default is the paper's cruise: zero rates, ``beta = gamma_v = 0``, and the solver
    chooses ``alpha`` and all four deflections. A fitted coefficient set is not exactly
    symmetric between the left and right surfaces, so ``delta_1 = delta_2`` alone may leave
    a residual yaw moment; with all four deflections free the solver finds the balance
    (where surfaces act in pairs, the bounded least-squares step keeps them equal).

    Attributes
    ----------
    free_states, free_inputs : tuple of names from STATE_NAMES / INPUT_NAMES
    fixed : mapping name -> value for any state or input that is not free (others are 0)
    initial : mapping name -> initial guess for free variables
    """

    free_states: tuple[str, ...] = ("alpha",)
    free_inputs: tuple[str, ...] = INPUT_NAMES
    fixed: Mapping[str, float] = field(default_factory=dict)
    initial: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "free_states", tuple(self.free_states))
        object.__setattr__(self, "free_inputs", tuple(self.free_inputs))
        for name in self.free_states:
            if name not in STATE_NAMES:
                raise ValueError(f"unknown state {name!r} in free_states; states: {STATE_NAMES}")
        for name in self.free_inputs:
            if name not in INPUT_NAMES:
                raise ValueError(f"unknown input {name!r} in free_inputs; inputs: {INPUT_NAMES}")
        free = set(self.free_states) | set(self.free_inputs)
        for name, value in {**self.fixed, **self.initial}.items():
            if name not in STATE_NAMES + INPUT_NAMES:
                raise ValueError(f"unknown variable {name!r}; use names from "
                                 f"{STATE_NAMES + INPUT_NAMES}")
            if not math.isfinite(float(value)):
                raise ValueError(f"value of {name!r} must be finite, got {value}")
        both = sorted(free & set(self.fixed))
        if both:
            raise ValueError(f"{both[0]!r} is both free and fixed; remove it from one of them")
        if not free:
            raise ValueError("a trim needs at least one free state or input")


@dataclass(frozen=True)
class TrimPoint:
    """An equilibrium ``f(x, u) = 0``.

    Attributes
    ----------
    x : (6,) ndarray  trim state
    u : (4,) ndarray  trim deflections [rad]
    residual : float  max |xdot_i| scaled by :meth:`HSVModel.derivative_scale`
    xdot : (6,) ndarray  the unscaled derivative at the trim
    spec : TrimSpec
    mach, altitude : float
    """

    x: np.ndarray
    u: np.ndarray
    residual: float
    xdot: np.ndarray
    spec: TrimSpec
    mach: float
    altitude: float

    def to_dict(self) -> dict:
        return {
            "x": self.x.tolist(),
            "u": self.u.tolist(),
            "residual": float(self.residual),
            "mach": self.mach,
            "altitude": self.altitude,
        }


def _bounds(model: HSVModel, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    limits = model.aero.valid_range
    low, high = [], []
    for name in names:
        if name == "alpha":
            a, b = limits["alpha_deg"]
        elif name == "beta":
            a, b = limits["beta_deg"]
        elif name in INPUT_NAMES:
            a, b = limits["deflection_deg"]
        else:  # rates and gamma_v
            a, b = -90.0, 90.0
        low.append(math.radians(a))
        high.append(math.radians(b))
    return np.array(low), np.array(high)


def trim(
    model: HSVModel,
    spec: TrimSpec | None = None,
    *,
    tolerance: float = 1e-9,
) -> TrimPoint:
    """Solve ``f(x, u) = 0`` of eq. (1) for the free variables of ``spec``.

    A bounded least-squares problem (scipy ``least_squares``, trust-region reflective, with
    complex-step Jacobians) over the coefficient set's valid range of ``alpha``, ``beta``
    and the deflections. Residuals are scaled to coefficient units (see
    :meth:`HSVModel.derivative_scale`).

    Raises
    ------
    TrimError
        When the smallest scaled residual in the valid range exceeds ``tolerance``; the
        message gives the residual and the variables that sit on a bound.
    """
    spec = TrimSpec() if spec is None else spec
    names = list(spec.free_states) + list(spec.free_inputs)
    index = {name: i for i, name in enumerate(STATE_NAMES + INPUT_NAMES)}
    base = np.zeros(len(STATE_NAMES) + len(INPUT_NAMES))
    for name, value in spec.fixed.items():
        base[index[name]] = float(value)
    free = np.array([index[n] for n in names])
    scale = 1.0 / model.derivative_scale()
    low, high = _bounds(model, names)
    for name in spec.fixed:
        if name in ("alpha", "beta") or name in INPUT_NAMES:
            (a,), (b,) = _bounds(model, [name])
            if not a <= base[index[name]] <= b:
                raise TrimError(
                    f"fixed {name} = {base[index[name]]:.4g} rad is outside the valid range "
                    f"[{a:.4g}, {b:.4g}] rad of coefficient set {model.aero.name!r}"
                )

    def residual(z):
        w = base.astype(z.dtype)
        w[free] = z
        return model._rhs(w[:6], w[6:]) * scale

    def jacobian(z):
        h = 1e-30
        J = np.empty((6, z.size))
        for j in range(z.size):
            step = z.astype(complex)
            step[j] += 1j * h
            J[:, j] = residual(step).imag / h
        return J

    regularise = np.array([n in INPUT_NAMES or n == "beta" for n in names], dtype=float)

    def regularised(z):
        # Stage 1: prefer small deflections where the equilibrium is not unique.
        return np.concatenate([residual(z), 1e-4 * regularise * z])

    def regularised_jacobian(z):
        return np.vstack([jacobian(z), 1e-4 * np.diag(regularise)])

    options = dict(bounds=(low, high), method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                   max_nfev=500)
    best = None
    for fraction in (0.25, 0.5, 0.1, 0.75, 0.9):
        z0 = np.array([
            spec.initial.get(n, (low[i] + fraction * (high[i] - low[i])) if n == "alpha"
                             else np.clip(0.0, low[i], high[i]))
            for i, n in enumerate(names)
        ], dtype=float)
        start = least_squares(regularised, z0, jac=regularised_jacobian, **options)
        # Stage 2: polish the equilibrium itself from there.
        solution = least_squares(residual, start.x, jac=jacobian, **options)
        value = float(np.max(np.abs(solution.fun)))
        if best is None or value < best[0]:
            best = (value, solution.x)
        if value <= tolerance:
            break
    value, z = best
    w = base.copy()
    w[free] = z
    x, u = w[:6], w[6:]
    if not value <= tolerance:
        on_bound = [n for i, n in enumerate(names)
                    if np.isclose(z[i], low[i], atol=1e-9) or np.isclose(z[i], high[i], atol=1e-9)]
        where = f"; at a bound: {', '.join(on_bound)}" if on_bound else ""
        raise TrimError(
            f"no trim of coefficient set {model.aero.name!r} at Mach {model.condition.mach}, "
            f"altitude {model.condition.altitude:.0f} m within its valid range: smallest scaled "
            f"residual {value:.3g} > {tolerance:g}{where}. Free more variables, change the "
            f"flight condition, or use another coefficient set"
        )
    return TrimPoint(
        x=x, u=u, residual=value, xdot=model._rhs(x, u), spec=spec,
        mach=model.condition.mach, altitude=model.condition.altitude,
    )
