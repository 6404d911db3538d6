"""The one compiled stepping loop of every simulation: plant + LQR + faults + uncertainty +
observers, integrated by any explicit Runge-Kutta tableau.

:func:`integrate` runs one scenario: fixed steps on a given grid (landing on every fault and
manoeuvre time), the stages of a :class:`~smofdi.simulation.tableaus.Tableau` (RK4, DOP853,
...), samples recorded at the step starts or, for a method with a dense output, anywhere
inside a step, and one divergence rule; with continuous-time observers, the plant first on
its own long steps and the observers after it along its path. The plant is a strategy
resolved when the loop is compiled (:mod:`smofdi.simulation.plants`). Nothing here validates input:
:mod:`smofdi.simulation.engine` does, once, before the call.

The integrated state is ``s = [x (n), actuator positions (m, when modelled), z_1, z_2, ...]``
and the closed loop, all signals deviations from the operating point ``(x_op, u_op)``:

.. math::
    u_c &= -K (x - x_{op} - x_{ref}(t)) + u_{ext}(t) \\\\
    u &= \\operatorname{sat}(u_{op} + \\lambda(t) \\, a + f(t) + g(t)) - u_{op}
        \\quad \\text{(eq. (5); } a = u_c \\text{ or the actuator position)} \\\\
    u_l &= \\operatorname{sat}(u_{op} + a) - u_{op}
        \\quad \\text{(the limited command: the observers' input, recorded as } u_c) \\\\
    \\dot x &= f_{plant}(x, u_{op} + u) + D \\eta(t), \\qquad y = C (x - x_{op}) + v_k
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import types
from numba.extending import overload

from ..faults import KIND_BIAS, KIND_DRIFT, KIND_HARDOVER, KIND_OSCILLATORY, KIND_PLOE, KIND_STUCK
from .allocation import box_qp
from .plants import plant_derivative
from .records import sparse_rows
from .scenario import DOUBLET
from .tableaus import TABLEAUS

__all__ = ["integrate", "external_frame", "fault_state", "method_record", "METHOD_RECORDS",
           "STATUS_COMPLETED", "STATUS_DIVERGED", "DERIVATIVE", "BOTH", "SIGNALS"]

STATUS_COMPLETED = 0
STATUS_DIVERGED = 1

# what one evaluation of the closed loop computes (see closed_loop_rhs)
DERIVATIVE, BOTH, SIGNALS = range(3)



# An integration method is selected by the type of a small record, one record class per
# tableau of TABLEAUS: integrate is compiled once per method with that tableau's
# coefficients as constants (read from the tableau's data), as diffrax traces its tableaus.
class RK4Method(NamedTuple):
    """Selects the ``rk4`` tableau in :func:`integrate`."""

    code: int = 0


class DOP853Method(NamedTuple):
    """Selects the ``dop853`` tableau in :func:`integrate`."""

    code: int = 0


#: name -> the record class of each method of TABLEAUS
METHOD_RECORDS = {"rk4": RK4Method, "dop853": DOP853Method}


def method_record(name: str):
    """The record that selects method ``name`` in :func:`integrate`."""
    return METHOD_RECORDS[name]()


def tableau_of(method):  # pragma: no cover - compiled only
    """``(cols, vals, nnz, c, P, stages, fsal)`` of the method record (compiled code only):
    the rows of ``A`` and, as row ``S``, ``b``, each as its non-zero coefficients ``vals[row,
    :nnz[row]]`` in the stage columns ``cols[row, :nnz[row]]``."""
    raise NotImplementedError("tableau_of runs inside compiled code")


@overload(tableau_of, inline="always")
def _tableau_of(method):  # pragma: no cover - compiled only
    kind = getattr(method, "instance_class", None)
    names = [name for name, record in METHOD_RECORDS.items() if kind is record]
    if not names:
        return None
    t = TABLEAUS[names[0]]
    cols, vals, nnz = sparse_rows(np.vstack([t.A, t.b[None, :]]))
    c, P, stages, fsal = t.c, t.P, t.stages, t.fsal

    def constants(method):
        return cols, vals, nnz, c, P, stages, fsal
    return constants


@numba.njit(cache=True, nogil=True, inline="always")
def fault_effect(tm, t, faults, u_op, position, lam, f):  # pragma: no cover
    """lambda (m) and f (m) of eq. (5) at time ``t``; windows are decided at the step
    midpoint ``tm``."""
    for i in range(lam.shape[0]):
        lam[i] = 1.0
        f[i] = 0.0
    for k in range(faults.kind.shape[0]):
        if tm < faults.start[k] or tm >= faults.end[k]:
            continue
        i = faults.actuator[k]
        kind = faults.kind[k]
        p1, p2 = faults.p1[k], faults.p2[k]
        if kind == KIND_STUCK:  # eq. (6)
            lam[i] = 0.0
            f[i] = p1 - (u_op[i] if p2 > 0.5 else 0.0)
        elif kind == KIND_PLOE:  # eq. (7)
            lam[i] *= p1
        elif kind == KIND_BIAS:
            f[i] += p1
        elif kind == KIND_DRIFT:
            f[i] += p1 * (t - faults.start[k])
        elif kind == KIND_HARDOVER:
            lam[i] = 0.0
            f[i] = p1 * position - u_op[i]
        elif kind == KIND_OSCILLATORY:
            f[i] += p1 * np.sin(2.0 * np.pi * p2 * (t - faults.start[k]))


@numba.njit(cache=True, nogil=True, inline="always")
def reference_state(t, reference, xref):  # pragma: no cover
    """The manoeuvre's commanded state deviation ``x_ref(t)``."""
    for j in range(xref.shape[0]):
        xref[j] = 0.0
    for k in range(reference.kind.shape[0]):
        dt = t - reference.start[k]
        if dt < 0.0:
            continue
        j = reference.state[k]
        a, width = reference.amplitude[k], reference.parameter[k]
        if reference.kind[k] == DOUBLET:
            if dt < width:
                xref[j] += a
            elif dt < 2.0 * width:
                xref[j] -= a
        else:
            xref[j] += a * np.sin(2.0 * np.pi * width * dt)


