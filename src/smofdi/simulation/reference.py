"""Reference mode: the closed loop of any runner integrated by ``scipy.integrate.solve_ivp``
at tight tolerance, assembled in plain Python from the public objects, for checking the
compiled loop.

Nothing here uses :mod:`smofdi.simulation.core`: the plant is the runner's
:meth:`~smofdi.simulation.engine.ClosedLoopRunner.dynamics`, the faults act through their own
``apply`` methods, the manoeuvre is read from its components, and the integration restarts at
every breakpoint (and at every step when there is noise, held per step as in the engine).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from ..observers.form import ObserverForm
from .records import Outputs
from .scenario import Scenario

__all__ = ["reference_run", "observer_outputs", "observer_derivative", "ReferenceLoop"]


def observer_outputs(form: ObserverForm, z, y):
    """``(xhat, e_y, nu)`` of one observer, eqs. (10)-(11) in observer form."""
    xhat = form.Hz @ z + form.Hy @ y
    e_y = y - form.C @ xhat
    w = form.P2 @ e_y
    nu = form.rho * w / (np.linalg.norm(w) + form.sigma) if form.rho > 0 else np.zeros_like(w)
    return xhat, e_y, nu


def observer_derivative(form: ObserverForm, z, uc, y, psi=None):
    """``z'``; ``psi`` the plant's known rates ``psi(y, u_c)``, for a form with ``Bw``
    (:mod:`smofdi.observers.form`)."""
    _, _, nu = observer_outputs(form, z, y)
    dz = form.F @ z + form.Bu @ uc + form.Ky @ y + form.Gn @ nu
    if form.Bw is not None:
        dz = dz + form.Bw @ psi
    return dz


def _midpoint(grid: np.ndarray, t: float) -> float:
    """Midpoint of the step a sample at ``t`` belongs to: the one it starts, within the
    loop's tolerance of 1e-9 steps (``t`` may be off a step time by rounding)."""
    tolerance = 1e-9 * np.min(np.diff(grid))
    k = min(max(np.searchsorted(grid, t + tolerance, side="right") - 1, 0), grid.size - 2)
    return 0.5 * (grid[k] + grid[k + 1])


