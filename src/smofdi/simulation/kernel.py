"""The compiled inner loops: fixed-step RK4 or DOP853 (with dense output) of plant + LQR +
faults + uncertainty + observers.

One call integrates one run on a given time grid and writes the recorded signals into
preallocated arrays. Nothing here validates input; :mod:`smofdi.simulation.engine` does.
The integrated state is ``s = [x (6), actuator positions (4, if modelled), z_1, z_2, ...]``.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.integrate._ivp import dop853_coefficients

from ..models.hsv import hsv_rhs

__all__ = ["run_kernel", "run_kernel_dop853", "buffers", "RK4_ROWS", "DOP853_ROWS",
           "observers_rhs", "measure", "STATUS_COMPLETED", "STATUS_DIVERGED"]

STATUS_COMPLETED = 0
STATUS_DIVERGED = 1

# what one evaluation of the closed loop computes (see _rhs)
DERIVATIVE, BOTH, SIGNALS = range(3)

# fault kinds, as in smofdi.faults
_STUCK, _PLOE, _BIAS, _DRIFT, _HARDOVER, _OSC = range(6)
# manoeuvre kinds, as in smofdi.simulation.scenario
_DOUBLET, _SINE = range(2)


@numba.njit(cache=True, nogil=True, inline="always")
def _fault_effect(tm, t, fk, fa, fs, fe, p1, p2, u_trim, pos_limit, lam, f):  # pragma: no cover
    """lambda (4) and f (4) of eq. (5) at time t; windows are decided at the step midpoint."""
    for i in range(lam.shape[0]):
        lam[i] = 1.0
        f[i] = 0.0
    for k in range(fk.shape[0]):
        if tm < fs[k] or tm >= fe[k]:
            continue
        i = fa[k]
        kind = fk[k]
        if kind == _STUCK:  # eq. (6)
            lam[i] = 0.0
            f[i] = p1[k] - (u_trim[i] if p2[k] > 0.5 else 0.0)
        elif kind == _PLOE:  # eq. (7)
            lam[i] *= p1[k]
        elif kind == _BIAS:
            f[i] += p1[k]
        elif kind == _DRIFT:
            f[i] += p1[k] * (t - fs[k])
        elif kind == _HARDOVER:
            lam[i] = 0.0
            f[i] = p1[k] * pos_limit - u_trim[i]
        elif kind == _OSC:
            f[i] += p1[k] * np.sin(2.0 * np.pi * p2[k] * (t - fs[k]))


@numba.njit(cache=True, nogil=True, inline="always")
def _reference(t, rk, rs, ra, rt, rp, xref):  # pragma: no cover
    for j in range(xref.shape[0]):
        xref[j] = 0.0
    for k in range(rk.shape[0]):
        dt = t - rt[k]
        if dt < 0.0:
            continue
        if rk[k] == _DOUBLET:
            if dt < rp[k]:
                xref[rs[k]] += ra[k]
            elif dt < 2.0 * rp[k]:
                xref[rs[k]] -= ra[k]
        else:
            xref[rs[k]] += ra[k] * np.sin(2.0 * np.pi * rp[k] * dt)


@numba.njit(cache=True, nogil=True, inline="always")
def measure(C, x, noise_k, y, rec_y):  # pragma: no cover
    """``y = C x + noise`` into ``y`` and the record buffer."""
    for r in range(C.shape[0]):
        acc = noise_k[r]
        for j in range(x.shape[0]):
            acc += C[r, j] * x[j]
        y[r] = acc
        rec_y[r] = acc


@numba.njit(cache=True, nogil=True, inline="always")
def observers_rhs(s, offset, uc, y, obs, xh, ey, w, nu, ds, rec_xhat, rec_nu, rec_ey,
                  derivative, record):  # pragma: no cover
    """Derivatives of every observer's state (eqs. (10)-(11) in observer form) from
    ``s[offset:]``, given the command ``uc`` and measurement ``y``; records nu, e_y and,
    with ``record``, xhat. With ``derivative`` false only the records are computed."""
    (oF, oBu, oKy, oGn, oHz, oHy, oEz, oEy, oP2, orho, osig, onz) = obs
    n = xh.shape[0]
    m = uc.shape[0]
    p = y.shape[0]
    for o in range(onz.shape[0]):
        nz = onz[o]
        z = s[offset:offset + nz]
        for r in range(p):  # e_y = y - C xhat = (I - C Hy) y - C Hz z
            acc = 0.0
            for q in range(p):
                acc += oEy[o, r, q] * y[q]
            for q in range(nz):
                acc -= oEz[o, r, q] * z[q]
            ey[r] = acc
            rec_ey[o, r] = acc
        if record:
            for j in range(n):  # xhat = Hz z + Hy y
                acc = 0.0
                for q in range(nz):
                    acc += oHz[o, j, q] * z[q]
                for r in range(p):
                    acc += oHy[o, j, r] * y[r]
                rec_xhat[o, j] = acc
        norm = 0.0
        for r in range(p):
            acc = 0.0
            for q in range(p):
                acc += oP2[o, r, q] * ey[q]
            w[r] = acc
            norm += acc * acc
        norm = np.sqrt(norm)
        for r in range(p):  # eq. (11), boundary layer sigma
            nu[r] = orho[o] * w[r] / (norm + osig[o]) if orho[o] > 0.0 else 0.0
            rec_nu[o, r] = nu[r]
        if not derivative:
            offset += nz
            continue
        for q in range(nz):  # eq. (10) in observer form
            acc = 0.0
            for qq in range(nz):
                acc += oF[o, q, qq] * z[qq]
            for i in range(m):
                acc += oBu[o, q, i] * uc[i]
            for r in range(p):
                acc += oKy[o, q, r] * y[r]
            if orho[o] > 0.0:
                for r in range(p):
                    acc += oGn[o, q, r] * nu[r]
            ds[offset + q] = acc
        offset += nz


@numba.njit(cache=True, nogil=True, inline="always")
def _rhs(t, tm, s, noise_k, plant, faults, ctrl, obs, ws, ds, rec, mode):  # pragma: no cover
    """Closed-loop derivative ``ds`` and the signals ``rec`` = (u_c, u, y, xhat, nu, e_y).

    ``mode``: ``DERIVATIVE`` (a Runge-Kutta stage: the signals only as far as the derivative
    needs them), ``BOTH``, or ``SIGNALS`` (a recorded sample: no derivative). ``obs`` is
    ``None`` for a loop without observers, which compiles a specialisation without their code.
    """
    (params, poly, gch, gidx, x_trim, u_trim, D, eta_amp, eta_freq, eta_phase) = plant
    (fk, fa, fs, fe, p1, p2, pos_limit, rate_limit, tau) = faults
    (K, C, rk, rs, ra, rt, rp) = ctrl
    (v, pw, cbuf, xdot, xt, xref, uc, lam, f, u_abs, y, eta, w, nu, ey, xh) = ws
    (rec_uc, rec_u, rec_y, rec_xhat, rec_nu, rec_ey) = rec
    n = x_trim.shape[0]
    m = u_trim.shape[0]
    has_actuator = tau > 0.0
    for j in range(n):
        xt[j] = s[j] - x_trim[j]
    # the reference switches only between steps: evaluate it just inside the current step
    _reference(tm + (t - tm) * (1.0 - 1e-9), rk, rs, ra, rt, rp, xref)
    for i in range(m):  # u_c = -K (x~ - x_ref)
        acc = 0.0
        for j in range(n):
            acc -= K[i, j] * (xt[j] - xref[j])
        uc[i] = acc
    _fault_effect(tm, t, fk, fa, fs, fe, p1, p2, u_trim, pos_limit, lam, f)
    for i in range(m):
        if has_actuator:
            a = s[n + i]
            rate = (uc[i] - a) / tau
            if rate > rate_limit:
                rate = rate_limit
            elif rate < -rate_limit:
                rate = -rate_limit
            ds[n + i] = rate
            position = a
        else:
            position = uc[i]
        value = u_trim[i] + lam[i] * position + f[i]  # eq. (5)
        if value > pos_limit:
            value = pos_limit
        elif value < -pos_limit:
            value = -pos_limit
        u_abs[i] = value
        rec_u[i] = value - u_trim[i]
        rec_uc[i] = uc[i]
    derivative = mode != SIGNALS
    if derivative:
        hsv_rhs(s[:n], u_abs, params, poly, gch, gidx, v, pw, cbuf, xdot)  # eq. (1)
        for k in range(eta.shape[0]):  # uncertainty eta of eq. (4)
            eta[k] = eta_amp[k] * np.sin(eta_freq[k] * t + eta_phase[k])
        for j in range(n):
            acc = xdot[j]
            for k in range(eta.shape[0]):
                acc += D[j, k] * eta[k]
            ds[j] = acc
    if obs is not None:
        measure(C, xt, noise_k, y, rec_y)
        observers_rhs(s, n + (m if has_actuator else 0), uc, y, obs, xh, ey, w, nu, ds,
                      rec_xhat, rec_nu, rec_ey, derivative, mode != DERIVATIVE)
    elif mode != DERIVATIVE:
        measure(C, xt, noise_k, y, rec_y)


def buffers(n: int, m: int, p: int, h: int, no: int, ns: int, rows: int) -> tuple:
    """Every scratch array a run kernel needs: the workspaces of :func:`_rhs` for ``n``
    states, ``m`` inputs, ``p`` outputs, ``h`` uncertainty channels and ``no`` observers, two
    record buffers, and ``rows`` vectors of the integrated state's size ``ns``.

    The kernels allocate nothing and are compiled without numba's reference-counted runtime
    (``_nrt=False``): its atomic reference counts on every array view made the loop twice as
    slow (numba issue #2350).
    """
    e = np.empty
    ws = (e(10), e(10 * 8), e(6), e(n), e(n), e(n), e(m), e(m), e(m), e(m), e(p), e(h), e(p),
          e(p), e(p), e(n))
    rec = (e(m), e(m), e(p), e((no, n)), e((no, p)), e((no, p)))
    scratch = (e(m), e(m), e(p), e((no, n)), e((no, p)), e((no, p)))
    return ws, rec, scratch, e((rows, ns))


#: rows of the ``work`` buffer each kernel uses
RK4_ROWS = 6  # s, k1..k4, tmp


@numba.njit(cache=True, nogil=True, inline="always")
def _copy(source, target, i):  # pragma: no cover
    """``target[i] = source`` for a vector ``source``."""
    for j in range(source.shape[0]):
        target[i, j] = source[j]


@numba.njit(cache=True, nogil=True, inline="always")
def _copy2(source, target, i):  # pragma: no cover
    """``target[i] = source`` for a matrix ``source``."""
    for o in range(source.shape[0]):
        for j in range(source.shape[1]):
            target[i, o, j] = source[o, j]


@numba.njit(cache=True, nogil=True, inline="always")
def _record(i, t, s, n, rec, out_t, out_x, out_uc, out_u, out_y, out_xhat, out_nu,
            out_ey):  # pragma: no cover
    out_t[i] = t  # element loops: a slice assignment would need numba's runtime
    for j in range(n):
        out_x[i, j] = s[j]
    _copy(rec[0], out_uc, i)
    _copy(rec[1], out_u, i)
    _copy(rec[2], out_y, i)
    _copy2(rec[3], out_xhat, i)
    _copy2(rec[4], out_nu, i)
    _copy2(rec[5], out_ey, i)


@numba.njit(cache=True, nogil=True, inline="always")
def _diverged(s, x_trim, bound):  # pragma: no cover
    """Non-finite state, or a deviation from trim beyond ``bound``."""
    for j in range(s.shape[0]):
        if not np.isfinite(s[j]):
            return True
    for j in range(x_trim.shape[0]):
        if abs(s[j] - x_trim[j]) > bound[j]:
            return True
    return False


@numba.njit(cache=True, nogil=True, _nrt=False)
def run_kernel(t_grid, s0, noise, plant, faults, ctrl, obs, bound, record_every, bufs,
               out_t, out_x, out_uc, out_u, out_y, out_xhat, out_nu, out_ey):  # pragma: no cover
    """Integrate on ``t_grid`` with classical RK4; record every ``record_every`` steps.

    ``bufs`` comes from :func:`buffers` with ``RK4_ROWS`` rows. Returns ``(status, recorded,
    t_end)``. A step whose state is non-finite or whose deviation from trim exceeds
    ``bound`` ends the run with ``STATUS_DIVERGED``. (One call site of the inlined right-hand
    side, in the stage loop, keeps the compile time down.)
    """
    x_trim = plant[4]
    n = x_trim.shape[0]
    ns = s0.shape[0]
    ws, rec, scratch, work = bufs
    s, K, tmp = work[0], work[1:5], work[5]
    for j in range(ns):
        s[j] = s0[j]
    steps = t_grid.shape[0] - 1
    recorded = 0
    status = STATUS_COMPLETED
    t_end = t_grid[steps]
    for k in range(steps + 1):
        t = t_grid[k]
        if k < steps:
            h = t_grid[k + 1] - t
            tm = t + 0.5 * h
            noise_k = noise[k]
        else:
            h = 0.0
            tm = t + 1e-12
            noise_k = noise[steps - 1] if steps > 0 else noise[0]
        record = k % record_every == 0 or k == steps
        for stage in range(1 if k == steps else 4):
            if stage == 0:
                ts, a = t, 0.0
            elif stage < 3:
                ts, a = t + 0.5 * h, 0.5 * h
            else:
                ts, a = t + h, h
            for j in range(ns):
                tmp[j] = s[j] + a * K[stage - 1, j] if stage > 0 else s[j]
            keep = stage == 0 and record
            _rhs(ts, tm, tmp, noise_k, plant, faults, ctrl, obs, ws, K[stage],
                 rec if keep else scratch, BOTH if keep else DERIVATIVE)
            if keep:
                _record(recorded, t, s, n, rec, out_t, out_x, out_uc, out_u, out_y, out_xhat,
                        out_nu, out_ey)
                recorded += 1
        if k == steps:
            break
        for j in range(ns):
            s[j] += h / 6.0 * (K[0, j] + 2.0 * K[1, j] + 2.0 * K[2, j] + K[3, j])
        if _diverged(s, x_trim, bound):
            status = STATUS_DIVERGED
            t_end = t_grid[k + 1]
            break
    return status, recorded, t_end


# Dormand & Prince's 8th-order pair DOP853 with its 7th-order dense output (Hairer, Norsett &
# Wanner, Solving ODEs I, 1993, section II.10); the tableau as scipy ships it.
_A = np.ascontiguousarray(dop853_coefficients.A, dtype=np.float64)  # (16, 16)
_B = np.ascontiguousarray(dop853_coefficients.B, dtype=np.float64)  # (12,)
_C = np.ascontiguousarray(dop853_coefficients.C, dtype=np.float64)  # (16,)
_D = np.ascontiguousarray(dop853_coefficients.D, dtype=np.float64)  # (4, 16)
_STAGES = dop853_coefficients.N_STAGES  # 12
_EXTENDED = _A.shape[0]  # 16: stage 12 is f(t + h), stages 13-15 feed the dense output
DOP853_ROWS = _EXTENDED + 7 + 4  # stages, dense-output coefficients, s, s_new, tmp, ds


@numba.njit(cache=True, nogil=True, inline="always")
def _stage(i, t, h, tm, s, K, noise_k, plant, faults, ctrl, obs, ws, tmp, scratch
           ):  # pragma: no cover
    for j in range(s.shape[0]):
        acc = 0.0
        for q in range(i):
            acc += _A[i, q] * K[q, j]
        tmp[j] = s[j] + h * acc
    _rhs(t + _C[i] * h, tm, tmp, noise_k, plant, faults, ctrl, obs, ws, K[i], scratch,
         DERIVATIVE)


@numba.njit(cache=True, nogil=True, _nrt=False)
def run_kernel_dop853(t_grid, restart, s0, noise, plant, faults, ctrl, obs, bound, t_out, bufs,
                      out_t, out_x, out_uc, out_u, out_y, out_xhat, out_nu, out_ey
                      ):  # pragma: no cover
    """Integrate on ``t_grid`` with fixed-step DOP853 (order 8) and record at ``t_out``.

    Each recorded sample is the 7th-order dense output of its step, with the signals computed
    at that time; a sample on a step boundary belongs to the step it starts (the last one to
    the last step). ``restart[k]`` marks a step that starts on a breakpoint, where the first
    stage cannot reuse the previous step's last. ``bufs`` comes from :func:`buffers` with
    ``DOP853_ROWS`` rows. Returns ``(status, recorded, t_end)``.
    """
    x_trim = plant[4]
    n = x_trim.shape[0]
    ns = s0.shape[0]
    ws, rec, scratch, work = bufs
    K = work[:_EXTENDED]
    F = work[_EXTENDED:_EXTENDED + 7]
    s, s_new, tmp, ds_scratch = (work[_EXTENDED + 7], work[_EXTENDED + 8],
                                 work[_EXTENDED + 9], work[_EXTENDED + 10])
    for j in range(ns):
        s[j] = s0[j]
    steps = t_grid.shape[0] - 1
    recorded = 0
    n_out = t_out.shape[0]
    status = STATUS_COMPLETED
    t_end = t_grid[steps]
    reuse = False
    for k in range(steps):
        t = t_grid[k]
        h = t_grid[k + 1] - t
        end = t + h
        tm = t + 0.5 * h
        noise_k = noise[k]
        last = k == steps - 1
        # samples of this step: in [t, t + h), and t + h itself on the last step
        first = recorded
        stop = first
        while stop < n_out and (t_out[stop] < end - 1e-9 * h
                                or (last and t_out[stop] <= end + 1e-9 * h)):
            stop += 1
        # stage 0 (unless the last step's f(t + h) is valid here), 1-11, 12 = f(t + h) at
        # the new state (A[12] = B), and 13-15 when samples need the dense output
        for i in range(0 if not reuse or restart[k] else 1, _EXTENDED if stop > first
                       else _STAGES + 1):
            _stage(i, t, h, tm, s, K, noise_k, plant, faults, ctrl, obs, ws, tmp, scratch)
            if i == _STAGES:
                for j in range(ns):
                    s_new[j] = tmp[j]
        bad = _diverged(s_new, x_trim, bound)
        if bad:  # keep only the samples at the start of the failed step
            stop = first
            while stop < n_out and t_out[stop] <= t + 1e-9 * h:
                stop += 1
        elif stop > first:
            for j in range(ns):  # dense-output coefficients
                dy = s_new[j] - s[j]
                F[0, j] = dy
                F[1, j] = h * K[0, j] - dy
                F[2, j] = 2.0 * dy - h * (K[_STAGES, j] + K[0, j])
                for r in range(4):
                    acc = 0.0
                    for q in range(_EXTENDED):
                        acc += _D[r, q] * K[q, j]
                    F[3 + r, j] = h * acc
        for i in range(first, stop):
            theta = (t_out[i] - t) / h
            for j in range(ns):
                if bad:
                    tmp[j] = s[j]
                else:
                    acc = 0.0
                    for r in range(6, -1, -1):
                        acc = (acc + F[r, j]) * (theta if r % 2 == 0 else 1.0 - theta)
                    tmp[j] = s[j] + acc
            sample_tm = tm if t_out[i] < end - 1e-9 * h else end + 1e-12
            _rhs(t_out[i], sample_tm, tmp, noise_k, plant, faults, ctrl, obs, ws, ds_scratch,
                 rec, SIGNALS)
            _record(i, t_out[i], tmp, n, rec, out_t, out_x, out_uc, out_u, out_y, out_xhat,
                    out_nu, out_ey)
        recorded = stop
        if bad:
            status = STATUS_DIVERGED
            t_end = end
            break
        for j in range(ns):
            s[j] = s_new[j]
            K[0, j] = K[_STAGES, j]
        reuse = obs is None
    return status, recorded, t_end