@numba.njit(cache=True, nogil=True, inline="always")
def observers_rhs(s, offset, uc, y, bank, ws, ds, signals, derivative, record
                  ):  # pragma: no cover
    """Derivatives of every observer's state (eqs. (10)-(11) in observer form) from
    ``s[offset:]``, given the command ``uc`` and measurement ``y``; writes nu, e_y and, with
    ``record``, xhat into ``signals``. With ``derivative`` false only the signals."""
    ey, w, nu = ws.ey, ws.w, ws.nu
    F, Hz, Hy = bank.F, bank.Hz, bank.Hy
    Ez, Ey, P2, orho, osigma, onz = bank.Ez, bank.Ey, bank.P2, bank.rho, bank.sigma, bank.nz
    rec_ey, rec_xhat, rec_nu = signals.ey, signals.xhat, signals.nu
    n = rec_xhat.shape[1]
    m = uc.shape[0]
    p = y.shape[0]
    for o in range(onz.shape[0]):
        nz = onz[o]
        z = s[offset:offset + nz]
        for r in range(p):  # e_y = y - C xhat = (I - C Hy) y - C Hz z, by non-zero entries
            if bank.direct[o]:  # Ey = I, Ez a selection of z: e_y = y - z[selected]
                acc = y[r] - z[bank.selected[o, r]]
            else:
                acc = 0.0
                for i in range(Ey.nnz[o, r]):
                    acc += Ey.vals[o, r, i] * y[Ey.cols[o, r, i]]
                for i in range(Ez.nnz[o, r]):
                    acc -= Ez.vals[o, r, i] * z[Ez.cols[o, r, i]]
            ey[r] = acc
            rec_ey[o, r] = acc
        if record:
            for j in range(n):  # xhat = Hz z + Hy y, by non-zero entries
                acc = 0.0
                for i in range(Hz.nnz[o, j]):
                    acc += Hz.vals[o, j, i] * z[Hz.cols[o, j, i]]
                for i in range(Hy.nnz[o, j]):
                    acc += Hy.vals[o, j, i] * y[Hy.cols[o, j, i]]
                rec_xhat[o, j] = acc
        norm = 0.0
        for r in range(p):
            acc = 0.0
            for q in range(p):
                acc += P2[o, r, q] * ey[q]
            w[r] = acc
            norm += acc * acc
        norm = np.sqrt(norm)
        for r in range(p):  # eq. (11), boundary layer sigma
            nu[r] = orho[o] * w[r] / (norm + osigma[o]) if orho[o] > 0.0 else 0.0
            rec_nu[o, r] = nu[r]
        if not derivative:
            offset += nz
            continue
        if bank.nonlinear[o]:
            _observer_nonlinearity(bank, o, ws)
        v = ws.v  # [z; u_c; y; nu], the columns of bank.rates
        width = F.shape[2]
        for qq in range(nz):
            v[qq] = z[qq]
        for qq in range(nz, width):  # an observer smaller than the bank's largest
            v[qq] = 0.0
        for i in range(m):
            v[width + i] = uc[i]
        for r in range(p):
            v[width + m + r] = y[r]
            v[width + m + p + r] = nu[r]
        _row_products(bank.rates[o], v, width + m + 2 * p, nz, ds, offset)  # eq. (10)
        if bank.nonlinear[o]:  # the plant's known nonlinearity
            for q in range(nz):
                acc = ds[offset + q]
                for i in range(bank.Bw.shape[2]):
                    acc += bank.Bw[o, q, i] * ws.psio[i]
                ds[offset + q] = acc
        offset += nz


@numba.njit(cache=True, nogil=True, inline="always")
def _row_products(M, v, cols, rows, out, offset):  # pragma: no cover
    """``out[offset + q] = sum_i M[q, i] v[i]`` for ``q < rows``, ``i < cols``, each sum in
    column order, three rows at a time: three independent chains of additions in flight
    instead of one (a row's own sum is a chain of dependent additions that the processor
    cannot overlap with itself)."""
    q = 0
    while q + 3 <= rows:
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for i in range(cols):
            vi = v[i]
            a0 += M[q, i] * vi
            a1 += M[q + 1, i] * vi
            a2 += M[q + 2, i] * vi
        out[offset + q] = a0
        out[offset + q + 1] = a1
        out[offset + q + 2] = a2
        q += 3
    while q < rows:
        a0 = 0.0
        for i in range(cols):
            a0 += M[q, i] * v[i]
        out[offset + q] = a0
        q += 1


@numba.njit(cache=True, nogil=True, inline="always")
def _frame_rows(bank, frames, o, q, rows, z, offset, y, znew):  # pragma: no cover
    """Rows ``q`` to ``q + rows - 1`` (``rows <= 3``) of observer ``o``'s frame update
    ``Phi z + Gu u_{j-1} + Gy0 y_{j-1} + Gy1 y_j + Gn nu_{j-1}`` into ``znew``, each row's
    terms in that order, the rows' chains of additions side by side."""
    F, Bu, Ky, Ky1, Gn = bank.F, bank.Bu, bank.Ky, frames.Ky1, bank.Gn
    u_prev, y_prev, nu = frames.u_prev, frames.y_prev, frames.nu
    q1 = q + 1 if rows > 1 else q
    q2 = q + 2 if rows > 2 else q
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for qq in range(bank.nz[o]):
        zq = z[offset + qq]
        a0 += F[o, q, qq] * zq
        a1 += F[o, q1, qq] * zq
        a2 += F[o, q2, qq] * zq
    for i in range(u_prev.shape[0]):
        ui = u_prev[i]
        a0 += Bu[o, q, i] * ui
        a1 += Bu[o, q1, i] * ui
        a2 += Bu[o, q2, i] * ui
    for r in range(y.shape[0]):
        a0 += Ky[o, q, r] * y_prev[r] + Ky1[o, q, r] * y[r] + Gn[o, q, r] * nu[o, r]
        a1 += Ky[o, q1, r] * y_prev[r] + Ky1[o, q1, r] * y[r] + Gn[o, q1, r] * nu[o, r]
        a2 += Ky[o, q2, r] * y_prev[r] + Ky1[o, q2, r] * y[r] + Gn[o, q2, r] * nu[o, r]
    znew[offset + q] = a0
    if rows > 1:
        znew[offset + q1] = a1
    if rows > 2:
        znew[offset + q2] = a2


