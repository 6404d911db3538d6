"""The flight envelope as a grid: Mach x altitude vertices with their membership functions,
and the trim table of a vehicle over such a grid.

:class:`EnvelopeGrid` holds the vertices of a schedule and the triangular (hat)
memberships whose product blends them; :class:`TrimTable` trims a model at the vertices of
a fine grid when a flight first needs them and interpolates bilinearly between. Both are
used by the scheduled flight computer (:mod:`smofdi.schedule`) and by the simulation, which
takes a stuck value given from the trim along a trajectory from this table.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np

from ..errors import TrimError
from .hsv import HSVModel

__all__ = ["EnvelopeGrid", "TrimTable", "DEFAULT_TRIM_GRID", "trim_or_reason", "trim_table"]


@dataclass(frozen=True)
class EnvelopeGrid:
    """The vertices of the schedule: every Mach number of ``mach`` at every altitude [m] of
    ``altitude`` (each strictly increasing). Vertex ``k = a * len(altitude) + b``."""

    mach: tuple[float, ...] = tuple(float(m) for m in range(10, 19))
    altitude: tuple[float, ...] = tuple(float(h) for h in range(28000, 38001, 2000))

    def __post_init__(self):
        for name in ("mach", "altitude"):
            values = tuple(float(v) for v in getattr(self, name))
            if not values or not all(math.isfinite(v) for v in values):
                raise ValueError(f"the envelope grid's {name} must be finite numbers")
            if any(b <= a for a, b in zip(values, values[1:], strict=False)):
                raise ValueError(f"the envelope grid's {name} values must increase strictly, "
                                 f"got {values}")
            object.__setattr__(self, name, values)

    @property
    def size(self) -> int:
        return len(self.mach) * len(self.altitude)

    def vertex(self, k: int) -> tuple[float, float]:
        """``(Mach, altitude)`` of vertex ``k``."""
        a, b = divmod(int(k), len(self.altitude))
        return self.mach[a], self.altitude[b]

    def vertices(self) -> list[tuple[float, float]]:
        return [self.vertex(k) for k in range(self.size)]

    def contains(self, mach, altitude) -> np.ndarray:
        mach, altitude = np.asarray(mach, float), np.asarray(altitude, float)
        tol = 1e-9
        return ((mach >= self.mach[0] - tol) & (mach <= self.mach[-1] + tol)
                & (altitude >= self.altitude[0] - tol) & (altitude <= self.altitude[-1] + tol))

    def membership(self, mach, altitude) -> tuple[np.ndarray, np.ndarray]:
        """The four vertices of the cell of each ``(mach, altitude)`` and their weights
        ``Lambda_a(Ma) Lambda_b(H)``, both ``(T, 4)``; ``ValueError`` outside the grid."""
        mach = np.atleast_1d(np.asarray(mach, float))
        altitude = np.atleast_1d(np.asarray(altitude, float))
        outside = ~self.contains(mach, altitude)
        if outside.any():
            k = int(np.flatnonzero(outside)[0])
            raise ValueError(
                f"Mach {mach[k]:g} at {altitude[k]:.0f} m is outside the schedule's grid (Mach "
                f"{self.mach[0]:g}-{self.mach[-1]:g}, altitude {self.altitude[0]:.0f}-"
                f"{self.altitude[-1]:.0f} m); widen the grid or fly inside it")
        ia, wa = _hat(np.asarray(self.mach), mach)
        ib, wb = _hat(np.asarray(self.altitude), altitude)
        na = len(self.altitude)
        ia1 = np.minimum(ia + 1, len(self.mach) - 1)
        ib1 = np.minimum(ib + 1, na - 1)
        vertex = np.stack([ia * na + ib, ia1 * na + ib, ia * na + ib1, ia1 * na + ib1], axis=1)
        weight = np.stack([(1 - wa) * (1 - wb), wa * (1 - wb), (1 - wa) * wb, wa * wb], axis=1)
        return vertex.astype(np.int64), weight

    def box_vertices(self, mach_low: float, mach_high: float, altitude_low: float,
                     altitude_high: float) -> list[int]:
        """The vertices of every cell that meets the box ``[mach_low, mach_high] x
        [altitude_low, altitude_high]`` (``ValueError`` when the box leaves the grid)."""
        self.membership([mach_low, mach_high], [altitude_low, altitude_high])
        ia = _cells(np.asarray(self.mach), mach_low, mach_high)
        ib = _cells(np.asarray(self.altitude), altitude_low, altitude_high)
        na = len(self.altitude)
        return sorted({a * na + b for a in ia for b in ib})

    def to_dict(self) -> dict:
        return {"mach": list(self.mach), "altitude": list(self.altitude)}


def _cells(nodes: np.ndarray, low: float, high: float) -> range:
    """The node indices of the cells that meet ``[low, high]`` (and their upper nodes)."""
    if nodes.size == 1:
        return range(1)
    first = int(np.clip(np.searchsorted(nodes, low, side="right") - 1, 0, nodes.size - 2))
    last = int(np.clip(np.searchsorted(nodes, high, side="left"), 1, nodes.size - 1))
    return range(first, last + 1)


def _hat(nodes: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cell index and the weight of the upper node of the hat functions on ``nodes``."""
    if nodes.size == 1:
        return np.zeros(values.size, dtype=np.int64), np.zeros(values.size)
    i = np.clip(np.searchsorted(nodes, values, side="right") - 1, 0, nodes.size - 2)
    w = np.clip((values - nodes[i]) / (nodes[i + 1] - nodes[i]), 0.0, 1.0)
    return i.astype(np.int64), w


