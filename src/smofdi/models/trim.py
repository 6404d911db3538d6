"""Equilibrium (trim): all derivatives of ``xdot = f(x, u)`` zero.

Works on any system with a public right-hand side ``rhs(x, u)`` (complex input allowed),
``state_names``, ``input_names`` and ``variable_bounds(name)``; optional are
``derivative_scale()`` (to make the residual dimensionless), ``operating_condition()`` and
``describe()`` (for the messages), as :class:`smofdi.models.hsv.HSVModel` provides.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from ..errors import TrimError
from .linearize import complex_step_jacobian

__all__ = ["TrimSpec", "TrimPoint", "trim"]


@dataclass(frozen=True)
class TrimSpec:
    """Which states and inputs the trim may choose, and the values of the others.

    The default is the paper's cruise: zero rates, ``beta = gamma_v = 0``, and the solver
    chooses ``alpha`` and all the deflections. A fitted coefficient set is not exactly
    symmetric between the left and right surfaces, so ``delta_1 = delta_2`` alone may leave
    a residual yaw moment; with all four deflections free the solver finds the balance
    (where surfaces act in pairs, the bounded least-squares step keeps them equal). Names are
    checked against the system when the trim runs.

    Attributes
    ----------
    free_states : tuple of state names
    free_inputs : tuple of input names, or ``None`` for every input
    fixed : mapping name -> value for any state or input that is not free (others are 0)
    initial : mapping name -> initial guess for free variables
    """

    free_states: tuple[str, ...] = ("alpha",)
    free_inputs: tuple[str, ...] | None = None
    fixed: Mapping[str, float] = field(default_factory=dict)
    initial: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "free_states", tuple(self.free_states))
        if self.free_inputs is not None:
            object.__setattr__(self, "free_inputs", tuple(self.free_inputs))
        for name, value in {**self.fixed, **self.initial}.items():
            if not math.isfinite(float(value)):
                raise ValueError(f"value of {name!r} must be finite, got {value}")
        both = sorted((set(self.free_states) | set(self.free_inputs or ())) & set(self.fixed))
        if both:
            raise ValueError(f"{both[0]!r} is both free and fixed; remove it from one of them")

    def free(self, system) -> list[str]:
        """The free variables for ``system``, states first; checks every name."""
        states, inputs = tuple(system.state_names), tuple(system.input_names)
        free_inputs = inputs if self.free_inputs is None else self.free_inputs
        for name in self.free_states:
            if name not in states:
                raise ValueError(f"unknown state {name!r} in free_states; states: {states}")
        for name in free_inputs:
            if name not in inputs:
                raise ValueError(f"unknown input {name!r} in free_inputs; inputs: {inputs}")
        for name in {**self.fixed, **self.initial}:
            if name not in states + inputs:
                raise ValueError(f"unknown variable {name!r}; use names from {states + inputs}")
        both = sorted(set(free_inputs) & set(self.fixed))
        if both:
            raise ValueError(f"{both[0]!r} is both free and fixed; remove it from one of them")
        names = list(self.free_states) + list(free_inputs)
        if not names:
            raise ValueError("a trim needs at least one free state or input")
        return names


@dataclass(frozen=True)
class TrimPoint:
    """An equilibrium ``f(x, u) = 0``.

    Attributes
    ----------
    x : (n,) ndarray  trim state
    u : (m,) ndarray  trim inputs
    residual : float  max |xdot_i| scaled by the system's ``derivative_scale``
    xdot : (n,) ndarray  the unscaled derivative at the trim
    spec : TrimSpec
    condition : dict  the system's operating condition (for the HSV: mach, altitude)
    """

    x: np.ndarray
    u: np.ndarray
    residual: float
    xdot: np.ndarray
    spec: TrimSpec
    condition: dict = field(default_factory=dict)

    @property
    def mach(self) -> float | None:
        return self.condition.get("mach")

    @property
    def altitude(self) -> float | None:
        return self.condition.get("altitude")

    def to_dict(self) -> dict:
        return {"x": self.x.tolist(), "u": self.u.tolist(), "residual": float(self.residual),
                **self.condition}


def _problem(system, spec: TrimSpec):
    """The free variables, their bounds, the fixed base point and the scaled residual."""
    names = spec.free(system)
    every = tuple(system.state_names) + tuple(system.input_names)
    n = len(system.state_names)
    index = {name: i for i, name in enumerate(every)}
    base = np.zeros(len(every))
    for name, value in spec.fixed.items():
        base[index[name]] = float(value)
        low, high = system.variable_bounds(name)
        if name in system.input_names or name in ("alpha", "beta"):
            if not low <= base[index[name]] <= high:
                raise TrimError(f"fixed {name} = {base[index[name]]:.4g} rad is outside the "
                                f"valid range [{low:.4g}, {high:.4g}] rad of "
                                f"{_describe(system)}")
    free = np.array([index[name] for name in names])
    scale = getattr(system, "derivative_scale", lambda: np.ones(n))()
    bounds = np.array([system.variable_bounds(name) for name in names]).T

    def residual(z):
        w = base.astype(z.dtype)
        w[free] = z
        return system.rhs(w[:n], w[n:]) / scale

    return names, bounds, base, free, residual


def _describe(system) -> str:
    return system.describe() if hasattr(system, "describe") else type(system).__name__


def _solve(names, bounds, spec, residual, input_names, tolerance):
    """Two-stage bounded least squares from a few starting points: the best solution."""
    low, high = bounds

    def jacobian(z):
        return complex_step_jacobian(residual, z)

    regularise = np.array([n in input_names or n == "beta" for n in names], dtype=float)

    def regularised(z):
        # stage 1: prefer small deflections where the equilibrium is not unique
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
        # stage 2: polish the equilibrium itself from there
        solution = least_squares(residual, start.x, jac=jacobian, **options)
        value = float(np.max(np.abs(solution.fun)))
        if best is None or value < best[0]:
            best = (value, solution.x)
        if value <= tolerance:
            break
    return best


def trim(system, spec: TrimSpec | None = None, *, tolerance: float = 1e-9) -> TrimPoint:
    """Solve ``f(x, u) = 0`` for the free variables of ``spec``.

    A bounded least-squares problem (scipy ``least_squares``, trust-region reflective, with
    complex-step Jacobians) over ``system.variable_bounds``; residuals are scaled by
    ``system.derivative_scale()`` (for the HSV: coefficient units).

    Raises
    ------
    TrimError
        When the smallest scaled residual in the valid range exceeds ``tolerance``; the
        message gives the residual and the variables that sit on a bound.
    """
    spec = TrimSpec() if spec is None else spec
    names, bounds, base, free, residual = _problem(system, spec)
    value, z = _solve(names, bounds, spec, residual, tuple(system.input_names), tolerance)
    n = len(system.state_names)
    w = base.copy()
    w[free] = z
    x, u = w[:n], w[n:]
    if not value <= tolerance:
        low, high = bounds
        on_bound = [name for i, name in enumerate(names)
                    if np.isclose(z[i], low[i], atol=1e-9) or np.isclose(z[i], high[i], atol=1e-9)]
        where = f"; at a bound: {', '.join(on_bound)}" if on_bound else ""
        raise TrimError(
            f"no trim of {_describe(system)} within its valid range: smallest scaled "
            f"residual {value:.3g} > {tolerance:g}{where}. Free more variables, change the "
            f"flight condition, or use another coefficient set")
    condition = system.operating_condition() if hasattr(system, "operating_condition") else {}
    return TrimPoint(x=x, u=u, residual=value, xdot=system.rhs(x, u), spec=spec,
                     condition=condition)