@numba.njit(cache=True, nogil=True, inline="always")
def takes_known_rates(bank):  # pragma: no cover
    """Whether an observer of the bank takes the plant's known nonlinearity."""
    for o in range(bank.nonlinear.shape[0]):
        if bank.nonlinear[o]:
            return True
    return False


@numba.njit(cache=True, nogil=True)
def measured_nonlinearity(bank, t, x_op, u_op, y, u, ws):  # pragma: no cover
    """The nominal plant's rates that the observers of the bank take
    (:mod:`smofdi.observers.form`): at ``x_m = x_op + C^+ y``, ``ws.psi = f(x_m, u_op) -
    f(x_op, u_op)`` and, for each surface ``i`` an observer takes through the plant,
    ``ws.psiu[i] = f(x_m, u_op + u_i e_i) - f(x_m, u_op)``. A call, not inlined: the
    plant's code inlined once more into the stepping loop trips numba's pedantic scope
    check."""
    Cp, xr, ur, psi = bank.Cp, ws.xr, ws.ur, ws.psi
    n, m = x_op.shape[0], u_op.shape[0]
    for j in range(n):
        acc = x_op[j]
        for r in range(y.shape[0]):
            acc += Cp[j, r] * y[r]
        xr[j] = acc
    for i in range(m):
        ur[i] = u_op[i]
    for k in range(-1, m):  # k = -1: at u_op; then each surface taken through the plant
        if k >= 0:
            if not bank.surfaces[k]:
                continue
            ur[k] = u_op[k] + u[k]
        row = psi if k < 0 else ws.psiu[k]
        plant_derivative(bank.plant, ws.nominal, t, xr, ur, row)  # one inlined call site
        if k >= 0:
            ur[k] = u_op[k]
            for j in range(n):
                row[j] -= psi[j]
    for j in range(n):
        psi[j] -= bank.f0[j]


@numba.njit(cache=True, nogil=True, inline="always")
def _observer_nonlinearity(bank, o, ws):  # pragma: no cover
    """``ws.psio``: the rates observer ``o`` takes from the plant, ``psi + sum_i psiu[i]``
    over the surfaces it takes through the plant."""
    psio = ws.psio
    for j in range(psio.shape[0]):
        acc = ws.psi[j]
        for i in range(bank.plant_inputs.shape[1]):
            if bank.plant_inputs[o, i] > 0.0:
                acc += ws.psiu[i, j]
        psio[j] = acc


@numba.njit(cache=True, nogil=True, inline="always")
def _clip(value, limit):  # pragma: no cover
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


def reconfigured(ftc, t, xt, xref, exo, u0, last, has_last, out
                 ):  # pragma: no cover - compiled only
    """The command at ``t`` after a reconfiguration ``ftc`` (compiled code only)."""
    raise NotImplementedError("reconfigured runs inside compiled code")


@overload(reconfigured)
def _reconfigured(ftc, t, xt, xref, exo, u0, last, has_last, out
                  ):  # pragma: no cover - compiled only
    """For a :class:`~smofdi.simulation.records.ReconfigurationRecord`, from ``ftc.engage`` on:
    the moments ``v = Bv diag(demand) u_K`` of the reconfiguration's gain, ``u_K = -K (x~ -
    x_ref) + u_ext``, allocated over the surfaces by
    :func:`~smofdi.simulation.allocation.box_qp` (within the position limits and, with
    ``has_last``, within ``rate_step`` of the ``last`` command), blended from the nominal
    command ``u0`` over the transition; ``out`` may be ``u0``. ``None``: ``out = u0``
    (compiled away)."""
    if ftc is None or isinstance(ftc, types.NoneType):
        def nominal(ftc, t, xt, xref, exo, u0, last, has_last, out):
            for i in range(u0.shape[0]):
                out[i] = u0[i]
        return nominal

    def allocated(ftc, t, xt, xref, exo, u0, last, has_last, out):
        m = u0.shape[0]
        if t < ftc.engage:
            for i in range(m):
                out[i] = u0[i]
            return
        Bv, lam, trim, v, g, eps = ftc.Bv, ftc.lam, ftc.trim, ftc.v, ftc.g, ftc.regularisation
        lower, upper, lo, hi, uK, K = ftc.lower, ftc.upper, ftc.lower_k, ftc.upper_k, \
            ftc.ucmd, ftc.K
        for i in range(m):  # u_K = -K (x~ - x_ref) + u_ext
            acc = exo[i] if exo.shape[0] > 0 else 0.0
            for j in range(xt.shape[0]):
                acc -= K[i, j] * (xt[j] - xref[j])
            uK[i] = acc
        for r in range(Bv.shape[0]):  # -(Bv Lambda u_trim + v), v = Bv diag(demand) u_K
            acc = 0.0
            for i in range(m):
                acc -= Bv[r, i] * (lam[i] * trim[i] + ftc.demand[i] * uK[i])
            v[r] = acc
        for i in range(m):  # g = -Lambda Bv' (Bv Lambda u_trim + v) - eps (u_trim + u_K)
            acc = 0.0
            for r in range(Bv.shape[0]):
                acc += Bv[r, i] * v[r]
            g[i] = lam[i] * acc - eps * (uK[i] + trim[i])
            lo[i], hi[i] = lower[i], upper[i]
            if has_last and lower[i] != upper[i] and ftc.rate_step < np.inf:
                a = max(lower[i], last[i] - ftc.rate_step)
                b = min(upper[i], last[i] + ftc.rate_step)
                if a > b:  # the last command outside the box: towards it at the rate
                    a = b = min(max(min(max(last[i], lower[i]), upper[i]),
                                    last[i] - ftc.rate_step), last[i] + ftc.rate_step)
                lo[i], hi[i] = a, b
        box_qp(ftc.H, g, lo, hi, ftc.u, ftc.work, ftc.best, ftc.state, ftc.index)
        beta = 1.0 if ftc.transition <= 0.0 else min((t - ftc.engage) / ftc.transition, 1.0)
        for i in range(m):  # bumpless: from u0 to the allocation over the transition
            out[i] = (1.0 - beta) * u0[i] + beta * ftc.u[i]
    return allocated