#: the default grid of the trim table: Mach by 0.125, altitude by 500 m (see docs/model.md)
DEFAULT_TRIM_GRID = EnvelopeGrid(tuple(10.0 + 0.125 * i for i in range(65)),
                                 tuple(float(h) for h in range(28000, 38001, 500)))


def trim_or_reason(model: HSVModel, mach: float, altitude: float, rebuild: bool = True):
    """The model at ``(mach, altitude)`` and its trim inside the surfaces' travel, or the
    reason there is none (a string). ``rebuild``: a model compiled for that condition (a
    design vertex), else the same table moved there (:meth:`HSVModel.at`, a trim table)."""
    limit = model.vehicle.position_limit
    local = None
    try:
        local = (model.with_condition(mach=mach, altitude=altitude) if rebuild
                 else model.at(mach, altitude))
        point = local.trim()
    except (TrimError, ValueError) as exc:
        return local, " ".join(str(exc).split())
    if np.max(np.abs(point.u)) > limit:
        return local, (f"the trim needs a deflection of "
                       f"{math.degrees(np.max(np.abs(point.u))):.1f} deg, past the surfaces' "
                       f"travel of {math.degrees(limit):.1f} deg")
    for name, value in zip(local.state_names + local.input_names,
                           np.concatenate([point.x, point.u]), strict=True):
        low, high = local.variable_bounds(name)
        if min(value - low, high - value) < 1e-6:  # held by the set's range, not in balance
            return local, (f"the trim reaches the coefficient set's bound on {name} "
                           f"({math.degrees(value):.2f} deg): outside its validity range")
    return local, point


@dataclass(frozen=True, eq=False)
class TrimTable:
    """The flight computer's trim table: trims of ``model`` on a fine ``grid``, each computed
    when first needed, bilinear in Mach and altitude between them. The trim's deflections
    follow the coefficients' Mach polynomials closely (on the observers' grid, Mach by 1, a
    bilinear trim is off by up to 0.01 rad, as much as a stuck fault), so it has a grid of
    its own (:data:`DEFAULT_TRIM_GRID`: at the 1277 cell centres where the corners trim, the
    deflections are off by 1.2e-4 rad (median), 2.4e-4 rad (99th percentile) and 7.1e-4 rad
    (worst, next to the untrimmable corner Mach 10, 38 km), the states by 1.8e-4 rad at
    most; ``docs/model.md``)."""

    model: HSVModel
    grid: EnvelopeGrid = DEFAULT_TRIM_GRID
    _points: dict = field(default_factory=dict, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _stacked: dict = field(default_factory=dict, repr=False)

    def point(self, k: int):
        """The trim at vertex ``k`` (a TrimPoint) or why there is none (a string); computed
        once (a flight's threads wait for it rather than trim it twice)."""
        point = self._points.get(k)
        if point is None:
            with self._lock:
                point = self._points.get(k)
                if point is None:
                    point = self._points[k] = self._trim(k)
        return point

    def _trim(self, k: int):
        """Trim vertex ``k`` and stack the trim by vertex for the blend (under the lock)."""
        return self._stack(k, self.solve(k))

    def solve(self, k: int):
        """The trim at vertex ``k`` or why there is none, computed (not kept)."""
        return trim_or_reason(self.model, *self.grid.vertex(k), rebuild=False)[1]

    def missing(self, cells) -> list[int]:
        """Those of the vertices ``cells`` whose trim is not kept yet."""
        return [int(k) for k in cells if k not in self._points]

    def fill(self, points: dict) -> None:
        """Keep ``points`` (vertex -> :meth:`solve`'s result, computed elsewhere: in
        processes beside the observers' design) where none is kept yet."""
        with self._lock:
            for k, point in points.items():
                if k not in self._points:
                    self._points[k] = self._stack(k, point)

    def _stack(self, k: int, point):
        """Stack a trim by vertex for the blend (under the lock); ``point`` back."""
        if not isinstance(point, str):
            if not self._stacked:
                self._stacked.update(x=np.zeros((self.grid.size, point.x.size)),
                                     u=np.zeros((self.grid.size, point.u.size)))
            self._stacked["x"][k], self._stacked["u"][k] = point.x, point.u
        return point

    def operating_points(self, mach, altitude) -> tuple[np.ndarray, np.ndarray]:
        """``x_op (T, n)`` and ``u_op (T, m)`` at each ``(mach, altitude)``; ``ValueError``
        naming a needed vertex without a trim."""
        vertex, weight = self.grid.membership(mach, altitude)
        for k in np.unique(vertex[weight > 0]).tolist():
            point = self.point(k)
            if isinstance(point, str):
                m, h = self.grid.vertex(k)
                raise ValueError(f"the trim table has no trim at Mach {m:g}, {h:.0f} m, which "
                                 f"the flight needs: {point}")
        xs, us = self._stacked["x"], self._stacked["u"]
        return (np.einsum("tk,tki->ti", weight, xs[vertex]),
                np.einsum("tk,tki->ti", weight, us[vertex]))


_TABLES: dict = {}


def trim_table(model: HSVModel) -> TrimTable:
    """The :class:`TrimTable` of ``model`` on :data:`DEFAULT_TRIM_GRID`, one per model (its
    coefficient table and parameters) and process, so that every flight shares its trims."""
    key = (id(model.table), model.params.tobytes())
    table = _TABLES.get(key)
    if table is None:
        if len(_TABLES) >= 64:
            _TABLES.pop(next(iter(_TABLES)))
        table = _TABLES[key] = TrimTable(model)
    return table
