"""Residual signals from observer outputs, and their evaluation over time.

All functions take time-first arrays: ``t`` (T,), signals (T,) or (T, k).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["injection_residual", "injection_vector", "unmatched_residual", "output_residual",
           "moving_rms", "moving_mean", "low_pass", "evaluate", "whitened", "EVALUATIONS",
           "uncertainty_columns"]

#: residual evaluations: of the residual's norm (``norm``, ``rms``, ``filter``), or of the
#: residual vector (``whitened``: see :func:`whitened`)
EVALUATIONS = ("norm", "rms", "filter", "whitened")


def uncertainty_columns(design) -> np.ndarray:
    """Indices of the fault-estimate columns that reconstruct ``eta`` (not actuators)."""
    q = design.E.shape[1]
    return np.arange(len(design.unknown_input.actuators), q)


def injection_vector(observer, design) -> np.ndarray:
    """``nu - E2_eta g_hat_eta`` (T, p): the equivalent output injection less the part that
    the design attributes to the uncertainty ``eta`` (all of ``nu`` when ``eta`` is not an
    unknown input)."""
    columns = uncertainty_columns(design)
    nu = observer.nu
    if columns.size:
        nu = nu - observer.fault_estimate[:, columns] @ design.E2[:, columns].T
    return nu


def injection_residual(observer, design) -> np.ndarray:
    """``||nu - E2_eta g_hat_eta||`` (:func:`injection_vector`). Zero in the ideal fault-free
    case; a fault on any actuator raises it."""
    return np.linalg.norm(injection_vector(observer, design), axis=1)


def unmatched_injection(observer, design, rows=slice(None)) -> np.ndarray:
    """``(I - E2 W) nu`` (at the samples ``rows``, default all), (T, p): the part of the
    injection outside the span of the design's unknown inputs."""
    return observer.nu[rows] - observer.fault_estimate[rows] @ design.E2.T


def unmatched_residual(observer, design, rows=slice(None)) -> np.ndarray:
    """``||(I - E2 W) nu||`` (:func:`unmatched_injection`). Small when the fault enters
    through the design's own columns, which is what isolation by a bank of observers
    reads."""
    return np.linalg.norm(unmatched_injection(observer, design, rows), axis=1)


def output_residual(observer) -> np.ndarray:
    """``||e_y||``, the output estimation error."""
    return np.linalg.norm(observer.e_y, axis=1)


@numba.njit(cache=True, nogil=True)
def _window_means(t, values, window, out):  # pragma: no cover - compiled
    """``out[i] = (area[i] - area[s]) / (t[i] - t[s])`` with ``area`` the running sum of
    ``values[j] (t[j] - t[j-1])`` and ``s`` the first sample with ``t[s] >= t[i] - window``
    (``values[i]`` itself where the span is empty); one pass, two pointers."""
    count, k = values.shape
    area = np.zeros((count, k))
    for i in range(count):
        dt = t[i] - t[i - 1] if i > 0 else 0.0
        for c in range(k):
            area[i, c] = (area[i - 1, c] if i > 0 else 0.0) + values[i, c] * dt
    start = 0
    for i in range(count):
        while t[start] < t[i] - window:
            start += 1
        span = t[i] - t[start]
        for c in range(k):
            out[i, c] = (area[i, c] - area[start, c]) / span if span > 0 else values[i, c]


@numba.njit(cache=True, nogil=True)
def _range_max(values, starts, stops, out):  # pragma: no cover - compiled
    for i in range(starts.shape[0]):
        top = -np.inf if stops[i] > starts[i] else np.inf
        for j in range(starts[i], stops[i]):
            if values[j] > top:
                top = values[j]
        out[i] = top


def range_max(values: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """``out[i] = max(values[starts[i]:stops[i]])`` (``inf`` for an empty range), compiled."""
    out = np.empty(len(starts))
    _range_max(np.ascontiguousarray(values, dtype=float), np.asarray(starts, np.int64),
               np.asarray(stops, np.int64), out)
    return out


def _window_sums(t, values, window):
    """Time-weighted mean of ``values`` (T,) or (T, k) over ``[t - window, t]``, compiled
    (it releases the GIL, so campaign threads diagnose in parallel)."""
    t = np.ascontiguousarray(t, dtype=float)
    table = np.ascontiguousarray(values, dtype=float).reshape(t.size, -1)
    out = np.empty_like(table)
    _window_means(t, table, float(window), out)
    return out.reshape(np.shape(values))


def moving_mean(t: np.ndarray, signal: np.ndarray, window: float) -> np.ndarray:
    """Mean over the trailing window ``[t - window, t]`` (time-weighted), per column."""
    if window <= 0:
        raise ValueError(f"window must be positive, got {window}")
    return _window_sums(t, np.asarray(signal, float), window)


def whitened(t: np.ndarray, vector: np.ndarray, window: float, scale=None) -> np.ndarray:
    """``|| mean_window(r) / s ||``: the residual vector ``r`` (T, k) averaged over the
    trailing window, each channel divided by its fault-free spread ``s`` (k,), then the norm.

    For noisy measurements: white noise in ``r`` averages down as ``1/sqrt(window)`` while a
    fault's persistent offset does not (the window mean is the matched filter of a step), and
    the scaling weighs each channel by its own noise, so that a quiet channel is not buried by
    a noisy one (the statistic is chi-distributed when the channels are independent)."""
    mean = moving_mean(t, vector, window)
    if scale is not None:
        mean = mean / np.asarray(scale, float)
    return np.linalg.norm(mean, axis=1)


def moving_rms(t: np.ndarray, signal: np.ndarray, window: float) -> np.ndarray:
    """Root mean square over the trailing window ``[t - window, t]`` (time-weighted)."""
    if window <= 0:
        raise ValueError(f"window must be positive, got {window}")
    return np.sqrt(np.maximum(_window_sums(t, np.asarray(signal, float) ** 2, window), 0.0))


def low_pass(t: np.ndarray, signal: np.ndarray, time_constant: float) -> np.ndarray:
    """First-order filter ``tau J' = r - J``, exact for a signal held over each step."""
    if time_constant <= 0:
        raise ValueError(f"time_constant must be positive, got {time_constant}")
    signal = np.asarray(signal, float)
    out = np.empty_like(signal)
    out[0] = signal[0]
    decay = np.exp(-np.diff(t) / time_constant)
    for k in range(1, signal.size):
        out[k] = decay[k - 1] * out[k - 1] + (1.0 - decay[k - 1]) * signal[k]
    return out


def evaluate(t: np.ndarray, signal: np.ndarray, method: str = "rms", window: float = 0.05
             ) -> np.ndarray:
    """Residual evaluation function of a residual's norm: ``norm`` (instantaneous), ``rms``
    (moving window) or ``filter`` (first-order, time constant ``window``); ``whitened``
    evaluates the residual vector (:func:`whitened`)."""
    if method == "norm":
        return np.abs(np.asarray(signal, float))
    if method == "rms":
        return moving_rms(t, signal, window)
    if method == "filter":
        return low_pass(t, np.abs(signal), window)
    raise ValueError(f"unknown evaluation {method!r}; choose one of {EVALUATIONS}")