@numba.njit(cache=True, nogil=True, inline="always")
def closed_loop_rhs(t, tm, s, noise, exo, plant, loop, scenario, actuators, bank, frames, ws,
                    ds, signals, mode, given=False):  # pragma: no cover
    """The closed-loop derivative ``ds`` and the signals of one sample.

    ``mode``: ``DERIVATIVE`` (a Runge-Kutta stage: signals only as far as the derivative
    needs them), ``BOTH``, or ``SIGNALS`` (a recorded sample: no derivative). With ``given``
    the plant follows a path integrated apart: its derivative is the caller's, not computed
    (``ds`` of the plant's states is left as it is). ``exo`` holds
    the exogenous inputs ``[u, g, eta]`` at ``t`` (empty: none); ``bank`` is ``None`` for a
    loop without observers, which compiles a specialisation without their code. With
    ``frames`` (a :class:`~smofdi.simulation.records.FrameRecord`, the sampled-data loop) the
    command is the one held over the frame, ``frames.hold``.
    """
    x_op, u_op, K, C, D = loop.x_op, loop.u_op, loop.K, loop.C, loop.D
    xt, xref, uc, lam, f, u_abs = ws.xt, ws.xref, ws.uc, ws.lam, ws.f, ws.u_abs
    n = x_op.shape[0]
    m = u_op.shape[0]
    h = D.shape[1]
    has_exo = exo.shape[0] > 0
    tau = actuators.time_constant
    has_actuator = tau > 0.0
    for j in range(n):
        xt[j] = s[j] - x_op[j]
    # the reference and a reconfiguration switch only between steps: evaluate them just
    # inside the current step
    if frames is None:
        inside = tm + (t - tm) * (1.0 - 1e-9)
        reference_state(inside, scenario.reference, xref)
        for i in range(m):  # u_c = -K (x~ - x_ref) + u_ext
            acc = exo[i] if has_exo else 0.0
            for j in range(n):
                acc -= K[i, j] * (xt[j] - xref[j])
            uc[i] = acc
        reconfigured(loop.ftc, inside, xt, xref, exo, uc, uc, False, uc)  # after a fault
    else:  # zero-order hold of the flight computer's command
        for i in range(m):
            uc[i] = frames.hold[i]
    fault_effect(tm, t, scenario.faults, u_op, actuators.position, lam, f)
    limit = actuators.saturation
    for i in range(m):
        if has_actuator:
            a = s[n + i]
            rate = (uc[i] - a) / tau
            if rate > actuators.rate:
                rate = actuators.rate
            elif rate < -actuators.rate:
                rate = -actuators.rate
            ds[n + i] = rate
            position = a
        else:
            position = uc[i]
        value = u_op[i] + lam[i] * position + f[i]  # eq. (5)
        if has_exo:
            value += exo[m + i]  # additive fault g of eq. (9)
        u_abs[i] = _clip(value, limit)
        signals.u[i] = u_abs[i] - u_op[i]
        # what a healthy surface does: the command after the actuator's limits (the
        # observers' input, so that a healthy saturated surface is not a fault)
        uc[i] = _clip(u_op[i] + position, limit) - u_op[i]
        signals.uc[i] = uc[i]
    derivative = mode != SIGNALS
    if derivative and not given:
        plant_derivative(plant, ws.plant, t, s[:n], u_abs, ws.xdot)  # eq. (1)
        unc = scenario.uncertainty
        eta = ws.eta
        for k in range(h):  # uncertainty eta of eq. (4)
            eta[k] = unc.amplitude[k] * np.sin(unc.frequency[k] * t + unc.phase[k])
            if has_exo:
                eta[k] += exo[2 * m + k]
        for j in range(n):
            acc = ws.xdot[j]
            for k in range(h):
                acc += D[j, k] * eta[k]
            ds[j] = acc
    if bank is not None or mode != DERIVATIVE:
        y = ws.y
        for r in range(C.shape[0]):  # y = C x~ + noise
            acc = noise[r]
            for j in range(n):
                acc += C[r, j] * xt[j]
            y[r] = acc
            signals.y[r] = acc
    if bank is not None:
        if derivative and takes_known_rates(bank):
            measured_nonlinearity(bank, t, x_op, u_op, ws.y, uc, ws)
        observers_rhs(s, n + (m if has_actuator else 0), uc, ws.y, bank, ws, ds, signals,
                      derivative, mode != DERIVATIVE)


