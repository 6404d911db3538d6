"""Aerodynamic coefficient sets, eq. (3): data files, validation and a compiled evaluator.

A coefficient set gives the six coefficients ``Cx, Cy, Cz, mx, my, mz`` of eq. (2) as
polynomials in the Mach number, the angles and the deflections. Two file formats exist:

``format = "paper"``
    The exact term structure of eq. (3), one key per term (``Cx0``, ``CxMa``, ``Cxad1``, ...).
``format = "winged-cone"``
    The NASA winged-cone high-speed polynomials (Keshmiri fits), one table per component
    (``CLa``, ``CL_e``, ``Cnr``, ...), each keyed by monomials of ``A`` (angle of attack),
    ``M`` (Mach) and ``D`` (the surface's deflection), e.g. ``A2M2D2``. They are mapped onto
    the paper's axes (x forward, y up, z right): ``Cy = CL``, ``Cz = CY``, ``Cx = CD``,
    ``mx = (b/L) Cl``, ``my = -(b/L) Cn``, ``mz = (c/L) Cm``, ``omega_y = -r``; the right and
    left elevons are ``delta_1, delta_2`` and the single rudder is split into two halves
    ``delta_3, delta_4`` (``f(rud) -> f(delta_3)/2 + f(delta_4)/2``).

Both compile to one :class:`PolynomialTable` of monomials in radians, evaluated by a numba
kernel that allocates nothing (:func:`evaluate_terms` on the table's :class:`TermTable`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numba
import numpy as np

from ..datafiles import check_keys, read_toml, require_number
from ..errors import ConfigError

__all__ = [
    "AeroSet",
    "PolynomialTable",
    "load_aero",
    "CHANNELS",
    "VARIABLES",
    "PAPER_TERMS",
    "WINGED_CONE_TABLES",
    "evaluate_terms",
    "TermTable",
    "TermScratch",
    "term_scratch",
]

CHANNELS = ("Cx", "Cy", "Cz", "mx", "my", "mz")
# Variables of the monomials, in this order. Angles and deflections in rad, rates in rad/s.
VARIABLES = ("Ma", "alpha", "beta", "d1", "d2", "d3", "d4", "wx", "wy", "wz")
_VAR = {name: i for i, name in enumerate(VARIABLES)}
MAX_POWER = 7  # highest power of a variable in a monomial
_WIDTH = MAX_POWER + 1  # a compile-time constant of the kernel
_SLOTS = 4
_ALPHA = 1  # VARIABLES.index("alpha")


class TermTable(NamedTuple):
    """The polynomials as the compiled evaluator reads them, grouped by the monomial without
    alpha (its "rest"): for each rest ``r`` and channel ``c`` a polynomial in alpha.

    poly : (MAX_POWER + 1, R * 6)  coefficient of ``alpha**k`` (row k) for rest ``r`` and
        channel ``c`` in column ``6 r + c``; the rests sorted by falling degree in alpha
    degree_count : (MAX_POWER + 1,) int  rests with a non-zero ``alpha**k`` coefficient or a
        higher one: row k of ``poly`` is zero past column ``6 degree_count[k]``
    index : (R, 3) int  flat indices ``var * (MAX_POWER + 1) + power`` of each rest's factors
    """

    poly: np.ndarray
    degree_count: np.ndarray
    index: np.ndarray


class TermScratch(NamedTuple):
    """Workspaces of :func:`evaluate_terms`: the powers of every variable and the alpha
    polynomials of every (rest, channel)."""

    powers: np.ndarray
    terms: np.ndarray


def term_scratch(table: TermTable, dtype=np.float64) -> TermScratch:
    return TermScratch(np.empty(len(VARIABLES) * _WIDTH, dtype=dtype),
                       np.empty(table.poly.shape[1], dtype=dtype))

# eq. (3): key -> (channel, {variable: power})
PAPER_TERMS: dict[str, tuple[str, dict[str, int]]] = {
    "Cx0": ("Cx", {}),
    "CxMa": ("Cx", {"Ma": 1}),
    "CxMa2": ("Cx", {"Ma": 2}),
    "Cxa": ("Cx", {"alpha": 1}),
    "Cxa2": ("Cx", {"alpha": 2}),
    "Cxad1": ("Cx", {"alpha": 1, "d1": 1}),
    "Cxad2": ("Cx", {"alpha": 1, "d2": 1}),
    "Cxd3": ("Cx", {"d3": 1}),
    "Cxd4": ("Cx", {"d4": 1}),
    "Cy0": ("Cy", {}),
    "CyMa": ("Cy", {"Ma": 1}),
    "CyMa2": ("Cy", {"Ma": 2}),
    "CyMaa": ("Cy", {"Ma": 1, "alpha": 1}),
    "Cya": ("Cy", {"alpha": 1}),
    "Cya2": ("Cy", {"alpha": 2}),
    "Cyd1": ("Cy", {"d1": 1}),
    "Cyd2": ("Cy", {"d2": 1}),
    "Cyd3": ("Cy", {"d3": 1}),
    "Cyd4": ("Cy", {"d4": 1}),
    "CzMab": ("Cz", {"Ma": 1, "beta": 1}),
    "Czab": ("Cz", {"alpha": 1, "beta": 1}),
    "Czb": ("Cz", {"beta": 1}),
    "Czd1": ("Cz", {"d1": 1}),
    "Czd2": ("Cz", {"d2": 1}),
    "Czad3": ("Cz", {"alpha": 1, "d3": 1}),
    "Czad4": ("Cz", {"alpha": 1, "d4": 1}),
    "Cmx_Mab": ("mx", {"Ma": 1, "beta": 1}),
    "Cmx_ab": ("mx", {"alpha": 1, "beta": 1}),
    "Cmx_b": ("mx", {"beta": 1}),
    "Cmx_d3": ("mx", {"d3": 1}),
    "Cmx_d4": ("mx", {"d4": 1}),
    "Cmy_ab": ("my", {"alpha": 1, "beta": 1}),
    "Cmy_b": ("my", {"beta": 1}),
    "Cmy_d1": ("my", {"d1": 1}),
    "Cmy_d2": ("my", {"d2": 1}),
    "Cmy_ad3": ("my", {"alpha": 1, "d3": 1}),
    "Cmy_ad4": ("my", {"alpha": 1, "d4": 1}),
    "Cmz0": ("mz", {}),
    "Cmz_Ma": ("mz", {"Ma": 1}),
    "Cmz_Maa": ("mz", {"Ma": 1, "alpha": 1}),
    "Cmz_a": ("mz", {"alpha": 1}),
    "Cmz_Mad1": ("mz", {"Ma": 1, "d1": 1}),
    "Cmz_Mad2": ("mz", {"Ma": 1, "d2": 1}),
    "Cmz_ad4": ("mz", {"alpha": 1, "d4": 1}),
    "Cmz_ad2": ("mz", {"alpha": 1, "d2": 1}),
}

# winged-cone component -> may its monomials contain D (a deflection)?
WINGED_CONE_TABLES: dict[str, bool] = {
    "CLa": False, "CL_e": True,
    "CDa": False, "CD_e": True, "CD_r": True,
    "CYb": False, "CY_e": True, "CY_r": True,
    "Clb": False, "Cl_e": True, "Cl_r": True, "Clr": False, "Clp": False,
    "Cma": False, "Cm_e": True, "Cm_r": True, "Cmq": False,
    "Cnb": False, "Cn_e": True, "Cn_r": True, "Cnp": False, "Cnr": False,
}  # fmt: skip

_MONOMIAL = re.compile(r"([AMD])(\d*)")
_COMMON_KEYS = {"format", "name", "description", "source", "units", "valid_range"}
_RANGE_KEYS = {"mach", "alpha_deg", "beta_deg", "deflection_deg"}
_UNIT_KEYS = {"alpha", "deflection", "beta"}


@dataclass(frozen=True)
class PolynomialTable:
    """Monomials ``coef * prod(v[var] ** power)`` summed into the six channels.

    Attributes
    ----------
    coef : (K,) ndarray
    channel : (K,) int ndarray, index into :data:`CHANNELS`
    var, power : (K, 4) int ndarrays, index into :data:`VARIABLES` and exponent per slot
    grouped : TermTable  the same polynomials grouped for the compiled evaluator
    """

    coef: np.ndarray
    channel: np.ndarray
    var: np.ndarray
    power: np.ndarray
    grouped: TermTable

    @classmethod
    def from_terms(cls, terms: dict[tuple[int, tuple[tuple[int, int], ...]], float]):
        keys = sorted(terms)
        count = len(keys)
        coef = np.zeros(count)
        channel = np.zeros(count, dtype=np.int64)
        var = np.zeros((count, _SLOTS), dtype=np.int64)
        power = np.zeros((count, _SLOTS), dtype=np.int64)
        groups: dict[tuple[int, tuple[tuple[int, int], ...]], np.ndarray] = {}
        alpha = _VAR["alpha"]
        for k, key in enumerate(keys):
            channel[k], monomial = key
            coef[k] = terms[key]
            for slot, (v, p) in enumerate(monomial):
                var[k, slot], power[k, slot] = v, p
            rest = tuple((v, p) for v, p in monomial if v != alpha)
            if len(rest) > _SLOTS - 1:
                raise ConfigError(f"monomial {monomial} has more than {_SLOTS - 1} factors "
                                  f"besides alpha")
            row = groups.setdefault(rest, np.zeros((MAX_POWER + 1, len(CHANNELS))))
            row[dict(monomial).get(alpha, 0), channel[k]] += coef[k]

        def degree(rest):  # highest power of alpha with a coefficient, any channel
            nonzero = np.flatnonzero(np.any(groups[rest] != 0, axis=1))
            return int(nonzero[-1]) if nonzero.size else 0

        # falling degree in alpha: row k of the evaluation touches the first rests only
        ordered = sorted(groups, key=lambda rest: (-degree(rest), rest))
        poly = np.ascontiguousarray(np.stack([groups[r] for r in ordered], axis=1).reshape(
            MAX_POWER + 1, len(ordered) * len(CHANNELS))) if ordered else np.zeros(
            (MAX_POWER + 1, 0))
        degrees = np.array([degree(r) for r in ordered], dtype=np.int64)
        degree_count = np.array([np.sum(degrees >= k) for k in range(MAX_POWER + 1)],
                                dtype=np.int64)
        degree_count[0] = len(ordered)
        index = np.zeros((len(ordered), _SLOTS - 1), dtype=np.int64)  # 0 -> v[0]**0 = 1
        for r, rest in enumerate(ordered):
            for slot, (v, p) in enumerate(rest):
                index[r, slot] = v * (MAX_POWER + 1) + p
        for array in (coef, channel, var, power, poly, degree_count, index):
            array.setflags(write=False)
        return cls(coef, channel, var, power, TermTable(poly, degree_count, index))

    def at_mach(self, mach: float) -> PolynomialTable:
        """The same polynomials with the Mach number fixed: its powers folded into the
        coefficients and equal monomials merged (fewer terms for the simulation)."""
        terms: dict[tuple[int, tuple[tuple[int, int], ...]], float] = {}
        mach_index = _VAR["Ma"]
        for k in range(self.coef.size):
            factor = self.coef[k]
            monomial = []
            for v, p in zip(self.var[k], self.power[k], strict=True):
                if p == 0:
                    continue
                if v == mach_index:
                    factor *= mach**p
                else:
                    monomial.append((int(v), int(p)))
            key = (int(self.channel[k]), tuple(sorted(monomial)))
            terms[key] = terms.get(key, 0.0) + factor
        return PolynomialTable.from_terms(terms)

    def evaluate(self, variables: np.ndarray) -> np.ndarray:
        """Coefficients ``[Cx, Cy, Cz, mx, my, mz]`` at ``variables`` (ordered as VARIABLES).

        Works for real and complex input (complex-step differentiation).
        """
        v = np.asarray(variables)
        dtype = np.complex128 if np.iscomplexobj(v) else np.float64
        v = v.astype(dtype)
        out = np.zeros(len(CHANNELS), dtype=dtype)
        evaluate_terms(v, self.grouped, term_scratch(self.grouped, dtype), out)
        return out


@numba.njit(cache=True, nogil=True, fastmath=True, inline="always")
def evaluate_terms(v, table, scratch, out):  # pragma: no cover
    """Sum the polynomials of ``table`` (a :class:`TermTable`) into ``out`` (6,) at the
    variables ``v``; ``scratch`` is a :class:`TermScratch` of the same dtype as ``v``.

    Every (rest, channel) polynomial in alpha is summed row by row of ``poly`` over the
    rests that have that power (contiguous, vectorised loops), then each rest's value, the
    product of its other factors, multiplies its six channels' sums (six independent
    accumulators).
    """
    pw, terms = scratch.powers, scratch.terms
    for i in range(v.shape[0]):  # pw[i * (MAX_POWER + 1) + k] = v[i] ** k
        base = i * _WIDTH
        pw[base] = 1.0
        for k in range(1, _WIDTH):  # a fixed count: unrolled (a variable one is slower)
            pw[base + k] = pw[base + k - 1] * v[i]
    poly, count = table.poly, table.degree_count
    for j in range(poly.shape[1]):
        terms[j] = poly[0, j]
    for k in range(1, _WIDTH):
        ak = pw[_ALPHA * _WIDTH + k]
        for j in range(count[k] * 6):
            terms[j] += poly[k, j] * ak
    index = table.index
    zero = 0.0 * pw[0]  # of v's dtype (complex under complex-step differentiation)
    o0 = o1 = o2 = o3 = o4 = o5 = zero
    for r in range(index.shape[0]):
        x = pw[index[r, 0]] * pw[index[r, 1]] * pw[index[r, 2]]
        b = 6 * r
        o0 += terms[b] * x
        o1 += terms[b + 1] * x
        o2 += terms[b + 2] * x
        o3 += terms[b + 3] * x
        o4 += terms[b + 4] * x
        o5 += terms[b + 5] * x
    out[0], out[1], out[2], out[3], out[4], out[5] = o0, o1, o2, o3, o4, o5


@dataclass(frozen=True)
class AeroSet:
    """A validated coefficient set, as loaded from its TOML file.

    Use :meth:`table` to compile it for a flight condition (velocity and reference length).
    """

    name: str
    format: str
    description: str
    source: dict[str, str]
    valid_range: dict[str, tuple[float, float]]
    origin: str
    data: dict[str, Any] = field(repr=False)

    def table(self, velocity: float, reference_length: float, tails=None) -> PolynomialTable:
        """Compile the set into monomials in rad (and rad/s for rates).

        ``tails`` (a :class:`smofdi.models.vehicle.Tails`, default the single fin) maps the
        winged-cone's single rudder onto delta_3 and delta_4. A ``paper`` set gives each
        rudder its own terms (``Cxd3``, ``Cmx_d4``, ...), which already hold whatever fins
        carry them, so it takes no tail geometry.
        """
        terms: dict[tuple[int, tuple[tuple[int, int], ...]], float] = {}
        if self.format == "paper":
            _compile_paper(self.data, terms)
        else:
            _compile_winged_cone(self.data, terms, velocity, reference_length, tails)
        return PolynomialTable.from_terms(terms)

    def check_range(self, mach: float) -> None:
        low, high = self.valid_range["mach"]
        if not low <= mach <= high:
            raise ValueError(
                f"Mach {mach} is outside the valid range [{low}, {high}] of coefficient set "
                f"{self.name!r}; choose a Mach number inside it or another set"
            )


def _add(terms, channel: str, coef: float, monomial: dict[str, int]) -> None:
    items = tuple(sorted((_VAR[v], p) for v, p in monomial.items() if p))
    if len(items) > _SLOTS:
        raise ConfigError(f"monomial {monomial} has more than {_SLOTS} variables")
    key = (CHANNELS.index(channel), items)
    terms[key] = terms.get(key, 0.0) + coef


def _unit_factor(units: dict[str, str], which: str) -> float:
    return math.degrees(1.0) if units[which] == "deg" else 1.0


def _compile_paper(data, terms) -> None:
    units = data["units"]
    fa, fd, fb = (_unit_factor(units, k) for k in ("alpha", "deflection", "beta"))
    factor = {"alpha": fa, "beta": fb, "d1": fd, "d2": fd, "d3": fd, "d4": fd, "Ma": 1.0}
    for key, value in data["coefficients"].items():
        channel, monomial = PAPER_TERMS[key]
        scale = math.prod(factor[v] ** p for v, p in monomial.items())
        _add(terms, channel, value * scale, monomial)


def _parse_monomial(key: str, where: str, allow_d: bool) -> dict[str, int]:
    if key == "1":
        return {}
    parts = _MONOMIAL.findall(key)
    if "".join(s + p for s, p in parts) != key or not parts:
        raise ConfigError(
            f"{where}: key {key!r} is not a monomial of A, M, D such as 'A2M' or '1'"
        )
    powers: dict[str, int] = {}
    for symbol, power in parts:
        if symbol in powers:
            raise ConfigError(f"{where}: key {key!r} repeats {symbol}")
        if symbol == "D" and not allow_d:
            raise ConfigError(f"{where}: key {key!r} has D, but this component has no deflection")
        p = int(power) if power else 1
        if not 1 <= p <= MAX_POWER:
            raise ConfigError(f"{where}: key {key!r} has a power outside 1..{MAX_POWER}")
        powers[symbol] = p
    return powers


def _component(data, name: str, surface: str | None, fa: float, fd: float):
    """Terms of one winged-cone component as (coef in rad units, monomial)."""
    result = []
    for key, value in data[name].items():
        powers = _parse_monomial(key, f"[{name}]", WINGED_CONE_TABLES[name])
        monomial: dict[str, int] = {}
        scale = value
        if "A" in powers:
            monomial["alpha"] = powers["A"]
            scale *= fa ** powers["A"]
        if "M" in powers:
            monomial["Ma"] = powers["M"]
        if "D" in powers:
            monomial[surface] = powers["D"]
            scale *= fd ** powers["D"]
        result.append((scale, monomial))
    return result


def _compile_winged_cone(data, terms, velocity: float, reference_length: float,
                         tails=None) -> None:
    units = data["units"]
    fa, fd, fb = (_unit_factor(units, k) for k in ("alpha", "deflection", "beta"))
    mapping = data["mapping"]
    span, chord = mapping["span"], mapping["chord"]
    lateral = span / reference_length
    longitudinal = chord / reference_length
    damping = mapping.get("rate_damping", True)
    p_hat = span / (2.0 * velocity)  # p b / 2V with p = omega_x
    r_hat = -span / (2.0 * velocity)  # r b / 2V with r = -omega_y
    q_hat = chord / (2.0 * velocity)  # q c / 2V with q = omega_z

    def put(channel, scale, name, surface=None, extra=None):
        for coef, monomial in _component(data, name, surface, fa, fd):
            if extra is not None:
                variable, factor = extra
                monomial = {**monomial, variable: 1}
                coef = coef * factor
            _add(terms, channel, scale * coef, monomial)

    canted = tails is not None and tails.configuration == "canted-twin"
    cos_cant = math.cos(tails.cant) if canted else 1.0
    sin_cant = math.sin(tails.cant) if canted else 0.0

    def surfaces(channel, scale, elevon, rudder, antisymmetric):
        put(channel, scale, elevon, "d1")
        put(channel, -scale if antisymmetric else scale, elevon, "d2")
        if rudder is not None:  # each fin carries half of the single rudder's data
            side = cos_cant if canted and channel in ("Cz", "my") else 1.0
            put(channel, 0.5 * scale * side, rudder, "d3")
            put(channel, 0.5 * scale * side, rudder, "d4")

    def canted_fins():
        """The fins' normal force N_i = q S CY_r(delta_i) / 2 acts along the fin normal
        ``(0, -s_i sin G, cos G)`` (s = +1 right, -1 left; G the cant) at the centre of
        pressure the single fin's data place at ``x_f`` aft and ``d`` up the fin: its
        vertical part adds lift ``-s_i sin G N_i`` and, at ``x_f``, the pitch
        ``s_i sin G My_i`` (``x_f N = -My`` of the vertical fin); its arm about the x axis
        grows by ``root_station sin G`` (docs/model.md)."""
        for surface, s in (("d3", 1.0), ("d4", -1.0)):
            put("Cy", -0.5 * s * sin_cant, "CY_r", surface)
            put("mx", 0.5 * sin_cant * tails.root_station / reference_length, "CY_r", surface)
            put("mz", -0.5 * s * sin_cant * lateral, "Cn_r", surface)

    # Cx = CD, Cy = CL (paper y is up), Cz = CY (paper z is right)
    put("Cx", 1.0, "CDa")
    surfaces("Cx", 1.0, "CD_e", "CD_r", False)
    put("Cy", 1.0, "CLa")
    surfaces("Cy", 1.0, "CL_e", None, False)
    put("Cz", 1.0, "CYb", extra=("beta", fb))
    surfaces("Cz", 1.0, "CY_e", "CY_r", True)
    # mx = (b/L) Cl
    put("mx", lateral, "Clb", extra=("beta", fb))
    surfaces("mx", lateral, "Cl_e", "Cl_r", True)
    # my = -(b/L) Cn (paper y axis is up, US z axis is down)
    put("my", -lateral, "Cnb", extra=("beta", fb))
    surfaces("my", -lateral, "Cn_e", "Cn_r", True)
    # mz = (c/L) Cm
    put("mz", longitudinal, "Cma")
    surfaces("mz", longitudinal, "Cm_e", "Cm_r", False)
    if canted:
        canted_fins()
    if damping:
        put("mx", lateral, "Clp", extra=("wx", p_hat))
        put("mx", lateral, "Clr", extra=("wy", r_hat))
        put("my", -lateral, "Cnp", extra=("wx", p_hat))
        put("my", -lateral, "Cnr", extra=("wy", r_hat))
        put("mz", longitudinal, "Cmq", extra=("wz", q_hat))


def _validate(data: dict[str, Any], where: str) -> None:
    fmt = data.get("format")
    if fmt not in ("paper", "winged-cone"):
        raise ConfigError(f"{where}: key 'format' must be 'paper' or 'winged-cone', got {fmt!r}")
    if fmt == "paper":
        check_keys(data, where, {"format", "name", "source", "units", "valid_range",
                                 "coefficients"}, {"description"})
        coefficients = data["coefficients"]
        check_keys(coefficients, f"{where} [coefficients]", set(PAPER_TERMS))
        for key, value in coefficients.items():
            require_number(value, f"{where} [coefficients] {key}")
    else:
        tables = set(WINGED_CONE_TABLES)
        check_keys(data, where, {"format", "name", "source", "units", "valid_range", "mapping"}
                   | tables, {"description"})
        check_keys(data["mapping"], f"{where} [mapping]", {"span", "chord"}, {"rate_damping"})
        for key in ("span", "chord"):
            require_number(data["mapping"][key], f"{where} [mapping] {key}", positive=True)
        if not isinstance(data["mapping"].get("rate_damping", True), bool):
            raise ConfigError(f"{where} [mapping] rate_damping: expected true or false")
        for name in tables:
            if not isinstance(data[name], dict) or not data[name]:
                raise ConfigError(f"{where}: [{name}] must be a non-empty table of monomials")
            for key, value in data[name].items():
                _parse_monomial(key, f"{where} [{name}]", WINGED_CONE_TABLES[name])
                require_number(value, f"{where} [{name}] {key}")
    if not isinstance(data["source"], dict) or not data["source"]:
        raise ConfigError(f"{where}: [source] must record where the numbers come from")
    check_keys(data["units"], f"{where} [units]", _UNIT_KEYS)
    for key, unit in data["units"].items():
        if unit not in ("rad", "deg"):
            raise ConfigError(f"{where} [units] {key}: expected 'rad' or 'deg', got {unit!r}")
    check_keys(data["valid_range"], f"{where} [valid_range]", _RANGE_KEYS)
    for key, pair in data["valid_range"].items():
        ok = isinstance(pair, list) and len(pair) == 2
        low, high = (require_number(v, f"{where} [valid_range] {key}") for v in pair) if ok else (0, 0)
        if not ok or low >= high:
            raise ConfigError(f"{where} [valid_range] {key}: expected [low, high] with low < high")


def load_aero(name_or_path: str | Path = "winged-cone") -> AeroSet:
    """Load and validate a coefficient set: a shipped name or a path to a TOML file.

    Shipped sets: ``"winged-cone"`` (NASA winged-cone database mapped to the paper's axes)
    and ``"paper-lsq"`` (least-squares fit onto the exact terms of eq. (3)).

    Raises
    ------
    ConfigError
        On an unknown or missing key, a non-finite number, or a malformed monomial; the
        message names the key.
    """
    data, origin = read_toml(name_or_path, "aero")
    _validate(data, origin)
    valid_range = {k: (float(a), float(b)) for k, (a, b) in data["valid_range"].items()}
    return AeroSet(
        name=str(data["name"]),
        format=data["format"],
        description=str(data.get("description", "")),
        source={k: str(v) for k, v in data["source"].items()},
        valid_range=valid_range,
        origin=origin,
        data=data,
    )
