"""Named records that cross the compiled boundary of :mod:`smofdi.simulation.core`.

numba reads a ``NamedTuple`` field by name at no cost, so the kernel's inputs are a few
records instead of positional tuples. Every array is float64 (int64 for codes and indices,
bool for flags), C-contiguous and writeable: numba compiles one specialisation per array
type, and read-only is a type of its own (see :func:`kernel_array`).

Time-first layout as everywhere: a recorded signal is ``(T, .)``, an observer signal
``(T, observers, .)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..faults import fault_arrays

__all__ = [
    "LoopRecord", "ActuatorRecord", "FaultRecord", "ReferenceRecord", "UncertaintyRecord",
    "ExogenousRecord", "ScenarioRecord", "GridRecord", "PathRecord", "FrameRecord",
    "ScheduleRecord", "ReconfigurationRecord",
    "ObserverBank", "SparseRows",
    "sparse_rows", "Workspace", "Signals",
    "Outputs", "Buffers", "kernel_array", "pack_observers", "fault_record", "signals",
    "outputs", "buffers", "no_exogenous",
]


def kernel_array(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a writeable C-contiguous array (a copy only when needed)."""
    return np.require(np.asarray(a, dtype=dtype), requirements=["C", "W"])


class LoopRecord(NamedTuple):
    """The closed loop around the plant: operating point, LQR gain, measurement, uncertainty
    distribution and the divergence bound.

    x_op (n,), u_op (m,): the operating point (trim; zeros for a plant in deviations)
    K (m, n): ``u_c = -K (x - x_op - x_ref)``   C (p, n): ``y = C (x - x_op) + noise``
    D (n, h): uncertainty distribution of eq. (4)   bound (n,): divergence bound on
    ``|x - x_op|``   ftc: a :class:`ReconfigurationRecord` (the command re-allocated after
    an isolated fault) or ``None`` (the nominal loop; compiled away)
    """

    x_op: np.ndarray
    u_op: np.ndarray
    K: np.ndarray
    C: np.ndarray
    D: np.ndarray
    bound: np.ndarray
    ftc: object = None


class ReconfigurationRecord(NamedTuple):
    """The fault-tolerant command from ``engage`` on (:mod:`smofdi.simulation.allocation`):
    the demanded moments ``v`` allocated over the surfaces about the commands ``trim`` that
    hold the trim's moments with the failed surface as it is, ``Bv Lambda (u - trim) = v``,
    within ``[lower, upper]`` (deviations; equal bounds hold a surface), blended from the
    nominal command over ``transition`` s (bumpless).

    engage, transition [s]   lam, trim (m,): the allocation's lambda_hat and the
    compensating commands   K (m, n): the gain whose command ``u_K = -K (x~ - x_ref) + u_ext`` makes the
    demanded moments ``v = Bv diag(demand) u_K``   Bv (k, m): the moment rows of B
    H (m, m): ``Lambda Bv' Bv Lambda + eps I``   regularisation: eps   rate_step: the
    surfaces' rate limit times the frame period (a bound on the change of the held command
    per frame; ``inf``: none)   scratch: v (k,), g, lower_k, upper_k, u, best, ucmd (m,),
    work (m, m + 2), state, index (m,) int64
    """

    engage: float
    transition: float
    lam: np.ndarray
    trim: np.ndarray
    K: np.ndarray
    demand: np.ndarray
    Bv: np.ndarray
    H: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    regularisation: float
    rate_step: float
    v: np.ndarray
    g: np.ndarray
    lower_k: np.ndarray
    upper_k: np.ndarray
    u: np.ndarray
    best: np.ndarray
    ucmd: np.ndarray
    work: np.ndarray
    state: np.ndarray
    index: np.ndarray


class ActuatorRecord(NamedTuple):
    """``position``: the deflection a hard-over fault drives to; ``saturation``: the absolute
    deflection the applied input is clipped to (``inf``: none); ``rate`` and
    ``time_constant`` of a first-order actuator (``time_constant = 0``: none)."""

    position: float
    saturation: float
    rate: float
    time_constant: float