@numba.njit(cache=True, nogil=True, inline="always")
def _shift_states(sc, bank, loop, frames, delta):  # pragma: no cover
    """Re-express the observers' states, the last measurements and the last command about an
    operating point moved by ``delta = (dx, du)``."""
    n, m, p = loop.x_op.shape[0], loop.u_op.shape[0], loop.C.shape[0]
    C = loop.C
    offset = 0
    for o in range(bank.nz.shape[0]):
        for r in range(bank.nz[o]):
            acc = 0.0
            for i in range(n):
                acc += sc.shift[o, r, i] * delta[i]
            frames.z[offset + r] -= acc
        offset += bank.nz[o]
    for r in range(p):
        acc = 0.0
        for i in range(n):
            acc += C[r, i] * delta[i]
        frames.y_prev[r] -= acc
        for slot in range(frames.ring.shape[0]):
            frames.ring[slot, r] -= acc
    for i in range(m):
        frames.u_prev[i] -= delta[n + i]


@numba.njit(cache=True, nogil=True, inline="always")
def _blend1(target, w, stack, v, first):  # pragma: no cover
    """``target (=|+=) w stack[v]`` (``=`` on the ``first`` corner); element loops."""
    for a in range(target.shape[0]):
        target[a] = w * stack[v, a] + (0.0 if first else target[a])


@numba.njit(cache=True, nogil=True, inline="always")
def _blend2(target, w, stack, v, first):  # pragma: no cover
    for a in range(target.shape[0]):
        for b in range(target.shape[1]):
            target[a, b] = w * stack[v, a, b] + (0.0 if first else target[a, b])


@numba.njit(cache=True, nogil=True, inline="always")
def _blend3(target, w, stack, v, first):  # pragma: no cover
    for a in range(target.shape[0]):
        for b in range(target.shape[1]):
            for c in range(target.shape[2]):
                target[a, b, c] = w * stack[v, a, b, c] + (0.0 if first else target[a, b, c])


def apply_schedule(schedule, j, loop, frames):  # pragma: no cover - compiled only
    """Blend the scheduled flight computer's frame ``j`` (compiled code only)."""
    raise NotImplementedError("apply_schedule runs inside compiled code")


@overload(apply_schedule)
def _apply_schedule(schedule, j, loop, frames):  # pragma: no cover - compiled only
    """For a :class:`~smofdi.simulation.records.ScheduleRecord`: the operating point of
    frame ``j`` (the trim table's), and the gain and discrete-time observers as the
    weighted sum over its vertices when its weights differ from the last frame's, written
    into the run's own loop and bank records. The observers work in deviations
    from the operating point, so when it moves by ``(dx, du)`` their states, the last
    measurements and the last command are re-expressed about the new one (``z -= Hz^+ dx``,
    ``y -= C dx``, ``u -= du``) before the update. ``None``: nothing (compiled away)."""
    if schedule is None or isinstance(schedule, types.NoneType):
        def nothing(schedule, j, loop, frames):
            return None
        return nothing

    def blend(schedule, j, loop, frames):
        sc, bank = schedule, frames.bank
        vertex, weight, delta = sc.vertex, sc.weight, sc.delta
        x_op, u_op, K = loop.x_op, loop.u_op, loop.K
        n, m = x_op.shape[0], u_op.shape[0]
        for i in range(n):  # the trim table's operating point at this frame
            delta[i] = sc.x_op[j, i] - x_op[i]
            x_op[i] = sc.x_op[j, i]
        for i in range(m):
            delta[n + i] = sc.u_op[j, i] - u_op[i]
            u_op[i] = sc.u_op[j, i]
        if j > 0:  # about the new operating point
            _shift_states(sc, bank, loop, frames, delta)
        corners = vertex.shape[1]
        same = j > 0
        for q in range(corners):
            if same and (vertex[j, q] != vertex[j - 1, q] or weight[j, q] != weight[j - 1, q]):
                same = False
        if same:  # the blend of the last frame
            return None
        for q in range(corners):  # corner by corner: contiguous passes over each matrix
            w, v, first = weight[j, q], vertex[j, q], q == 0
            _blend2(K, w, sc.K, v, first)
            _blend3(bank.F, w, sc.F, v, first)
            _blend3(bank.Bu, w, sc.Bu, v, first)
            _blend3(bank.Ky, w, sc.Ky, v, first)
            _blend3(bank.Gn, w, sc.Gn, v, first)
            _blend3(frames.Ky1, w, sc.Ky1, v, first)
            _blend3(bank.P2, w, sc.P2, v, first)
            _blend1(bank.rho, w, sc.rho, v, first)
            _blend1(bank.sigma, w, sc.sigma, v, first)
        return None
    return blend


