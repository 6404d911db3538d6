"""The command-correlation test: a PLOE judged against what the actuator was asked to do,
for a detector with a fixed threshold.

A partial loss of effectiveness adds ``g_l = (lambda - 1) u_l`` to input ``l`` (eq. (5)), so
the detector's reconstruction ``g_hat`` of the unknown input gains a component proportional
to the command. The adaptive threshold of the HSV follows the command's activity for that reason
(:class:`smofdi.detection.decision.Threshold`); a plant whose disturbances (turbulence) and
commands are both large has a fixed threshold, which a PLOE can stay under while it costs
half the surface's authority. This test asks instead whether ``g_hat`` correlates with the
command more than it does on fault-free flights.

Over fault-free flights the reconstruction already correlates with the commands: the linear
model's effectiveness is not the plant's, and the controller answers the disturbance that the
reconstruction carries. That part is fitted once, by least squares over the calibration
flights, as a gain ``Theta0`` (``g_hat ~ Theta0 u``). The statistic of actuator ``l`` is then
the regression of what is left on that actuator's command over the trailing window ``W``:

.. math::
    T_l(t) = \\frac{|\\langle (g_{hat} - \\Theta_0 u)_l \\, u_l \\rangle_W|}
                  {\\sqrt{\\langle u_l^2 \\rangle_W}}

the size of the least-squares coefficient of ``u_l`` times the command's RMS, in the
reconstruction's units. For a PLOE of ``lambda`` it is about ``|1 - lambda|`` times the
command's RMS; it is bounded by the RMS of the unexplained reconstruction (Cauchy-Schwarz),
so it stays finite where the command is still. Each actuator's level is calibrated like the
detector's threshold, on the largest fault-free ``T_l`` of each flight.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["command_gain", "correlation_statistic", "command_signals"]


def command_signals(observer, design, result) -> tuple[np.ndarray, np.ndarray]:
    """``(g_hat, u)``, (T, k) each: the reconstruction of each of ``design``'s actuator
    columns and that actuator's command (after its limits: what the observer was given).
    The reconstruction is the interval-exact one
    (:meth:`~smofdi.design.smo.SMODesign.equivalent_input` with the times): ``W nu`` lags
    ``g`` by the boundary layer's time constant, which smears a doublet's steps, while the
    exact one's larger sample noise averages out of the window (on the F-16 in light
    turbulence a 50 % rudder PLOE was found after 3.35 s with ``W nu``, 1.92 s with it)."""
    actuators = np.asarray(design.unknown_input.actuators, int)
    exact = design.equivalent_input(observer.nu, observer.e_y, result.t)[:, :actuators.size]
    g_hat = np.vstack([exact, exact[-1:]])  # the last sample has no successor: held
    return g_hat, np.asarray(result.u_c, float)[:, actuators - 1]


def command_gain(pairs) -> np.ndarray:
    """``Theta0`` (k, k), the least-squares gain of ``g_hat ~ Theta0 u`` pooled over the
    ``(g_hat, u)`` sample pairs of fault-free flights."""
    pairs = list(pairs)
    uu = sum(u.T @ u for _, u in pairs)
    gu = sum(g.T @ u for g, u in pairs)
    if not np.all(np.isfinite(uu)) or np.linalg.matrix_rank(uu) < uu.shape[0]:
        raise ValueError("the calibration flights do not move every actuator: the command "
                         "correlation needs commands on each (fly them with a manoeuvre)")
    return np.linalg.solve(uu, gu.T).T


@numba.njit(cache=True, nogil=True)
def _statistic(t, left, u, window, out):  # pragma: no cover - compiled
    """``out[i, c] = |<left u>| / sqrt(<u^2>)``, the means over the samples after ``s`` up to
    ``i``, ``s`` the first with ``t[s] >= t[i] - window`` (the time weights of
    :func:`~smofdi.detection.residuals.moving_mean`), summed directly for each window: the
    running-sum differences of a moving mean lose the quiet windows after a manoeuvre to
    cancellation (a window power of rounding noise, and a statistic of 1e145)."""
    count, k = u.shape
    start = 0
    for i in range(count):
        while t[start] < t[i] - window:
            start += 1
        for c in range(k):
            cross = 0.0
            power = 0.0
            for j in range(start + 1, i + 1):
                dt = t[j] - t[j - 1]
                cross += left[j, c] * u[j, c] * dt
                power += u[j, c] * u[j, c] * dt
            span = t[i] - t[start]
            if i == start or span <= 0.0:  # an empty span: the sample itself
                cross = left[i, c] * u[i, c]
                power = u[i, c] * u[i, c]
                span = 1.0
            out[i, c] = abs(cross) / np.sqrt(power * span) if power > 0.0 else 0.0


def correlation_statistic(t: np.ndarray, g_hat: np.ndarray, u: np.ndarray,
                          gain: np.ndarray, window: float) -> np.ndarray:
    """``T_l(t)`` of each actuator (module docstring), (T, k); 0 where the command has
    not moved over the window."""
    if window <= 0:
        raise ValueError(f"window must be positive, got {window}")
    u = np.ascontiguousarray(u, dtype=float)
    left = np.ascontiguousarray(g_hat - u @ np.asarray(gain, float).T)
    out = np.empty_like(u)
    _statistic(np.ascontiguousarray(t, dtype=float), left, u, float(window), out)
    return out