class FaultRecord(NamedTuple):
    """One row per fault: kind code (:data:`smofdi.faults.KIND_STUCK` ...), 0-based actuator,
    window ``[start, end)`` and the two kind-specific parameters."""

    kind: np.ndarray
    actuator: np.ndarray
    start: np.ndarray
    end: np.ndarray
    p1: np.ndarray
    p2: np.ndarray


class ReferenceRecord(NamedTuple):
    """One row per manoeuvre component: kind code (:data:`smofdi.simulation.scenario.DOUBLET`,
    ``SINE``), state index, amplitude, start, and the width (doublet) or frequency (sine)."""

    kind: np.ndarray
    state: np.ndarray
    amplitude: np.ndarray
    start: np.ndarray
    parameter: np.ndarray


class UncertaintyRecord(NamedTuple):
    """``eta_k(t) = amplitude_k sin(frequency_k t + phase_k)``."""

    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray


class ExogenousRecord(NamedTuple):
    """Time-dependent inputs given as functions of time, sampled beforehand: columns
    ``[u (m), g (m), eta (h)]`` (an open-loop input added to ``u_c``, an additive actuator
    fault as in eq. (9), an uncertainty added to the sinusoid) at every stage time
    ``stage (steps, stages, k)`` and every recorded time ``sample (T, k)``. Empty (zero rows)
    when the run has none."""

    stage: np.ndarray
    sample: np.ndarray


class ScenarioRecord(NamedTuple):
    faults: FaultRecord
    reference: ReferenceRecord
    uncertainty: UncertaintyRecord
    exogenous: ExogenousRecord


class GridRecord(NamedTuple):
    """Step times ``t (steps + 1,)``, ``restart (steps,)`` (the step starts on a breakpoint),
    recorded times ``t_out (T,)``, measurement noise held per step ``noise (steps, p)``
    (zero rows: none) and the initial integrated state ``s0``."""

    t: np.ndarray
    restart: np.ndarray
    t_out: np.ndarray
    noise: np.ndarray
    s0: np.ndarray


class PathRecord(NamedTuple):
    """The plant's path, integrated apart on its own steps (the observers do not act on it),
    for observers integrated after it (:func:`smofdi.simulation.core.integrate`): the step
    times ``t (steps + 1,)``, the integrated plant state (plant, actuator positions) at each
    step's start ``s (steps, np)`` and the coefficients of its dense output there ``Q (steps,
    D, np)`` (``s + sum_d Q_d theta^(d+1)``); ``x, xdot (np,)`` the path at the time and on
    the step that ``at (2,)`` holds (scratch)."""

    t: np.ndarray
    s: np.ndarray
    Q: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    at: np.ndarray


class ScheduleRecord(NamedTuple):
    """A scheduled flight computer (:func:`smofdi.simulation.core.apply_schedule`): at frame
    ``j`` the operating point is the trim table's ``x_op[j], u_op[j]``, and the LQR gain and
    the discrete-time observers are the blend ``sum_q weight[j, q] M[vertex[j, q]]`` of
    their values at the grid vertices (a TS-fuzzy blend; four vertices of a Mach x altitude
    cell, weights summing to one, held between the schedule's updates).

    vertex, weight (frames, 4)   x_op (frames, n), u_op (frames, m): the operating point at
    each frame   K (V, m, n): the vertices' gains   F, Bu, Ky, Gn, Ky1 (V, observers, nz,
    .), P2 (V, observers, p, p), rho, sigma (V, observers): the vertices' discretised
    observers, as in :class:`FrameRecord`
    shift (observers, nz, n): the map from a change of the operating point to the change of
    each observer's state (``Hz^+``)   delta (n + m,): scratch
    """

    vertex: np.ndarray
    weight: np.ndarray
    x_op: np.ndarray
    u_op: np.ndarray
    K: np.ndarray
    F: np.ndarray
    Bu: np.ndarray
    Ky: np.ndarray
    Gn: np.ndarray
    Ky1: np.ndarray
    P2: np.ndarray
    rho: np.ndarray
    sigma: np.ndarray
    shift: np.ndarray
    delta: np.ndarray