@numba.njit(cache=True, nogil=True, inline="always")
def frame_update(j, t, s, exo, loop, scenario, actuators, frames, ws, signals):  # pragma: no cover
    """Frame ``j`` of the flight computer at time ``t`` (plant state ``s``): sample the
    sensors (bias, noise, quantisation, delay), advance every discrete-time observer to this
    frame, evaluate their output errors and injections (eq. (11)), and compute the command
    held over the next frame, ``u_c = -K (x~ - x_ref) + u_ext``; the observers see it after
    the surfaces' position limit (what a healthy surface does over the frame).

    The observers' update is the exact discretisation of ``z' = F z + Bu u_c + Ky y + Gn nu``
    over the frame with ``u_c`` and ``nu`` held and ``y`` linear between the two frames'
    samples (first-order hold): ``z_j = Phi z_{j-1} + Gu u_{j-1} + Gy0 y_{j-1} + Gy1 y_j +
    Gn nu_{j-1}`` (see :func:`smofdi.observers.discrete.discretise`).
    """
    apply_schedule(frames.schedule, j, loop, frames)  # a scheduled flight computer
    x_op, u_op, K, C = loop.x_op, loop.u_op, loop.K, loop.C
    n, m, p = x_op.shape[0], u_op.shape[0], C.shape[0]
    xt, xref, y = ws.xt, ws.xref, frames.y
    for i in range(n):
        xt[i] = s[i] - x_op[i]
    slots = frames.ring.shape[0]  # delay + 1
    slot = j % slots
    for r in range(p):  # y = q(C x~ + b + v_j)
        acc = frames.errors[j, r]
        for i in range(n):
            acc += C[r, i] * xt[i]
        step = frames.quantization[r]
        if step > 0.0:
            acc = step * np.floor(acc / step + 0.5)
        frames.ring[slot, r] = acc
    source = (j - (slots - 1)) % slots if j >= slots - 1 else 0  # y_{j-d}; y_0 before frame d
    for r in range(p):
        y[r] = frames.ring[source, r]
    bank = frames.bank
    if j == 0:  # the observers start from the first measurement: z(0) = z + Z0 y_0
        z, Z0 = frames.z, frames.Z0
        for i in range(Z0.shape[0]):
            acc = z[i]
            for r in range(p):
                acc += Z0[i, r] * y[r]
            z[i] = acc
    else:
        z, znew = frames.z, frames.znew
        # psi of the last frame's measurement and command, held over the frame (Gw in
        # bank.Bw)
        if takes_known_rates(bank):
            measured_nonlinearity(bank, t, x_op, u_op, frames.y_prev, frames.u_prev, ws)
        offset = 0
        for o in range(bank.nz.shape[0]):
            nz = bank.nz[o]
            if bank.nonlinear[o]:
                _observer_nonlinearity(bank, o, ws)
            q = 0
            while q < nz:  # three rows at a time (see _row_products), the last one or two
                rows = min(3, nz - q)
                _frame_rows(bank, frames, o, q, rows, z, offset, y, znew)
                q += rows
            if bank.nonlinear[o]:
                for q in range(nz):
                    acc = znew[offset + q]
                    for i in range(bank.Bw.shape[2]):
                        acc += bank.Bw[o, q, i] * ws.psio[i]
                    znew[offset + q] = acc
            offset += nz
        for i in range(offset):
            z[i] = znew[i]
    observers_rhs(frames.z, 0, frames.u_prev, y, bank, ws, frames.znew, signals, False, True)
    for o in range(bank.nz.shape[0]):
        for r in range(p):
            frames.nu[o, r] = signals.nu[o, r]
    reference_state(t, scenario.reference, xref)
    has_exo = exo.shape[0] > 0
    limit = actuators.saturation
    uc = ws.uc
    for i in range(m):
        acc = exo[i] if has_exo else 0.0
        for k in range(n):
            acc -= K[i, k] * (xt[k] - xref[k])
        uc[i] = acc
    reconfigured(loop.ftc, t, xt, xref, exo, uc, frames.hold, j > 0, uc)  # after a fault
    for i in range(m):
        frames.hold[i] = uc[i]
        frames.u_prev[i] = _clip(u_op[i] + uc[i], limit) - u_op[i]  # the observers' input
    for r in range(p):
        frames.y_prev[r] = y[r]


@numba.njit(cache=True, nogil=True, inline="always")
def _record(i, t, state, n, signals, out):  # pragma: no cover
    out.t[i] = t  # element loops: a slice assignment would need numba's runtime
    for j in range(n):
        out.x[i, j] = state[j]
    for j in range(signals.uc.shape[0]):
        out.uc[i, j] = signals.uc[j]
        out.u[i, j] = signals.u[j]
    for j in range(signals.y.shape[0]):
        out.y[i, j] = signals.y[j]
    for o in range(signals.xhat.shape[0]):
        for j in range(signals.xhat.shape[1]):
            out.xhat[i, o, j] = signals.xhat[o, j]
        for j in range(signals.nu.shape[1]):
            out.nu[i, o, j] = signals.nu[o, j]
            out.ey[i, o, j] = signals.ey[o, j]


@numba.njit(cache=True, nogil=True, inline="always")
def diverged(s, x_op, bound):  # pragma: no cover
    """The divergence rule: a non-finite integrated state, or a deviation of the plant from
    its operating point beyond ``bound``."""
    for j in range(s.shape[0]):
        if not np.isfinite(s[j]):
            return True
    for j in range(x_op.shape[0]):
        if abs(s[j] - x_op[j]) > bound[j]:
            return True
    return False


@numba.njit(cache=True, nogil=True, inline="always")
def _step_samples(t_out, first, t, h, last):  # pragma: no cover
    """The samples of a step ``[t, t + h)`` (and ``t + h`` itself on the last step) from
    index ``first``: ``(stop, at_start, inside)`` with ``inside`` true when a sample lies
    strictly inside the step (it needs the dense output)."""
    end = t + h
    stop = first
    while stop < t_out.shape[0] and (t_out[stop] < end - 1e-9 * h
                                     or (last and t_out[stop] <= end + 1e-9 * h)):
        stop += 1
    at_start = stop > first and t_out[first] <= t + 1e-9 * h
    inside = False
    for i in range(first, stop):
        if t + 1e-9 * h < t_out[i] < end - 1e-9 * h:
            inside = True
    return stop, at_start, inside


@numba.njit(cache=True, nogil=True, inline="always")
def _combine(base, h, cols, vals, nnz, row, K, out):  # pragma: no cover
    """``out = base + h sum_q W[row, q] k_q`` over the non-zero coefficients of a tableau
    row (a stage's state, or the new state for the row of ``b``): one contiguous (vectorised)
    pass over the state per coefficient."""
    for j in range(out.shape[0]):
        out[j] = base[j]
    for i in range(nnz[row]):
        a = h * vals[row, i]
        q = cols[row, i]
        for j in range(out.shape[0]):
            out[j] += a * K[q, j]


