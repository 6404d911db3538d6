"""The nonlinear HSV attitude model, eqs. (1)-(3).

States ``x = [omega_x, omega_y, omega_z, alpha, beta, gamma_v]`` (roll, yaw and pitch rates
[rad/s], angle of attack, sideslip and velocity bank [rad]); inputs
``u = [delta_1, delta_2, delta_3, delta_4]`` (right / left body flap, right / left rudder
[rad], absolute deflections). Paper axes: x forward, y up, z right.

.. math::
    \\dot\\omega_x &= (M_x + s (J_{zz} - J_{yy}) \\omega_y \\omega_z) / J_{xx} \\\\
    \\dot\\omega_y &= (M_y + s (J_{xx} - J_{zz}) \\omega_x \\omega_z) / J_{yy} \\\\
    \\dot\\omega_z &= (M_z + s (J_{yy} - J_{xx}) \\omega_x \\omega_y) / J_{zz} \\\\
    \\dot\\alpha &= \\omega_z + \\tan\\beta (\\omega_y \\sin\\alpha - \\omega_x \\cos\\alpha)
                   - (Y - G \\cos\\gamma_v) / (m V \\cos\\beta) \\\\
    \\dot\\beta &= \\omega_x \\sin\\alpha + \\omega_y \\cos\\alpha + (Z + G \\sin\\gamma_v)/(m V) \\\\
    \\dot\\gamma_v &= (\\omega_x \\cos\\alpha - \\omega_y \\sin\\alpha) / \\cos\\beta
                     + (Y \\tan\\beta - G \\tan\\beta \\cos\\gamma_v) / (m V)

with ``s = +1`` for eq. (1) as printed (``euler_terms="paper"``) and ``s = -1`` for the
standard Euler equations (``euler_terms="standard"``): the printed gyroscopic terms have the
opposite sign of the textbook ``J_x \\dot\\omega_x = M_x + (J_y - J_z) \\omega_y \\omega_z``.
The speed ``V``, altitude ``H`` and so the dynamic pressure and gravity are fixed at the
cruise point, as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np

from ..atmosphere import atmosphere as evaluate_atmosphere
from ..validation import as_vector
from .aero import (
    VARIABLES,
    AeroSet,
    PolynomialTable,
    TermScratch,
    TermTable,
    evaluate_terms,
    load_aero,
    term_scratch,
)
from .vehicle import Vehicle, load_vehicle

__all__ = ["HSVModel", "FlightCondition", "STATE_NAMES", "INPUT_NAMES", "hsv_rhs",
           "hsv_rhs_scaled", "P_RATE", "PAPER_C",
           "PAPER_D", "RHSScratch", "rhs_scratch"]

STATE_NAMES = ("omega_x", "omega_y", "omega_z", "alpha", "beta", "gamma_v")
INPUT_NAMES = ("delta_1", "delta_2", "delta_3", "delta_4")
N_STATES = 6
N_INPUTS = 4

#: The paper's measurement: the three rates and alpha, C = [I4 0].
PAPER_C = np.hstack([np.eye(4), np.zeros((4, 2))])
#: The paper's uncertainty distribution, D = 0.1 e4 (eta enters the alpha equation).
PAPER_D = np.array([[0.0], [0.0], [0.0], [0.1], [0.0], [0.0]])

# Layout of the parameter vector of the compiled right-hand side.
# P_RATE scales the rates in the coefficients' monomials: the winged-cone's rate damping
# enters as p b / 2V, compiled at the model's speed; at another speed V' the table stays and
# the rates are scaled by V / V' (1 for a set without speed dependence).
P_MASS, P_JXX, P_JYY, P_JZZ, P_V, P_QS, P_QSL, P_G, P_MACH, P_GYRO, P_RATE = range(11)
N_PARAMS = 11


@dataclass(frozen=True)
class FlightCondition:
    """The cruise point: Mach, altitude and the quantities derived from them.

    Attributes
    ----------
    mach : float
    altitude : float  [m]
    velocity : float  V = Ma a(H) [m/s] unless given
    density : float  rho(H) [kg/m^3]
    dynamic_pressure : float  q = rho V^2 / 2 [Pa]
    gravity : float  G = m g0 (r0 / (r0 + H))^2 [N], eq. (2)
    atmosphere : str
    """

    mach: float
    altitude: float
    velocity: float
    density: float
    dynamic_pressure: float
    gravity: float
    atmosphere: str


class RHSScratch(NamedTuple):
    """Workspaces of :func:`hsv_rhs`: the monomial variables (10,), the evaluator's scratch
    and the six coefficients."""

    variables: np.ndarray
    terms: TermScratch
    coefficients: np.ndarray


def rhs_scratch(table: TermTable, dtype=np.float64) -> RHSScratch:
    return RHSScratch(np.empty(len(VARIABLES), dtype=dtype), term_scratch(table, dtype),
                      np.empty(6, dtype=dtype))


@numba.njit(cache=True, nogil=True, inline="always")
def hsv_rhs(x, u, params, table, scratch, out):  # pragma: no cover
    """Compiled eq. (1)-(2): write xdot into ``out`` (6,).

    ``table`` is a :class:`~smofdi.models.aero.TermTable` (the coefficient polynomials),
    ``scratch`` an :class:`RHSScratch` of the same dtype as ``x``; nothing is allocated.
    """
    hsv_rhs_scaled(x, u, params, table, scratch, out, 1.0)


@numba.njit(cache=True, nogil=True, inline="always")
def hsv_rhs_scaled(x, u, params, table, scratch, out, rate_scale):  # pragma: no cover
    """:func:`hsv_rhs` with the rates of the coefficients' monomials scaled by
    ``rate_scale`` (``params[P_RATE]`` at another speed than the table's; the literal 1 of
    :func:`hsv_rhs` is folded away by the compiler)."""
    v, c = scratch.variables, scratch.coefficients
    wx, wy, wz, alpha, beta, gamma = x[0], x[1], x[2], x[3], x[4], x[5]
    v[0] = params[P_MACH]
    v[1] = alpha
    v[2] = beta
    v[3] = u[0]
    v[4] = u[1]
    v[5] = u[2]
    v[6] = u[3]
    v[7] = wx * rate_scale
    v[8] = wy * rate_scale
    v[9] = wz * rate_scale
    evaluate_terms(v, table, scratch.terms, c)  # eq. (3)
    mass = params[P_MASS]
    jxx, jyy, jzz = params[P_JXX], params[P_JYY], params[P_JZZ]
    velocity = params[P_V]
    gravity = params[P_G]
    s = params[P_GYRO]
    # eq. (2): Y = q S Cy, Z = q S Cz, M = q S L m
    lift = params[P_QS] * c[1]
    side = params[P_QS] * c[2]
    mx = params[P_QSL] * c[3]
    my = params[P_QSL] * c[4]
    mz = params[P_QSL] * c[5]
    sa, ca = np.sin(alpha), np.cos(alpha)
    tb, cb = np.tan(beta), np.cos(beta)
    mv = mass * velocity
    # eq. (1)
    out[0] = (mx + s * (jzz - jyy) * wy * wz) / jxx
    out[1] = (my + s * (jxx - jzz) * wx * wz) / jyy
    out[2] = (mz + s * (jyy - jxx) * wx * wy) / jzz
    out[3] = wz + tb * (wy * sa - wx * ca) - (lift - gravity * np.cos(gamma)) / (mv * cb)
    out[4] = wx * sa + wy * ca + (side + gravity * np.sin(gamma)) / mv
    out[5] = (wx * ca - wy * sa) / cb + (lift * tb - gravity * tb * np.cos(gamma)) / mv


@dataclass(frozen=True)
class HSVModel:
    """Nonlinear HSV attitude model of eqs. (1)-(3) at a fixed cruise point.

    Build it with :meth:`default`, :meth:`from_file` or the constructor :meth:`build`.

    Attributes
    ----------
    vehicle : Vehicle
    aero : AeroSet
    condition : FlightCondition
    euler_terms : str  ``"paper"`` (eq. (1) as printed) or ``"standard"``
    table : PolynomialTable  the coefficient set compiled for this condition (Mach free)
    params : (10,) ndarray  parameter vector of :func:`hsv_rhs`
    flight_table : PolynomialTable  the table the dynamics evaluate: ``table`` at the cruise
        Mach number (``table`` itself for a model moved by :meth:`at`)
    """

    vehicle: Vehicle
    aero: AeroSet
    condition: FlightCondition
    euler_terms: str
    table: PolynomialTable = field(repr=False)
    params: np.ndarray = field(repr=False)
    flight_table: PolynomialTable = field(repr=False)

    state_names = STATE_NAMES
    input_names = INPUT_NAMES

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(
        cls,
        vehicle: Vehicle | str | Path = "winged-cone",
        aero: AeroSet | str | Path = "winged-cone",
        *,
        mach: float | None = None,
        altitude: float | None = None,
        velocity: float | None = None,
        atmosphere: str | None = None,
        euler_terms: str = "paper",
        strict_range: bool = True,
    ) -> HSVModel:
        """Assemble a model from a vehicle and a coefficient set (names, paths or objects).

        ``mach``, ``altitude`` and ``atmosphere`` override the vehicle file's cruise point;
        ``velocity`` overrides ``V = Ma a(H)``. A Mach number outside the coefficient set's
        valid range raises ``ValueError`` (``strict_range=False`` turns it into a warning).
        """
        if not isinstance(vehicle, Vehicle):
            vehicle = load_vehicle(vehicle)
        if not isinstance(aero, AeroSet):
            aero = load_aero(aero)
        if euler_terms not in ("paper", "standard"):
            raise ValueError(
                f"euler_terms must be 'paper' (eq. (1) as printed) or 'standard', got "
                f"{euler_terms!r}"
            )
        mach = vehicle.mach if mach is None else float(mach)
        altitude = vehicle.altitude if altitude is None else float(altitude)
        atmosphere = vehicle.atmosphere if atmosphere is None else atmosphere
        if not (math.isfinite(mach) and mach > 0):
            raise ValueError(f"mach must be a positive finite number, got {mach}")
        try:
            aero.check_range(mach)
        except ValueError as exc:
            if strict_range:
                raise
            import warnings

            warnings.warn(str(exc), stacklevel=2)
        air = evaluate_atmosphere(atmosphere, altitude)
        if velocity is None:
            velocity = mach * air.speed_of_sound
        elif not (math.isfinite(velocity) and velocity > 0):
            raise ValueError(f"velocity must be a positive finite number, got {velocity}")
        q = 0.5 * air.density * velocity**2
        gravity = vehicle.mass * vehicle.g0 * (vehicle.r0 / (vehicle.r0 + altitude)) ** 2  # eq. (2)
        condition = FlightCondition(mach, altitude, float(velocity), air.density, q, gravity,
                                    atmosphere)
        table = aero.table(velocity, vehicle.L, vehicle.tails)
        params = np.zeros(N_PARAMS)
        params[P_MASS] = vehicle.mass
        params[P_JXX], params[P_JYY], params[P_JZZ] = vehicle.Jxx, vehicle.Jyy, vehicle.Jzz
        params[P_V] = velocity
        params[P_QS] = q * vehicle.S
        params[P_QSL] = q * vehicle.S * vehicle.L
        params[P_G] = gravity
        params[P_MACH] = mach
        params[P_GYRO] = 1.0 if euler_terms == "paper" else -1.0
        params[P_RATE] = 1.0
        params.setflags(write=False)
        return cls(vehicle, aero, condition, euler_terms, table, params, table.at_mach(mach))

    @classmethod
    def default(cls, **overrides) -> HSVModel:
        """The winged-cone vehicle with the winged-cone coefficient database at Mach 15,
        33,528 m (USSA76 air)."""
        return cls.build("winged-cone", "winged-cone", **overrides)

    @classmethod
    def from_file(cls, path: str | Path, vehicle: Vehicle | str | Path = "winged-cone",
                  **overrides) -> HSVModel:
        """A model whose coefficient set is read from the TOML file at ``path``."""
        return cls.build(vehicle, load_aero(path), **overrides)

    def with_condition(self, **overrides) -> HSVModel:
        """The same vehicle and coefficients at another flight condition or sign option."""
        keys = ("mach", "altitude", "velocity", "atmosphere", "euler_terms")
        current = {
            "mach": self.condition.mach,
            "altitude": self.condition.altitude,
            "atmosphere": self.condition.atmosphere,
            "euler_terms": self.euler_terms,
        }
        current.update({k: v for k, v in overrides.items() if k in keys})
        return HSVModel.build(self.vehicle, self.aero, **current)

    def with_vehicle(self, vehicle: Vehicle) -> HSVModel:
        """The same coefficient set and flight condition for another mass and inertia (a
        dispersed plant); the compiled coefficient tables are reused."""
        if (vehicle.S, vehicle.L, vehicle.tails) != (self.vehicle.S, self.vehicle.L,
                                                      self.vehicle.tails):
            return HSVModel.build(vehicle, self.aero, mach=self.condition.mach,
                                  altitude=self.condition.altitude,
                                  atmosphere=self.condition.atmosphere,
                                  euler_terms=self.euler_terms)
        c = self.condition
        gravity = vehicle.mass * vehicle.g0 * (vehicle.r0 / (vehicle.r0 + c.altitude)) ** 2
        params = self.params.copy()
        params[P_MASS] = vehicle.mass
        params[P_JXX], params[P_JYY], params[P_JZZ] = vehicle.Jxx, vehicle.Jyy, vehicle.Jzz
        params[P_G] = gravity
        params.setflags(write=False)
        return replace(self, vehicle=vehicle, condition=replace(c, gravity=gravity),
                       params=params)

    def parameters_at(self, mach, altitude) -> np.ndarray:
        """The parameter vector of :func:`hsv_rhs` at other flight conditions, ``(k, 11)``
        for ``k`` Mach numbers and altitudes [m], for this model's coefficient table (the
        table with Mach free, :attr:`table`): speed ``V = Ma a(H)``, ``q S``, ``q S L``, the
        gravity of eq. (2), the Mach number and the rate scale (:data:`P_RATE`). The model's
        own condition gives :attr:`params` (to rounding)."""
        mach = np.atleast_1d(np.asarray(mach, float))
        altitude = np.broadcast_to(np.asarray(altitude, float), mach.shape)
        v = self.vehicle
        table_speed = self.params[P_V] * self.params[P_RATE]  # the speed the table is for
        # the atmosphere once per distinct altitude (a level flight has one)
        levels, where = np.unique(altitude, return_inverse=True)
        air = [evaluate_atmosphere(self.condition.atmosphere, float(h)) for h in levels]
        density = np.array([a.density for a in air])[where]
        sound = np.array([a.speed_of_sound for a in air])[where]
        velocity = mach * sound
        q = 0.5 * density * velocity**2
        out = np.repeat(self.params[None, :], mach.size, axis=0)
        out[:, P_V] = velocity
        out[:, P_QS] = q * v.S
        out[:, P_QSL] = q * v.S * v.L
        out[:, P_G] = v.mass * v.g0 * (v.r0 / (v.r0 + altitude)) ** 2  # eq. (2)
        out[:, P_MACH] = mach
        speed_dependent = self.aero.format != "paper"
        out[:, P_RATE] = table_speed / velocity if speed_dependent else 1.0
        return out

    def at(self, mach: float, altitude: float) -> HSVModel:
        """This vehicle at another flight condition, reusing the compiled coefficient table
        (its rates scaled by :data:`P_RATE`, the Mach number an input of the table): the
        dynamics of :meth:`with_condition` to rounding, without compiling a table (a trim
        at many conditions). ``ValueError`` outside the coefficient set's Mach range."""
        mach, altitude = float(mach), float(altitude)
        self.aero.check_range(mach)
        params = self.parameters_at(mach, altitude)[0]
        params.setflags(write=False)
        air = evaluate_atmosphere(self.condition.atmosphere, altitude)
        condition = FlightCondition(mach, altitude, float(params[P_V]), air.density,
                                    0.5 * air.density * float(params[P_V]) ** 2,
                                    float(params[P_G]), self.condition.atmosphere)
        return replace(self, condition=condition, params=params, flight_table=self.table)

    # ------------------------------------------------------------------ evaluation
    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``f(x, u)`` of eq. (1) without input checks (the fast path for trim and
        linearisation); accepts complex arrays, for complex-step derivatives."""
        dtype = np.complex128 if (np.iscomplexobj(x) or np.iscomplexobj(u)) else np.float64
        table = self.flight_table.grouped
        out = np.empty(N_STATES, dtype=dtype)
        hsv_rhs_scaled(np.asarray(x, dtype), np.asarray(u, dtype), self.params, table,
                       rhs_scratch(table, dtype), out, self.params[P_RATE])
        return out

    def dynamics(self, t: float, x, u) -> np.ndarray:
        """State derivative ``xdot = f(x, u)`` of eq. (1), shape (6,).

        Parameters
        ----------
        t : float  time [s] (the model is time-invariant; kept for the (t, x, u) order)
        x : (6,) array_like  state
        u : (4,) array_like  absolute deflections [rad]
        """
        x = as_vector("x", x, N_STATES)
        u = as_vector("u", u, N_INPUTS)
        return self.rhs(x, u)

    def coefficients(self, x, u) -> np.ndarray:
        """The six coefficients ``[Cx, Cy, Cz, mx, my, mz]`` of eq. (3) at ``(x, u)``."""
        x = as_vector("x", x, N_STATES)
        u = as_vector("u", u, N_INPUTS)
        return self.table.evaluate(self.variables(x, u))

    def variables(self, x, u, mach: float | None = None) -> np.ndarray:
        """The monomial variables of eq. (3), ordered as ``smofdi.models.aero.VARIABLES``."""
        x = np.asarray(x)
        u = np.asarray(u)
        mach = self.condition.mach if mach is None else mach
        return np.concatenate(([mach], x[3:5], u, x[0:3]))

    def operating_condition(self) -> dict:
        """The flight condition a trim holds for: Mach number and altitude [m]."""
        return {"mach": self.condition.mach, "altitude": self.condition.altitude}

    def describe(self) -> str:
        return (f"coefficient set {self.aero.name!r} at Mach {self.condition.mach}, altitude "
                f"{self.condition.altitude:.0f} m")

    def variable_bounds(self, name: str) -> tuple[float, float]:
        """Range [rad] a trim may search for state or input ``name``: the coefficient set's
        valid range for alpha, beta and the deflections, +-90 deg for the others."""
        limits = self.aero.valid_range
        if name == "alpha":
            a, b = limits["alpha_deg"]
        elif name == "beta":
            a, b = limits["beta_deg"]
        elif name in INPUT_NAMES:
            a, b = limits["deflection_deg"]
        else:  # rates and gamma_v
            a, b = -90.0, 90.0
        return math.radians(a), math.radians(b)

    def derivative_scale(self) -> np.ndarray:
        """Factors that turn each state derivative into a dimensionless residual.

        Rate rows are divided by ``q S L / J`` (they become moment-coefficient errors); the
        angle rows by ``G / (m V)`` (force errors as a fraction of the weight).
        """
        v = self.vehicle
        qsl = self.params[P_QSL]
        angle = self.condition.gravity / (v.mass * self.condition.velocity)
        return np.array([qsl / v.Jxx, qsl / v.Jyy, qsl / v.Jzz, angle, angle, angle])

    # ------------------------------------------------------------------ trim, linearise
    def trim(self, spec=None, **kwargs):
        """Equilibrium of eq. (1); see :func:`smofdi.models.trim.trim`."""
        from .trim import trim

        return trim(self, spec, **kwargs)

    def linearize(self, trim_point=None, C=None, D=None):
        """Taylor linearisation at a trim point, eq. (4), with the paper's ``C = [I4 0]`` and
        ``D = 0.1 e4`` unless given; see :func:`smofdi.models.linearize.linearize`."""
        from .linearize import linearize

        point = self.trim() if trim_point is None else trim_point
        return linearize(self, point.x, point.u, C=PAPER_C if C is None else C,
                         D=PAPER_D if D is None else D)
