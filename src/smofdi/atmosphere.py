"""Atmosphere models: the 1976 US Standard Atmosphere and the exponential density model.

Both return density, temperature, pressure and speed of sound at a geometric altitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["AtmosphereState", "ussa76", "exponential", "atmosphere", "ATMOSPHERES"]

R_AIR = 287.05287  # J/(kg K), specific gas constant of air (USSA76)
G0 = 9.80665  # m/s^2, standard gravity (USSA76)
R_EARTH_GEOPOTENTIAL = 6_356_766.0  # m, USSA76 Earth radius for geopotential altitude
GAMMA_AIR = 1.4

# Layer bases: geopotential altitude [m], base temperature [K], lapse rate [K/m], pressure [Pa].
_LAYERS = (
    (0.0, 288.15, -0.0065, 101325.0),
    (11000.0, 216.65, 0.0, 22632.06),
    (20000.0, 216.65, 0.0010, 5474.889),
    (32000.0, 228.65, 0.0028, 868.0187),
    (47000.0, 270.65, 0.0, 110.9063),
    (51000.0, 270.65, -0.0028, 66.93887),
    (71000.0, 214.65, -0.0020, 3.956420),
)
_TOP_GEOPOTENTIAL = 84852.0  # m, upper end of the seven-layer model


@dataclass(frozen=True)
class AtmosphereState:
    """Air at one altitude.

    Attributes
    ----------
    altitude : float
        Geometric altitude [m].
    density : float
        Air density rho [kg/m^3].
    temperature : float
        Temperature [K].
    pressure : float
        Pressure [Pa].
    speed_of_sound : float
        a = sqrt(1.4 R T) [m/s].
    """

    altitude: float
    density: float
    temperature: float
    pressure: float
    speed_of_sound: float


def _check_altitude(altitude: float) -> float:
    altitude = float(altitude)
    if not math.isfinite(altitude):
        raise ValueError(f"altitude must be finite, got {altitude}")
    geopotential = R_EARTH_GEOPOTENTIAL * altitude / (R_EARTH_GEOPOTENTIAL + altitude)
    if geopotential < 0.0 or geopotential > _TOP_GEOPOTENTIAL:
        raise ValueError(
            f"altitude {altitude:.0f} m is outside the US Standard Atmosphere 1976 range "
            f"(0 to about 86,000 m geometric); choose an altitude inside it"
        )
    return geopotential


def ussa76(altitude: float) -> AtmosphereState:
    """US Standard Atmosphere 1976 at a geometric altitude [m] (0 to 86 km).

    .. math:: H = r_0 z / (r_0 + z),\\quad T = T_b + L_b (H - H_b),\\quad
              p = p_b (T/T_b)^{-g_0/(R L_b)}\\ (L_b \\ne 0),\\quad \\rho = p / (R T)
    """
    H = _check_altitude(altitude)
    base = _LAYERS[0]
    for layer in _LAYERS:
        if H >= layer[0]:
            base = layer
    Hb, Tb, lapse, pb = base
    T = Tb + lapse * (H - Hb)
    if lapse == 0.0:
        p = pb * math.exp(-G0 * (H - Hb) / (R_AIR * Tb))
    else:
        p = pb * (T / Tb) ** (-G0 / (R_AIR * lapse))
    rho = p / (R_AIR * T)
    return AtmosphereState(float(altitude), rho, T, p, math.sqrt(GAMMA_AIR * R_AIR * T))


def exponential(altitude: float, rho0: float = 1.225, scale_height: float = 7315.2) -> AtmosphereState:
    """Exponential density model rho = rho0 exp(-H / hs) used in winged-cone studies.

    Temperature, pressure and speed of sound are taken from USSA76 at the same altitude;
    only the density follows the exponential law (rho0 = 1.225 kg/m^3, hs = 7315.2 m).
    """
    standard = ussa76(altitude)
    rho = rho0 * math.exp(-float(altitude) / scale_height)
    return AtmosphereState(
        standard.altitude, rho, standard.temperature, standard.pressure, standard.speed_of_sound
    )


ATMOSPHERES = {"ussa76": ussa76, "exponential": exponential}


def atmosphere(name: str, altitude: float) -> AtmosphereState:
    """Evaluate the atmosphere model called ``name`` (``"ussa76"`` or ``"exponential"``)."""
    try:
        model = ATMOSPHERES[name]
    except KeyError:
        raise ValueError(
            f"unknown atmosphere model {name!r}; choose one of {sorted(ATMOSPHERES)}"
        ) from None
    return model(altitude)