class ReferenceLoop:
    """The closed loop of ``runner`` for ``scenario`` as plain Python functions of
    ``(t, tm, s)`` (``tm`` the midpoint of the step, which decides the fault windows)."""

    def __init__(self, runner, scenario: Scenario):
        self.runner, self.scenario = runner, scenario
        self.packed = pk = runner.packed
        self.grid = runner.grid(scenario)
        self.noise = runner.noise(scenario, self.grid)
        self.n_act = pk.m if pk.actuated else 0
        self.dynamics = runner.dynamics_of(scenario)

    def reference_state(self, t: float) -> np.ndarray:
        pk = self.packed
        xref = np.zeros(pk.n)
        for c in self.scenario.maneuver.components:
            dt = t - c.start
            if dt < 0:
                continue
            j = pk.state_names.index(c.state)
            if c.kind == "doublet":
                xref[j] += c.amplitude if dt < c.width else (-c.amplitude if dt < 2 * c.width
                                                             else 0.0)
            else:
                xref[j] += c.amplitude * math.sin(2 * math.pi * c.frequency * dt)
        return xref

    def signals(self, t: float, tm: float, s: np.ndarray):
        """``(u_l, u (absolute), y, u_c)`` at ``t`` (eq. (5) with the saturation, noise held
        per step): ``u_l`` the command after the position limit (the observers' input),
        ``u_c`` the feedback's."""
        pk, act = self.packed, self.packed.actuators
        loop = pk.loop
        xt = s[:pk.n] - loop.x_op
        uc = -loop.K @ (xt - self.reference_state(t))
        position = s[pk.n:pk.n + self.n_act] if self.n_act else uc
        lam, f = np.ones(pk.m), np.zeros(pk.m)
        for fault in self.scenario.faults:
            if fault.active(tm):
                i = fault.actuator - 1
                lam[i], f[i] = fault.apply(lam[i], f[i], t, loop.u_op[i], act.position)
        u_abs = np.clip(loop.u_op + lam * position + f, -act.saturation, act.saturation)
        u_l = np.clip(loop.u_op + position, -act.saturation, act.saturation) - loop.u_op
        y = loop.C @ xt
        if self.noise.shape[0]:
            k = min(np.searchsorted(self.grid, tm, side="right") - 1, self.noise.shape[0] - 1)
            y = y + self.noise[k]
        return u_l, u_abs, y, uc

    def known_rates(self, t: float, y, u_l) -> tuple[np.ndarray, np.ndarray]:
        """The nominal plant's rates of :mod:`smofdi.observers.form` at ``x_m = x_op + C^+
        y``: ``f(x_m, u_op) - f(x_op, u_op)`` and, for each surface ``i``, ``f(x_m, u_op +
        u_l,i e_i) - f(x_m, u_op)`` (rows), from which each observer's ``psi`` adds its
        own."""
        loop, f = self.packed.loop, self.runner.dynamics
        x_m = loop.x_op + np.linalg.pinv(loop.C) @ y
        at_m = f(t, x_m, loop.u_op)
        surfaces = np.empty((loop.u_op.size, at_m.size))
        for i in range(loop.u_op.size):
            u = loop.u_op.copy()
            u[i] += u_l[i]
            surfaces[i] = f(t, x_m, u) - at_m
        return at_m - f(t, loop.x_op, loop.u_op), surfaces

    def rhs(self, t: float, s: np.ndarray, tm: float) -> np.ndarray:
        pk, act = self.packed, self.packed.actuators
        unc = self.scenario.uncertainty
        u_l, u_abs, y, uc = self.signals(t, tm, s)
        eta = np.array(unc.amplitude) * np.sin(np.array(unc.frequency) * t + np.array(unc.phase))
        parts = [self.dynamics(t, s[:pk.n], u_abs) + pk.loop.D @ eta]
        if self.n_act:
            a = s[pk.n:pk.n + self.n_act]
            parts.append(np.clip((uc - a) / act.time_constant, -act.rate, act.rate))
        offset = pk.n + self.n_act
        known = self.known_rates(t, y, u_l) \
            if any(form.Bw is not None for form in pk.forms) else None
        for form in pk.forms:
            psi = None
            if form.Bw is not None:
                through = np.zeros(pk.m, bool) if form.plant_inputs is None \
                    else np.asarray(form.plant_inputs, bool)
                psi = known[0] + known[1][through].sum(axis=0)
            parts.append(observer_derivative(form, s[offset:offset + form.nz], u_l, y, psi))
            offset += form.nz
        return np.concatenate(parts)

    def integrate(self, times: np.ndarray, method: str, rtol: float, atol: float):
        """The state at ``times`` by ``solve_ivp`` restarted at every breakpoint; returns
        ``(t, S, diverged, t_end)``."""
        grid, scenario = self.grid, self.scenario
        cuts = grid if scenario.sensors is not None else scenario.breakpoints()
        s = self.runner.initial_state(scenario)
        pieces_t, pieces_s = [], []
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            inside = times[(times >= a) & (times < b)] if b < grid[-1] else \
                times[(times >= a) & (times <= b)]
            solution = solve_ivp(self.rhs, (a, b), s, method=method, rtol=rtol, atol=atol,
                                 dense_output=True, args=(0.5 * (a + b),))
            if solution.status < 0 or not np.all(np.isfinite(solution.y[:, -1])):
                return *_stack(pieces_t, pieces_s, s.size), True, float(solution.t[-1])
            if inside.size:
                pieces_t.append(inside)
                pieces_s.append(solution.sol(inside).T)
            s = solution.y[:, -1]
            if np.any(np.abs(s[:self.packed.n] - self.packed.loop.x_op) > self.packed.loop.bound):
                return *_stack(pieces_t, pieces_s, s.size), True, float(b)
        return *_stack(pieces_t, pieces_s, s.size), False, float(grid[-1])

    def outputs(self, t: np.ndarray, S: np.ndarray) -> Outputs:
        """The recorded signals of the states ``S`` at ``t``, as the compiled loop's."""
        pk = self.packed
        n, m, p, no = pk.n, pk.m, pk.p, len(pk.forms)
        rows = [self.signals(ti, _midpoint(self.grid, ti), si) for ti, si in zip(t, S, strict=True)]
        out = Outputs(t, S[:, :n], np.array([r[0] for r in rows]).reshape(-1, m),
                      np.array([r[1] - pk.loop.u_op for r in rows]).reshape(-1, m),
                      np.array([r[2] for r in rows]).reshape(-1, p), np.zeros((t.size, no, n)),
                      np.zeros((t.size, no, p)), np.zeros((t.size, no, p)))
        offset = n + self.n_act
        for o, form in enumerate(pk.forms):
            for k in range(t.size):
                z = S[k, offset:offset + form.nz]
                out.xhat[k, o], out.ey[k, o], out.nu[k, o] = observer_outputs(form, z, out.y[k])
            offset += form.nz
        return out


def _stack(pieces_t, pieces_s, size):
    t = np.concatenate(pieces_t) if pieces_t else np.zeros(0)
    S = np.concatenate(pieces_s) if pieces_s else np.zeros((0, size))
    return t, S


def reference_run(runner, scenario: Scenario, method: str = "Radau", rtol: float = 1e-10,
                  atol: float = 1e-12, times=None):
    """Integrate ``scenario`` on ``runner``'s closed loop with ``solve_ivp``; signals are
    reported at ``times`` (default: the engine's recorded grid)."""
    runner.check(scenario)
    if scenario.sensors is not None and scenario.sensors.discrete:
        raise ValueError("the reference integrates the continuous-time loop; run the "
                         "sampled-data loop (Sensors(observer='discrete')) in the engine, or "
                         "give Sensors(observer='continuous')")
    reference = ReferenceLoop(runner, scenario)
    times = scenario.output_times(reference.grid) if times is None else np.asarray(times, float)
    t, S, diverged, t_end = reference.integrate(times, method, rtol, atol)
    return runner.result(scenario, reference.outputs(t, S), t.size, diverged, t_end)