@numba.njit(cache=True, nogil=True, inline="always")
def _dense_coefficients(h, P, count, K, Q):  # pragma: no cover
    """``Q_d = h sum_q P_qd k_q``: the dense output is ``y + sum_d Q_d theta^(d+1)``."""
    for d in range(P.shape[1]):
        for j in range(Q.shape[1]):
            Q[d, j] = 0.0
        for q in range(count):
            w = h * P[q, d]
            if w != 0.0:
                for j in range(Q.shape[1]):
                    Q[d, j] += w * K[q, j]


@numba.njit(cache=True, nogil=True, inline="always")
def _dense_state(s, Q, degree, theta, out):  # pragma: no cover
    """The dense output at ``theta``, by Horner's rule."""
    for j in range(s.shape[0]):
        acc = 0.0
        for d in range(degree - 1, -1, -1):
            acc = (acc + Q[d, j]) * theta
        out[j] = s[j] + acc


@numba.njit(cache=True, nogil=True, _nrt=False)
def integrate(plant, loop, scenario, actuators, bank, frames, path, grid, method, buffers, out
              ):  # pragma: no cover
    """Integrate one run on ``grid.t`` with the tableau that the record ``method`` selects
    (:func:`method_record`); record at ``grid.t_out``.

    A sample at a step start is recorded with that step's first stage (one evaluation for
    both); a sample inside a step is the tableau's dense output there, with the signals
    computed at that time; a sample at the end of the last step is its final state. A step
    whose new state is non-finite or whose deviation exceeds ``loop.bound`` ends the run with
    ``STATUS_DIVERGED``, keeping the samples at its start. The first stage reuses the
    previous step's last (first same as last) where nothing changes between them: no
    breakpoint and no observers (the noise is held per step). Returns
    ``(status, recorded, t_end)``.

    With ``frames`` (:class:`~smofdi.simulation.records.FrameRecord`; ``bank`` is then
    ``None``) the loop is sampled data: at every grid point that is a frame time,
    :func:`frame_update` runs the flight computer (sensors, discrete-time observers, the
    command held until the next frame), and the recorded samples are the frames that
    ``frames.record`` marks, with the flight computer's signals; between frames the plant
    alone is integrated.

    With ``path`` (:class:`~smofdi.simulation.records.PathRecord`) the plant and its
    observers are integrated one after the other, on grids of their own (the observers do not
    act on the plant). Without ``bank`` the plant is integrated and ``path`` keeps its dense
    output on every step. With ``bank`` the observers are integrated along that path: the
    plant's derivative at each stage is the path's at the stage time (no evaluation of the
    plant), its stage state the tableau's combination of them, as if it were integrated with
    the observers by the same steps (the observers' stiff output error then sees the plant's
    stage states and its own alike, which keeps the method's order; the path's exact states
    at the stages would lose it), and every step ends on the path's state.
    """
    cols, vals, nnz, c, P, stages, fsal = tableau_of(method)
    n_rows = c.shape[0]  # the stages of the dense output included; row n_rows of cols is b
    K, Q = buffers.K, buffers.Q
    s, y1, tmp, ds = buffers.s, buffers.y1, buffers.tmp, buffers.ds
    ws = buffers.workspace
    ex = scenario.exogenous
    has_exo = ex.stage.shape[0] > 0
    n = loop.x_op.shape[0]
    t_grid, t_out = grid.t, grid.t_out
    has_noise = grid.noise.shape[0] > 0
    for j in range(s.shape[0]):
        s[j] = grid.s0[j]
    steps = t_grid.shape[0] - 1
    degree = P.shape[1]
    recorded = 0
    status = STATUS_COMPLETED
    t_end = t_grid[steps]
    reuse = False
    writes = reads = False  # the plant's path kept, or followed
    width = 0  # its integrated states
    along = 0  # the path's step at the current time
    if path is not None:
        writes = bank is None
        reads = not writes
        width = path.x.shape[0]
    for k in range(steps):
        t = t_grid[k]
        h = t_grid[k + 1] - t
        end = t + h
        tm = t + 0.5 * h
        noise_k = grid.noise[k] if has_noise else ws.zero_noise
        last = k == steps - 1
        if frames is not None:
            recorded = _frame(frames.at[k], t, s, n, plant, loop, scenario, actuators, frames,
                              ws, buffers, out, recorded)
            first = recorded
            stop, at_start, inside = first, False, False  # frames record, not the steps
        else:
            first = recorded
            stop, at_start, inside = _step_samples(t_out, first, t, h, last)
        dense = (inside or writes) and degree > 0
        # stages: the step's own, the first-same-as-last one where the next step reuses it,
        # the dense output's where a sample needs it
        reuse_next = fsal and bank is None and not last and not grid.restart[k + 1]
        count = n_rows if dense else stages + (1 if reuse_next else 0)
        start_stage = 1 if reuse and not grid.restart[k] else 0
        # One pass evaluates the closed loop first at the stages (count - start_stage of
        # them), then at the samples of the step not recorded with the first stage: a single
        # call site of the inlined right-hand side keeps the compiled loop small.
        skip = 1 if at_start and start_stage == 0 else 0  # recorded with the first stage
        bad = False
        evaluations = count - start_stage + max(stop - first - skip, 0)
        for e in range(evaluations + 1):
            i = start_stage + e
            if i == count:  # the stages are done: the new state, divergence, dense output
                _combine(s, h, cols, vals, nnz, n_rows, K, y1)  # y1 = y + h sum_q b_q k_q
                if reads:  # the step ends on the path
                    along = _path_state(path, along, end, tm)
                    for j in range(width):
                        y1[j] = path.x[j]
                bad = diverged(y1, loop.x_op, loop.bound)
                if bad:  # keep only the sample at the start of the failed step
                    stop = first + (1 if at_start else 0)
                    evaluations = count - start_stage + max(stop - first - skip, 0)
                elif dense:
                    _dense_coefficients(h, P, count, K, Q)
            if e == evaluations:
                break
            if i < count:  # a stage: its state y + h sum_q A_iq k_q
                _combine(s, h, cols, vals, nnz, i, K, tmp)
                keep = i == 0 and at_start
                sample = first
                t_eval, tm_eval = t + c[i] * h, tm
                exo = ex.stage[k, i] if has_exo else ws.no_input
                target = K[i]
                mode = BOTH if keep else DERIVATIVE
            else:  # a sample
                sample = first + skip + (i - count)
                keep = True
                t_eval, tm_eval = t_out[sample], tm
                if sample == first and at_start:
                    for j in range(s.shape[0]):
                        tmp[j] = s[j]
                elif t_out[sample] >= end - 1e-9 * h:  # the end of the last step
                    for j in range(s.shape[0]):
                        tmp[j] = y1[j]
                    tm_eval = end + 1e-12
                else:
                    _dense_state(s, Q, degree, (t_out[sample] - t) / h, tmp)
                exo = ex.sample[sample] if has_exo else ws.no_input
                target = ds
                mode = SIGNALS
            closed_loop_rhs(t_eval, tm_eval, tmp, noise_k, exo, plant, loop, scenario,
                            actuators, bank, frames, ws, target,
                            buffers.signals if keep else buffers.scratch, mode, reads)
            if reads and i < count:  # the plant's derivative: the path's
                along = _path_state(path, along, t_eval, tm)
                for j in range(width):
                    target[j] = path.xdot[j]
            if keep:
                _record(sample, t_out[sample], s if mode == BOTH else tmp, n,
                        buffers.signals, out)
        recorded = stop
        if bad:
            status = STATUS_DIVERGED
            t_end = end
            break
        if writes:  # the step's dense output, for the observers
            for j in range(s.shape[0]):
                path.s[k, j] = s[j]
                for d in range(degree):
                    path.Q[k, d, j] = Q[d, j]
        for j in range(s.shape[0]):
            s[j] = y1[j]
        if reuse_next:
            for j in range(s.shape[0]):
                K[0, j] = K[stages, j]
        reuse = reuse_next
    if frames is not None and status == STATUS_COMPLETED:
        recorded = _frame(frames.at[steps], t_end, s, n, plant, loop, scenario, actuators,
                          frames, ws, buffers, out, recorded)
    return status, recorded, t_end


