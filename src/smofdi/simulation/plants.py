"""Plant strategies of the stepping loop: ``xdot = f(x, u)`` for each kind of plant.

Each plant is a record (a ``NamedTuple`` of its constant arrays) with a scratch record of its
own; :func:`plant_derivative` is resolved by the record's type when the loop is compiled, so
the one stepping loop of :mod:`smofdi.simulation.core` gets one specialisation per plant
kind with the plant's code inlined, and no run-time dispatch.

* :class:`HSVPlant`: the nonlinear attitude model of eqs. (1)-(3) (absolute state and
  deflections; scratch :class:`smofdi.models.hsv.RHSScratch`);
* :class:`TrajectoryHSVPlant`: the same model flying a trajectory: its parameter vector
  (speed, dynamic pressure, gravity, Mach number, see
  :meth:`smofdi.models.hsv.HSVModel.parameters_at`) tabulated on a uniform time grid and
  interpolated linearly at each evaluation time, the coefficient table with Mach free;
* :class:`LinearPlant`: ``xdot = A x + B u`` (state and input in deviations).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba.extending import overload

from ..models.aero import TermTable
from ..models.hsv import P_RATE, hsv_rhs, hsv_rhs_scaled, rhs_scratch

__all__ = ["HSVPlant", "TrajectoryHSVPlant", "TrajectoryScratch", "LinearPlant", "LinearScratch",
           "plant_derivative", "plant_scratch", "plant_rates"]


class HSVPlant(NamedTuple):
    """Parameter vector and grouped coefficient polynomials of :func:`hsv_rhs`."""

    params: np.ndarray
    table: TermTable


class TrajectoryHSVPlant(NamedTuple):
    """Parameter vectors ``params (k, 11)`` at the times ``t0 + i step`` and the grouped
    coefficient polynomials with Mach free."""

    params: np.ndarray
    t0: float
    step: float
    table: TermTable


class TrajectoryScratch(NamedTuple):
    """The interpolated parameter vector and :func:`hsv_rhs`'s scratch."""

    params: np.ndarray
    rhs: tuple


class LinearPlant(NamedTuple):
    A: np.ndarray
    B: np.ndarray


class LinearScratch(NamedTuple):
    unused: np.ndarray


def plant_scratch(plant) -> tuple:
    """A fresh scratch record for ``plant``."""
    if isinstance(plant, HSVPlant):
        return rhs_scratch(plant.table)
    if isinstance(plant, TrajectoryHSVPlant):
        return TrajectoryScratch(np.empty(plant.params.shape[1]), rhs_scratch(plant.table))
    if isinstance(plant, LinearPlant):
        return LinearScratch(np.empty(0))
    raise TypeError(f"no plant strategy for {type(plant).__name__}")


def plant_derivative(plant, scratch, t, x, u, out):  # pragma: no cover - compiled only
    """``out = f(t, x, u)`` for the plant record ``plant`` (compiled code only)."""
    raise NotImplementedError("plant_derivative runs inside compiled code")


@overload(plant_derivative, inline="always")
def _plant_derivative(plant, scratch, t, x, u, out):  # pragma: no cover - compiled only
    kind = getattr(plant, "instance_class", None)
    if kind is HSVPlant:
        def hsv(plant, scratch, t, x, u, out):  # eq. (1)
            hsv_rhs(x, u, plant.params, plant.table, scratch, out)
        return hsv
    if kind is TrajectoryHSVPlant:
        def trajectory(plant, scratch, t, x, u, out):  # eq. (1) at the condition of time t
            table = plant.params
            last = table.shape[0] - 1
            position = (t - plant.t0) / plant.step
            i = int(np.floor(position))
            if i < 0:
                i, w = 0, 0.0
            elif i >= last:
                i, w = max(last - 1, 0), 1.0 if last > 0 else 0.0
            else:
                w = position - i
            j = min(i + 1, last)
            params = scratch.params
            for q in range(params.shape[0]):
                params[q] = (1.0 - w) * table[i, q] + w * table[j, q]
            hsv_rhs_scaled(x, u, params, plant.table, scratch.rhs, out, params[P_RATE])
        return trajectory
    if kind is LinearPlant:
        def linear(plant, scratch, t, x, u, out):  # xdot = A x + B u
            A, B = plant.A, plant.B
            for j in range(A.shape[0]):
                acc = 0.0
                for q in range(A.shape[1]):
                    acc += A[j, q] * x[q]
                for i in range(B.shape[1]):
                    acc += B[j, i] * u[i]
                out[j] = acc
        return linear
    return None


@numba.njit(cache=True, nogil=True)
def plant_rates(plant, scratch, x, u):  # pragma: no cover - compiled
    """``f(x, u)`` of a compiled plant record at time 0 (a fixed-condition plant) from
    Python: the model's dynamics without Python's overhead."""
    out = np.empty(x.shape[0])
    plant_derivative(plant, scratch, 0.0, x, u, out)
    return out