class FrameRecord(NamedTuple):
    """The flight computer of a sampled-data run (:func:`smofdi.simulation.core.frame_update`).

    at (steps + 1,): the frame number at each grid point (-1: none)   record (frames,):
    whether a frame is a recorded sample   errors (frames, p): bias + noise of each frame
    quantization (p,): step of each output (0: none)   ring (delay + 1, p): the last
    measurements (transport delay)   bank: the discrete-time observers (``F = Phi``,
    ``Bu = Gu``, ``Ky = Gy0``, ``Gn`` the injection's, see
    :func:`smofdi.observers.discrete.discretise`), ``Ky1`` the first-order-hold part on the
    new measurement   z, znew (nz total): the observers' states, ``z + Z0 y_0`` at the first
    frame (Z0 (nz total, p): the maps from the first measurement, zero when z(0) is given)
    y, y_prev, nu (observers, p), u_prev, hold (m,): this and the last frame's signals
    schedule: a :class:`ScheduleRecord` (a scheduled flight computer) or ``None``
    """

    at: np.ndarray
    record: np.ndarray
    errors: np.ndarray
    quantization: np.ndarray
    ring: np.ndarray
    bank: ObserverBank
    Ky1: np.ndarray
    z: np.ndarray
    Z0: np.ndarray
    znew: np.ndarray
    y: np.ndarray
    y_prev: np.ndarray
    nu: np.ndarray
    u_prev: np.ndarray
    hold: np.ndarray
    schedule: object = None


class SparseRows(NamedTuple):
    """The rows of a matrix, or of a stack of matrices ``(..., rows, columns)``, by their
    non-zero entries: row ``r`` is ``vals[..., r, :nnz[..., r]]`` in the columns
    ``cols[..., r, :nnz[..., r]]``."""

    cols: np.ndarray
    vals: np.ndarray
    nnz: np.ndarray


def sparse_rows(M) -> SparseRows:
    """:class:`SparseRows` of ``M`` (exact zeros left out)."""
    M = np.asarray(M, dtype=float)
    nnz = np.count_nonzero(M, axis=-1).astype(np.int64)
    cols = np.zeros(M.shape, dtype=np.int64)
    vals = np.zeros(M.shape)
    for index in np.ndindex(M.shape[:-1]):
        where = np.flatnonzero(M[index])
        cols[index][:where.size], vals[index][:where.size] = where, M[index][where]
    return SparseRows(cols, vals, nnz)


class ObserverBank(NamedTuple):
    """The observers' matrices of :class:`smofdi.observers.ObserverForm`, stacked and
    zero-padded to the largest ``nz``, with ``Ez = C Hz`` and ``Ey = I - C Hy`` so that
    ``e_y = Ey y - Ez z`` without forming xhat. ``Hz, Hy, Ey, Ez`` are kept by their
    non-zero entries: for a sliding mode observer (``Hz = I``, ``Hy = 0``) they are the
    identity, zero, the identity and a selection of the measured states, so ``e_y`` costs
    ``p`` subtractions instead of ``p (p + nz)`` products, and ``xhat`` a copy of ``z``.

    The nominal plant's rates ``psi(y, u)`` (:mod:`smofdi.observers.form`) enter the
    observers that ``nonlinear`` marks through ``Bw (observers, nz, n)``, with the surfaces
    each takes through the plant marked in ``plant_inputs (observers, m)`` and ``surfaces
    (m,)`` the surfaces any of them takes; ``plant`` is the nominal plant record they are
    evaluated on, ``Cp = C^+``, ``f0 = f(x_op, u_op)``.

    ``direct (observers,)`` marks the observers whose ``Ey`` is the identity and ``Ez`` a
    selection of ``z`` (one entry 1 per row, in column ``selected (observers, p)``), the
    sliding mode observer's case: ``e_y = y - z[selected]``, the same numbers as the
    non-zero entries give, without walking them.

    ``rates (observers, nz, nz + m + 2 p)`` is ``[F Bu Ky Gn]``: the right-hand side of
    eq. (10) as one contiguous row product with ``[z; u_c; y; nu]``. A scheduled flight
    computer blends ``F, Bu, Ky, Gn``, which the frames' update uses; ``rates`` serves the
    continuous-time observers only."""

    F: np.ndarray
    Bu: np.ndarray
    Ky: np.ndarray
    Gn: np.ndarray
    Hz: SparseRows
    Hy: SparseRows
    Ez: SparseRows
    Ey: SparseRows
    P2: np.ndarray
    rho: np.ndarray
    sigma: np.ndarray
    nz: np.ndarray
    Bw: np.ndarray
    nonlinear: np.ndarray
    plant_inputs: np.ndarray
    surfaces: np.ndarray
    Cp: np.ndarray
    f0: np.ndarray
    plant: tuple
    rates: np.ndarray
    direct: np.ndarray
    selected: np.ndarray


