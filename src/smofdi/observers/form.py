"""The interface through which observers run inside the simulation loop.

Every observer of this package (the sliding mode observer of eqs. (10)-(11), Luenberger,
Kalman, unknown-input) is a linear system driven by the command ``u_c`` and the measurement
``y``, plus an optional unit-vector injection:

.. math::
    \\dot z = F z + B_u u_c + K_y y + G_n \\nu, \\qquad
    \\hat x = H_z z + H_y y, \\qquad e_y = y - C \\hat x, \\qquad
    \\nu = \\rho \\frac{P_2 e_y}{\\lVert P_2 e_y \\rVert + \\sigma}

with ``rho = 0`` for observers without a switching term. All signals are deviations from the
trim point. The fault estimate is ``g_hat = W nu`` when the observer gives one.

**The plant's known nonlinearity.** A form with ``Bw`` adds ``Bw psi(y, u_c)`` to
``z'``, the nominal plant's rates at what the observer knows, the measured states (the
unmeasured ones at trim, ``x_m = x_op + C^+ y``) and the commands of the surfaces it takes
through the plant (``plant_inputs``, those outside its unknown input):

.. math::
    \\psi(y, u_c) = f(x_m, u_{op}) - f(x_{op}, u_{op})
        + \\sum_{i \\in \\text{plant inputs}} \\left[f(x_m, u_{op} + u_{c,i} e_i) - f(x_m, u_{op})\\right]

(the surfaces' effects add up in the aerodynamic model). For a sliding mode observer
``Bw = I``, ``K_y = L - A C^+`` and ``B_u`` without the plant inputs' columns, so that its
model is ``x' = A x + B u + phi(y, u)`` with ``phi`` the part of the plant's nonlinearity
that the measurement and the healthy surfaces' commands give, known and compensated, as
sliding mode observers do for ``x' = A x + B u + phi(y, u)`` with a known ``phi`` (Edwards
& Spurgeon, *Sliding Mode Control: Theory and Applications*, 1998). The error dynamics
keep only the remainder's dependence on the unmeasured states and on the surfaces of the
unknown input. (On the winged-cone the pitching moment's curvature in ``alpha`` alone is
0.013 rad/s^2 at 0.02 rad from trim, and a rudder deflected 0.1 rad adds 0.009 rad/s^2 in
pitch: as much as a 0.006 rad flap fault.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["ObserverForm", "Observer", "step_limit", "observer_iosys"]


@dataclass(frozen=True)
class ObserverForm:
    """Matrices of the generic observer above (shapes: n states, m inputs, p outputs, nz
    observer states).

    Attributes
    ----------
    F : (nz, nz)   Bu : (nz, m)   Ky : (nz, p)   Gn : (nz, p)
    Hz : (n, nz)   Hy : (n, p)    C : (p, n)     P2 : (p, p)
    rho, sigma : float   switching gain and boundary layer of eq. (11)
    W : (q, p) or None   reconstruction ``g_hat = W nu``
    name : str
    Bw : (nz, n) or None   how ``psi(y, u_c)`` enters ``z'`` (``None``: the linear observer)
    plant_inputs : (m,) bool or None   the surfaces taken through the plant in ``psi``
    """

    F: np.ndarray
    Bu: np.ndarray
    Ky: np.ndarray
    Gn: np.ndarray
    Hz: np.ndarray
    Hy: np.ndarray
    C: np.ndarray
    P2: np.ndarray
    rho: float
    sigma: float
    W: np.ndarray | None = None
    name: str = "observer"
    Bw: np.ndarray | None = None
    plant_inputs: np.ndarray | None = None

    @property
    def nz(self) -> int:
        return self.F.shape[0]

    def stiffness(self) -> float:
        """Largest |eigenvalue| of the observer's linear part inside the boundary layer,
        ``F - (rho/sigma) G_n P_2 C H_z`` (the rate an explicit step must resolve)."""
        M = self.F.copy()
        if self.rho > 0:
            M = M - (self.rho / self.sigma) * self.Gn @ self.P2 @ self.C @ self.Hz
        return float(np.max(np.abs(np.linalg.eigvals(M)))) if M.size else 0.0


@runtime_checkable
class Observer(Protocol):
    """Anything with a name and an :class:`ObserverForm`."""

    name: str

    def observer_form(self) -> ObserverForm: ...


def step_limit(form: ObserverForm) -> float:
    """Step rule against chattering: ``dt <= 2 / |lambda|_max`` of the observer's linear part
    inside the boundary layer, ``F - (rho/sigma) G_n P2 C H_z`` (so ``dt`` scales with
    ``sigma / rho``).

    Inside the layer the injection is linear with gain ``rho / sigma``. RK4's amplification
    factor ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` is positive for every real ``z`` but
    exceeds 1 in modulus past ``z = -2.785``: a longer step makes the layer unstable, the
    output error leaves it, and the saturated injection then switches from step to step
    (numerical chattering) or the discrete loop settles on a spurious equilibrium with a wrong
    reconstruction. ``|z| <= 2`` keeps every eigenvalue of the closed left half-plane inside
    the stability region (``|R(z)| <= 0.75`` on the half-circle ``|z| = 2``) and, for the real
    ones of a sliding mode observer, ``R(z)`` in ``[1/3, 1)``: a monotone, chatter-free decay.
    Outside the layer the unit-vector injection has the smaller gain ``rho / ||P2 e_y||``.
    """
    stiffness = form.stiffness()
    return 2.0 / stiffness if stiffness > 0 else np.inf


def observer_iosys(form: ObserverForm, state_names=None, input_names=None, output_names=None):
    """The observer as a ``control.NonlinearIOSystem`` (python-control) block, to
    ``interconnect`` with a plant and simulate with ``input_output_response``.

    Inputs ``y[0..p-1]`` (the measurement) then ``u[0..m-1]`` (the command), in deviations
    from the operating point; states ``z``; outputs ``xhat[0..n-1]``, ``nu[0..p-1]`` and
    ``residual`` = ``||e_y||`` (the output error's norm). The names default to those; give
    ``state_names``, ``input_names`` (the plant's inputs) and ``output_names`` (the plant's
    outputs) to name the signals after the plant's.
    """
    import control

    if form.Bw is not None:
        raise ValueError(f"observer {form.name!r} takes the plant's known nonlinearity, which a "
                         f"python-control block does not have: design it without "
                         f"(known_nonlinearity=False)")
    n, p = form.Hz.shape[0], form.C.shape[0]
    m, nz = form.Bu.shape[1], form.nz
    ys = list(output_names) if output_names is not None else [f"y[{i}]" for i in range(p)]
    us = list(input_names) if input_names is not None else [f"u[{i}]" for i in range(m)]
    xs = [f"{s}_hat" for s in state_names] if state_names is not None else \
        [f"xhat[{j}]" for j in range(n)]
    F, Bu, Ky, Gn, Hz, Hy, C, P2 = (form.F, form.Bu, form.Ky, form.Gn, form.Hz, form.Hy,
                                     form.C, form.P2)
    rho, sigma = form.rho, form.sigma

    def signals(z, y):
        xhat = Hz @ z + Hy @ y
        ey = y - C @ xhat
        w = P2 @ ey
        nu = rho * w / (np.linalg.norm(w) + sigma) if rho > 0 else np.zeros(p)
        return xhat, ey, nu

    def updfcn(t, z, v, params):
        y, u = v[:p], v[p:]
        _, _, nu = signals(z, y)
        return F @ z + Bu @ u + Ky @ y + Gn @ nu

    def outfcn(t, z, v, params):
        xhat, ey, nu = signals(z, v[:p])
        return np.concatenate([xhat, nu, [np.linalg.norm(ey)]])

    return control.nlsys(updfcn, outfcn, inputs=ys + us, states=[f"z[{q}]" for q in range(nz)],
                         outputs=xs + [f"nu[{r}]" for r in range(p)] + ["residual"],
                         name=form.name)
