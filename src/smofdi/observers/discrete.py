"""Observers run by a flight computer: the exact discretisation of an observer form at the
frame period, and the boundary-layer condition of a discrete-time sliding mode observer.

Over a frame ``[t_j, t_j + T]`` the observer of :mod:`smofdi.observers.form`,
``z' = F z + Bu u_c + Ky y + Gn nu``, sees the command ``u_c`` and the injection ``nu`` held
(zero-order hold: they are computed once per frame) and the measurement between two samples,
taken as linear between ``y_j`` and ``y_{j+1}`` (first-order hold, causal: the update runs
when ``y_{j+1}`` arrives). Integrating exactly:

.. math::
    z_{j+1} = \\Phi z_j + G_u u_j + G_{y0} y_j + G_{y1} y_{j+1} + G_n \\nu_j
        \\; (+ G_w \\psi(y_j, u_j)),
    \\qquad \\Phi = e^{F T}

with the ``G`` from one block exponential (Van Loan): for ``w`` linear over the frame,
``exp([[F, B, 0], [0, 0, I/T], [0, 0, 0]] T) = [[Phi, Gamma0, Gamma1], ...]`` gives
``z(T) = Phi z + (Gamma0 - Gamma1) w_j + Gamma1 w_{j+1}``. As ``T -> 0`` the update is the
continuous observer's (tested). A form that takes the plant's known nonlinearity (``Bw``,
:mod:`smofdi.observers.form`) holds ``psi(y_j, u_j)`` over the frame as it holds the
command.

**Boundary layer at a frame rate.** In the SMO's canonical coordinates the output error
obeys ``e2' = l_v e2 + E2 g - nu`` (proof of Theorem 1), and inside the boundary layer
``nu = (rho/sigma) P e2`` (``P = P2_unit``, eigenvalues ``0 < lambda_P <= 1``). With
``l_v = -a I`` and ``nu`` held over the frame, each frame maps ``e2`` along an eigenvector of
``P`` by

.. math:: \\mu = e^{-aT} - \\frac{1 - e^{-aT}}{a} \\frac{\\rho \\lambda_P}{\\sigma}.

``mu < 0`` makes the error change sign every frame (the discrete injection chatters; below
``-1`` the layer is unstable and the sliding motion is lost). ``mu >= 0`` for every
``lambda_P`` needs ``sigma >= rho (e^{aT} - 1) / a`` (``~ rho T``: one frame of full
injection must not cross the layer). :func:`boundary_layer` takes twice that, so that
``mu >= e^{-aT} / 2``: the layer error at least halves per frame, monotonically. Outside the
layer the reaching condition is the continuous one, eq. (24).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .form import ObserverForm

__all__ = ["DiscreteForm", "discretise", "boundary_layer", "layer_radius", "SAFETY"]

#: the factor over the chatter-free limit sigma >= rho (e^{aT} - 1) / a
SAFETY = 2.0


@dataclass(frozen=True)
class DiscreteForm:
    """An observer form discretised at ``period`` (see the module's update equation); the
    output maps ``Hz, Hy, C``, ``P2``, ``rho``, ``sigma``, ``W`` and the name are the
    continuous form's (``form``)."""

    form: ObserverForm
    period: float
    Phi: np.ndarray
    Gu: np.ndarray
    Gy0: np.ndarray
    Gy1: np.ndarray
    Gn: np.ndarray
    Gw: np.ndarray | None = None

    @property
    def name(self) -> str:
        return self.form.name

    def layer_map(self) -> np.ndarray:
        """The frame-to-frame map of ``z`` inside the boundary layer (``nu`` linear,
        ``y`` fixed): ``Phi - (rho/sigma) Gn P2 C Hz``."""
        f = self.form
        if f.rho <= 0:
            return self.Phi
        return self.Phi - (f.rho / f.sigma) * self.Gn @ f.P2 @ f.C @ f.Hz


def discretise(form: ObserverForm, period: float) -> DiscreteForm:
    """The exact discretisation of ``form`` at the frame ``period`` [s]: ``u_c`` and ``nu``
    held, ``y`` linear between samples."""
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"the frame period must be positive, got {period}")
    nz, m, p = form.nz, form.Bu.shape[1], form.Ky.shape[1]
    held = [form.Bu, form.Ky, form.Gn] + ([form.Bw] if form.Bw is not None else [])
    B = np.hstack(held)
    k = B.shape[1]
    M = np.zeros((nz + 2 * k, nz + 2 * k))
    M[:nz, :nz] = form.F
    M[:nz, nz:nz + k] = B
    M[nz:nz + k, nz + k:] = np.eye(k) / period
    E = expm(M * period)
    Phi, Gamma0, Gamma1 = E[:nz, :nz], E[:nz, nz:nz + k], E[:nz, nz + k:]
    Gu = Gamma0[:, :m]
    Gy0 = Gamma0[:, m:m + p] - Gamma1[:, m:m + p]
    Gy1 = Gamma1[:, m:m + p]
    Gn = Gamma0[:, m + p:m + 2 * p]
    Gw = Gamma0[:, m + 2 * p:] if form.Bw is not None else None
    return DiscreteForm(form, float(period), Phi, Gu, Gy0, Gy1, Gn, Gw)


def boundary_layer(rho: float, a: float, period: float, safety: float = SAFETY) -> float:
    """The smallest boundary layer ``sigma`` for a frame ``period``: ``safety * rho
    (e^{aT} - 1) / a`` (``a``: the rate of ``l_v = -a I``; the module's condition)."""
    if a <= 0:
        return safety * rho * period
    return float(safety * rho * np.expm1(a * period) / a)


def layer_radius(discrete: DiscreteForm) -> float:
    """Spectral radius of the boundary-layer map: below 1 the discrete injection keeps the
    sliding motion; 1 or more, the output error leaves the layer and the injection chatters."""
    M = discrete.layer_map()
    return float(np.max(np.abs(np.linalg.eigvals(M)))) if M.size else 0.0