class Workspace(NamedTuple):
    """Scratch of one right-hand-side evaluation (see :func:`buffers`)."""

    xt: np.ndarray
    xref: np.ndarray
    uc: np.ndarray
    lam: np.ndarray
    f: np.ndarray
    u_abs: np.ndarray
    y: np.ndarray
    eta: np.ndarray
    w: np.ndarray
    nu: np.ndarray
    ey: np.ndarray
    xdot: np.ndarray
    zero_noise: np.ndarray
    no_input: np.ndarray
    plant: tuple
    xr: np.ndarray
    ur: np.ndarray
    psi: np.ndarray
    psiu: np.ndarray
    psio: np.ndarray
    nominal: tuple
    v: np.ndarray


class Signals(NamedTuple):
    """The signals of one sample: ``uc, u (m,)``, ``y (p,)``, ``xhat (observers, n)``,
    ``nu, ey (observers, p)``."""

    uc: np.ndarray
    u: np.ndarray
    y: np.ndarray
    xhat: np.ndarray
    nu: np.ndarray
    ey: np.ndarray


class Outputs(NamedTuple):
    """The recorded run: ``t (T,)``, ``x (T, n)``, ``uc, u (T, m)``, ``y (T, p)``,
    ``xhat (T, observers, n)``, ``nu, ey (T, observers, p)``."""

    t: np.ndarray
    x: np.ndarray
    uc: np.ndarray
    u: np.ndarray
    y: np.ndarray
    xhat: np.ndarray
    nu: np.ndarray
    ey: np.ndarray


class Buffers(NamedTuple):
    """Everything the stepping loop writes besides its outputs: a workspace, the signals of
    a recorded sample and a scratch copy for unrecorded stages, the stages ``K (S, ns)``, the
    dense-output coefficients ``Q (D, ns)``, and the state vectors ``s, y1, tmp, ds``."""

    workspace: Workspace
    signals: Signals
    scratch: Signals
    K: np.ndarray
    Q: np.ndarray
    s: np.ndarray
    y1: np.ndarray
    tmp: np.ndarray
    ds: np.ndarray


def signals(n: int, m: int, p: int, observers: int, estimates: bool = True) -> Signals:
    """``estimates`` false: ``xhat`` of no columns, which the loop then neither computes
    nor records."""
    e = np.empty
    return Signals(e(m), e(m), e(p), e((observers, n if estimates else 0)),
                   e((observers, p)), e((observers, p)))


def buffers(n: int, m: int, p: int, h: int, observers: int, ns: int, stages: int,
            degree: int, plant_scratch: tuple, nominal_scratch: tuple, estimates: bool = True
            ) -> Buffers:
    """Every scratch array of a run with ``n`` states, ``m`` inputs, ``p`` outputs, ``h``
    uncertainty channels, ``observers`` observers, an integrated state of size ``ns``, a
    tableau of ``stages`` rows and dense-output ``degree`` (``plant_scratch`` the run's
    plant's, ``nominal_scratch`` that of the observers' nominal plant; ``estimates``: the
    observers' state estimates computed, see :func:`signals`). The kernels
    allocate nothing and run without numba's reference-counted runtime, whose atomic counts
    on every array view made the loop twice as slow (numba issue #2350)."""
    e = np.empty
    workspace = Workspace(e(n), e(n), e(m), e(m), e(m), e(m), e(p), e(h), e(p), e(p), e(p),
                          e(n), np.zeros(p), np.zeros(0), plant_scratch, e(n), e(m), e(n),
                          e((m, n)), e(n), nominal_scratch, e(ns + m + 2 * p))
    return Buffers(workspace, signals(n, m, p, observers, estimates),
                   signals(n, m, p, observers, estimates),
                   e((stages, ns)), e((max(degree, 1), ns)), e(ns), e(ns), e(ns), e(ns))