@numba.njit(cache=True, nogil=True, inline="always")
def _path_state(path, along, t, tm):  # pragma: no cover
    """``path.x, path.xdot``: the path's state and derivative at ``t``, a stage time of the
    step whose midpoint is ``tm``, from the dense output of the path's step that holds ``t``
    (from ``along`` on); a ``t`` on a step's start that ends the observers' step takes the
    step before it (the left side of a breakpoint, where the derivative jumps). Evaluated
    once per time and step (a step's end is the next one's start; RK4's two middle stages
    share a time). Returns the index of the step that holds ``t``."""
    T = path.t
    last = T.shape[0] - 2
    while along < last and T[along + 1] <= t:
        along += 1
    q = along
    if q > 0 and t - T[q] <= 1e-9 * (T[q + 1] - T[q]) and tm < T[q]:
        q -= 1
    if t == path.at[0] and q == path.at[1]:
        return along
    path.at[0] = t
    path.at[1] = q
    H = T[q + 1] - T[q]
    theta = (t - T[q]) / H
    Q = path.Q
    degree = Q.shape[1]
    _dense_state(path.s[q], Q[q], degree, theta, path.x)  # the loop's own dense output
    for j in range(path.xdot.shape[0]):  # and its derivative, sum_d (d+1) Q_d theta^d / H
        slope = 0.0
        for d in range(degree - 1, -1, -1):
            slope = slope * theta + (d + 1) * Q[q, d, j]
        path.xdot[j] = slope / H
    return along


@numba.njit(cache=True, nogil=True, inline="always")
def _frame(j, t, s, n, plant, loop, scenario, actuators, frames, ws, buffers, out, recorded
           ):  # pragma: no cover
    """The flight computer's frame ``j`` at grid time ``t`` (nothing when ``j < 0``), and its
    sample when ``frames.record[j]``; returns the new count of recorded samples."""
    if j < 0:
        return recorded
    ex = scenario.exogenous
    exo = ex.sample[j] if ex.sample.shape[0] > 0 else ws.no_input
    signals = buffers.signals
    frame_update(j, t, s, exo, loop, scenario, actuators, frames, ws, signals)
    if not frames.record[j]:
        return recorded
    # the applied input and the held command at this time (no observers in the loop)
    closed_loop_rhs(t, t + 1e-12, s, ws.zero_noise, exo, plant, loop, scenario, actuators,
                    None, frames, ws, buffers.ds, signals, SIGNALS)
    for r in range(frames.y.shape[0]):
        signals.y[r] = frames.y[r]  # the flight computer's measurement
    _record(recorded, t, s, n, signals, out)
    return recorded + 1


@numba.njit(cache=True, nogil=True, _nrt=False)
def external_frame(j, t, s, plant, loop, scenario, actuators, frames, ws, buffers, out, recorded
                   ):  # pragma: no cover
    """The flight computer's frame ``j`` at time ``t`` for a plant stepped outside this
    loop (:mod:`smofdi.simulation.external`): the same sensors, discrete-time observers,
    command and recorded sample as :func:`integrate`'s sampled-data loop, for the plant state
    ``s`` given; returns the new count of recorded samples (the command is ``frames.hold``)."""
    return _frame(j, t, s, s.shape[0], plant, loop, scenario, actuators, frames, ws, buffers,
                  out, recorded)


@numba.njit(cache=True, nogil=True, _nrt=False)
def fault_state(tm, t, faults, u_op, position, lam, f):  # pragma: no cover
    """``lambda`` and ``f`` of eq. (5) at ``t`` (windows decided at ``tm``), for a plant
    stepped outside this loop."""
    fault_effect(tm, t, faults, u_op, position, lam, f)
