"""Vehicle data: mass, inertias, reference geometry, cruise point and environment."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..datafiles import check_keys, read_toml, require_number
from ..errors import ConfigError

__all__ = ["Vehicle", "Tails", "load_vehicle", "TAIL_CONFIGURATIONS"]

#: ``single``: the winged-cone's one vertical rudder split into two identical halves
#: (delta_3, delta_4 have the same effect); ``canted-twin``: two rudders on fins canted
#: outward by ``cant`` (each fin's force has a side and a vertical part, see docs/model.md).
TAIL_CONFIGURATIONS = ("single", "canted-twin")


@dataclass(frozen=True)
class Tails:
    """The vertical tails that carry the rudders delta_3 (right) and delta_4 (left).

    configuration : one of :data:`TAIL_CONFIGURATIONS`
    cant : float  [rad], outward cant of each fin from the vertical (``canted-twin``)
    root_station : float  [m], lateral distance of each fin's root from the centreline
    """

    configuration: str = "single"
    cant: float = 0.0
    root_station: float = 0.0


@dataclass(frozen=True)
class Vehicle:
    """Rigid-body and reference data of eq. (1)-(2), in SI units.

    Attributes
    ----------
    mass : float  [kg]
    Jxx, Jyy, Jzz : float  [kg m^2], roll, yaw and pitch moments of inertia (paper axes:
        x forward, y up, z right)
    S : float  [m^2], reference area
    L : float  [m], reference length of the moment coefficients
    mach, altitude : float  cruise point [-], [m]
    atmosphere : str  ``"ussa76"`` or ``"exponential"``
    g0, r0 : float  gravity at sea level [m/s^2] and Earth radius [m] of G = m g0 (r0/(r0+H))^2
    position_limit, rate_limit : float  actuator limits [rad], [rad/s]
    tails : Tails  the rudders' fins
    """

    name: str
    mass: float
    Jxx: float
    Jyy: float
    Jzz: float
    S: float
    L: float
    mach: float
    altitude: float
    atmosphere: str
    g0: float
    r0: float
    position_limit: float
    rate_limit: float
    tails: Tails = Tails()
    origin: str = ""


def _inertia(table: dict, mass: float, where: str) -> dict[str, float]:
    if "inertia" in table and "inertia_fit" in table:
        raise ConfigError(f"{where}: give either [vehicle.inertia] or [vehicle.inertia_fit]")
    if "inertia" in table:
        check_keys(table["inertia"], f"{where} [vehicle.inertia]", {"Jxx", "Jyy", "Jzz"})
        return {
            k: require_number(v, f"{where} [vehicle.inertia] {k}", positive=True)
            for k, v in table["inertia"].items()
        }
    if "inertia_fit" in table:
        fit = table["inertia_fit"]
        check_keys(fit, f"{where} [vehicle.inertia_fit]", {"Jxx", "Jyy", "Jzz"})
        result = {}
        for key, coefficients in fit.items():
            if not isinstance(coefficients, list) or len(coefficients) != 3:
                raise ConfigError(f"{where} [vehicle.inertia_fit] {key}: expected [c2, c1, c0]")
            c2, c1, c0 = (require_number(c, f"{where} inertia_fit {key}") for c in coefficients)
            value = c2 * mass**2 + c1 * mass + c0
            result[key] = require_number(value, f"{where} inertia_fit {key} at mass {mass}",
                                         positive=True)
        return result
    raise ConfigError(f"{where}: missing key 'inertia' (or 'inertia_fit') in [vehicle]")


def _tails(table: dict, where: str) -> Tails:
    check_keys(table, f"{where} [tails]", {"configuration"}, {"cant_deg", "root_station"})
    configuration = table["configuration"]
    if configuration not in TAIL_CONFIGURATIONS:
        raise ConfigError(f"{where} [tails] configuration: expected one of "
                          f"{list(TAIL_CONFIGURATIONS)}, got {configuration!r}")
    if configuration == "single":
        if set(table) - {"configuration"}:
            raise ConfigError(f"{where} [tails]: a 'single' fin takes no cant_deg or "
                              f"root_station; use configuration = 'canted-twin'")
        return Tails()
    for key in ("cant_deg", "root_station"):
        if key not in table:
            raise ConfigError(f"{where} [tails]: a 'canted-twin' configuration needs {key!r}")
    cant = require_number(table["cant_deg"], f"{where} [tails] cant_deg")
    if not 0.0 < cant < 90.0:
        raise ConfigError(f"{where} [tails] cant_deg: expected an angle in (0, 90) degrees "
                          f"(0 is two vertical fins with identical effects), got {cant}")
    station = require_number(table["root_station"], f"{where} [tails] root_station")
    if station < 0:
        raise ConfigError(f"{where} [tails] root_station: expected a distance >= 0 m, "
                          f"got {station}")
    return Tails(configuration, math.radians(cant), float(station))


def load_vehicle(name_or_path: str | Path = "winged-cone") -> Vehicle:
    """Load a vehicle file: a shipped name (``"winged-cone"``) or a path to a TOML file."""
    data, origin = read_toml(name_or_path, "vehicles")
    check_keys(data, origin, {"name", "source", "vehicle", "cruise", "environment"},
               {"description", "actuators", "tails"})
    vehicle = data["vehicle"]
    check_keys(vehicle, f"{origin} [vehicle]", {"mass", "S", "L"}, {"inertia", "inertia_fit"})
    mass = require_number(vehicle["mass"], f"{origin} [vehicle] mass", positive=True)
    inertia = _inertia(vehicle, mass, origin)
    cruise = data["cruise"]
    check_keys(cruise, f"{origin} [cruise]", {"mach", "altitude"})
    environment = data["environment"]
    check_keys(environment, f"{origin} [environment]", {"atmosphere", "g0", "r0"})
    if environment["atmosphere"] not in ("ussa76", "exponential"):
        raise ConfigError(
            f"{origin} [environment] atmosphere: expected 'ussa76' or 'exponential', "
            f"got {environment['atmosphere']!r}"
        )
    actuators = data.get("actuators", {})
    check_keys(actuators, f"{origin} [actuators]", set(),
               {"position_limit_deg", "rate_limit_deg_s"})
    return Vehicle(
        name=str(data["name"]),
        mass=mass,
        S=require_number(vehicle["S"], f"{origin} [vehicle] S", positive=True),
        L=require_number(vehicle["L"], f"{origin} [vehicle] L", positive=True),
        mach=require_number(cruise["mach"], f"{origin} [cruise] mach", positive=True),
        altitude=require_number(cruise["altitude"], f"{origin} [cruise] altitude"),
        atmosphere=environment["atmosphere"],
        g0=require_number(environment["g0"], f"{origin} [environment] g0", positive=True),
        r0=require_number(environment["r0"], f"{origin} [environment] r0", positive=True),
        position_limit=math.radians(require_number(
            actuators.get("position_limit_deg", 20.0), "position_limit_deg", positive=True)),
        rate_limit=math.radians(require_number(
            actuators.get("rate_limit_deg_s", 200.0), "rate_limit_deg_s", positive=True)),
        tails=_tails(data.get("tails", {"configuration": "single"}), origin),
        origin=origin,
        **inertia,
    )