def outputs(count: int, n: int, m: int, p: int, observers: int, estimates: bool = True
            ) -> Outputs:
    e = np.empty
    return Outputs(e(count), e((count, n)), e((count, m)), e((count, m)), e((count, p)),
                   e((count, observers, n if estimates else 0)), e((count, observers, p)),
                   e((count, observers, p)))


def no_exogenous(inputs: int) -> ExogenousRecord:
    """The record of a run without time-dependent inputs."""
    return ExogenousRecord(np.zeros((0, 0, inputs)), np.zeros((0, inputs)))


def fault_record(faults) -> FaultRecord:
    a = fault_arrays(faults)
    return FaultRecord(a["kind"], a["actuator"], a["start"], a["end"], a["p1"], a["p2"])


def pack_observers(forms, n: int, m: int, p: int, plant: tuple, C, f0) -> ObserverBank:
    """The observers' :class:`~smofdi.observers.ObserverForm` matrices as one bank, with the
    nominal ``plant`` record, the loop's output matrix ``C`` and ``f0 = f(x_op, u_op)`` for
    the observers that take the plant's known nonlinearity."""
    no = len(forms)
    nz = max([f.nz for f in forms], default=1)
    F = np.zeros((no, nz, nz))
    Bu = np.zeros((no, nz, m))
    Ky, Gn = np.zeros((no, nz, p)), np.zeros((no, nz, p))
    Hz, Hy = np.zeros((no, n, nz)), np.zeros((no, n, p))
    Ez, Ey, P2 = np.zeros((no, p, nz)), np.zeros((no, p, p)), np.zeros((no, p, p))
    Bw, nonlinear = np.zeros((no, nz, n)), np.zeros(no, dtype=np.int64)
    plant_inputs = np.zeros((no, m))
    for o, f in enumerate(forms):
        k = f.nz
        F[o, :k, :k], Bu[o, :k], Ky[o, :k], Gn[o, :k] = f.F, f.Bu, f.Ky, f.Gn
        if f.Bw is not None:
            Bw[o, :k], nonlinear[o] = f.Bw, 1
            if f.plant_inputs is not None:
                plant_inputs[o] = np.asarray(f.plant_inputs, bool)
        Hz[o, :, :k], Hy[o], P2[o] = f.Hz, f.Hy, f.P2
        Ez[o, :, :k], Ey[o] = f.C @ f.Hz, np.eye(p) - f.C @ f.Hy
    direct = np.zeros(no, dtype=np.int64)
    selected = np.zeros((no, p), dtype=np.int64)
    for o in range(no):
        rows = Ez[o]
        if (np.array_equal(Ey[o], np.eye(p)) and np.all(np.count_nonzero(rows, axis=1) == 1)
                and np.all(rows[rows != 0] == 1.0)):
            direct[o], selected[o] = 1, np.argmax(rows != 0, axis=1)
    rho = np.array([f.rho for f in forms], dtype=float)
    sigma = np.array([max(f.sigma, 1e-300) for f in forms], dtype=float)
    return ObserverBank(F, Bu, Ky, Gn, sparse_rows(Hz), sparse_rows(Hy), sparse_rows(Ez),
                        sparse_rows(Ey), P2, rho, sigma,
                        np.array([f.nz for f in forms], dtype=np.int64), Bw, nonlinear,
                        plant_inputs, np.any(plant_inputs[nonlinear > 0] > 0, axis=0),
                        kernel_array(np.linalg.pinv(np.asarray(C, float))), kernel_array(f0),
                        plant, np.ascontiguousarray(np.concatenate([F, Bu, Ky, Gn], axis=2)),
                        direct, selected)
