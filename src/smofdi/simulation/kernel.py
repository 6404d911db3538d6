"""The compiled inner loop: fixed-step RK4 of plant + LQR + faults + uncertainty + observers.

One call integrates one run on a given time grid and writes the recorded signals into
preallocated arrays. Nothing here validates input; :mod:`smofdi.simulation.engine` does.
The integrated state is ``s = [x (6), actuator positions (4, if modelled), z_1, z_2, ...]``.
"""

from __future__ import annotations

import numba
import numpy as np

from ..models.hsv import hsv_rhs

__all__ = ["run_kernel", "observers_rhs", "measure", "STATUS_COMPLETED", "STATUS_DIVERGED"]

STATUS_COMPLETED = 0
STATUS_DIVERGED = 1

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
def observers_rhs(s, offset, uc, y, obs, xh, ey, w, nu, ds, rec_xhat, rec_nu,
                  rec_ey):  # pragma: no cover
    """Derivatives of every observer's state (eqs. (10)-(11) in observer form) from
    ``s[offset:]``, given the command ``uc`` and measurement ``y``; records xhat, nu, e_y."""
    (oF, oBu, oKy, oGn, oHz, oHy, oC, oP2, orho, osig, onz) = obs
    n = xh.shape[0]
    m = uc.shape[0]
    p = y.shape[0]
    for o in range(onz.shape[0]):
        nz = onz[o]
        z = s[offset:offset + nz]
        for j in range(n):  # xhat = Hz z + Hy y
            acc = 0.0
            for q in range(nz):
                acc += oHz[o, j, q] * z[q]
            for r in range(p):
                acc += oHy[o, j, r] * y[r]
            xh[j] = acc
        rec_xhat[o, :] = xh
        for r in range(p):  # e_y = y - C xhat
            acc = y[r]
            for j in range(n):
                acc -= oC[o, r, j] * xh[j]
            ey[r] = acc
            rec_ey[o, r] = acc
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
def _rhs(t, tm, s, noise_k, plant, faults, ctrl, obs, ws, ds, rec):  # pragma: no cover
    """Closed-loop derivative ``ds``; fills ``rec`` = (u_c, u, y, xhat, nu, e_y) buffers."""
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
    hsv_rhs(s[:n], u_abs, params, poly, gch, gidx, v, pw, cbuf, xdot)  # eq. (1)
    for k in range(eta.shape[0]):  # uncertainty eta of eq. (4)
        eta[k] = eta_amp[k] * np.sin(eta_freq[k] * t + eta_phase[k])
    for j in range(n):
        acc = xdot[j]
        for k in range(eta.shape[0]):
            acc += D[j, k] * eta[k]
        ds[j] = acc
    measure(C, xt, noise_k, y, rec_y)
    observers_rhs(s, n + (m if has_actuator else 0), uc, y, obs, xh, ey, w, nu, ds, rec_xhat,
                  rec_nu, rec_ey)


@numba.njit(cache=True, nogil=True)
def run_kernel(t_grid, s0, noise, plant, faults, ctrl, obs, bound, record_every,
               out_t, out_x, out_uc, out_u, out_y, out_xhat, out_nu, out_ey):  # pragma: no cover
    """Integrate on ``t_grid`` with classical RK4; record every ``record_every`` steps.

    Returns ``(status, recorded, t_end)``. A step whose state is non-finite or whose
    deviation from trim exceeds ``bound`` ends the run with ``STATUS_DIVERGED``.
    """
    x_trim = plant[4]
    n = x_trim.shape[0]
    m = plant[5].shape[0]
    p = ctrl[1].shape[0]
    no = obs[10].shape[0]
    ns = s0.shape[0]
    h_eta = plant[7].shape[0]
    ws = (np.empty(10), np.empty(10 * 8), np.empty(6), np.empty(n), np.empty(n), np.empty(n),
          np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(p), np.empty(h_eta),
          np.empty(p), np.empty(p), np.empty(p), np.empty(n))
    rec = (np.empty(m), np.empty(m), np.empty(p), np.empty((no, n)), np.empty((no, p)),
           np.empty((no, p)))
    scratch = (np.empty(m), np.empty(m), np.empty(p), np.empty((no, n)), np.empty((no, p)),
               np.empty((no, p)))
    s = s0.copy()
    k1, k2, k3, k4, tmp = (np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns))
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
        _rhs(t, tm, s, noise_k, plant, faults, ctrl, obs, ws, k1, rec)
        if k % record_every == 0 or k == steps:
            out_t[recorded] = t
            out_x[recorded, :] = s[:n]
            out_uc[recorded, :] = rec[0]
            out_u[recorded, :] = rec[1]
            out_y[recorded, :] = rec[2]
            out_xhat[recorded, :, :] = rec[3]
            out_nu[recorded, :, :] = rec[4]
            out_ey[recorded, :, :] = rec[5]
            recorded += 1
        if k == steps:
            break
        for j in range(ns):
            tmp[j] = s[j] + 0.5 * h * k1[j]
        _rhs(t + 0.5 * h, tm, tmp, noise_k, plant, faults, ctrl, obs, ws, k2, scratch)
        for j in range(ns):
            tmp[j] = s[j] + 0.5 * h * k2[j]
        _rhs(t + 0.5 * h, tm, tmp, noise_k, plant, faults, ctrl, obs, ws, k3, scratch)
        for j in range(ns):
            tmp[j] = s[j] + h * k3[j]
        _rhs(t + h, tm, tmp, noise_k, plant, faults, ctrl, obs, ws, k4, scratch)
        bad = False
        for j in range(ns):
            s[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            if not np.isfinite(s[j]):
                bad = True
        for j in range(n):
            if abs(s[j] - x_trim[j]) > bound[j]:
                bad = True
        if bad:
            status = STATUS_DIVERGED
            t_end = t_grid[k + 1]
            break
    return status, recorded, t_end
