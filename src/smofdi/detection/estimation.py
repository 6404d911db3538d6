"""Fault estimation: the kind, the stuck value, bias, drift rate or remaining effectiveness,
from the reconstruction over the fault window.

With the fault on actuator ``i`` the isolation observer reconstructs
``g_i = (lambda_i - 1) u_l,i + f_i`` (eq. (9)), ``u_l`` the command after the actuator limits
(what a healthy surface does), as ``W (nu - l_v e_y)``
(:meth:`smofdi.design.smo.SMODesign.equivalent_input`). Each fault kind is a model of ``g_hat`` with its own
parameters, fitted by least squares over the window:

=========  =====================================  ==========================
kind       model of ``g_hat``                     the surface's deflection
=========  =====================================  ==========================
stuck      ``f - u_l``                            ``f`` (held)
bias       ``b``                                  ``u_l + b``
drift      ``b + r (t - t_0)``                    ``u_l + b + r (t - t_0)``
ploe       ``(lambda - 1) u_l``, ``0 < lambda < 1``  ``lambda u_l``
=========  =====================================  ==========================

The kind is the model with the smallest residual (its part beyond the noise of ``g_hat``)
when every other model leaves at least :data:`EVIDENCE` times more. Drift, with two
parameters, must leave ``EVIDENCE`` times less than every one-parameter kind, and a ramp is
continuous: where the reconstruction :data:`LOOKBACK` before the window is known, its change
from there to the window's start must be what the fitted ramp rises over that time; PLOE needs
``MIN_EFFECTIVENESS <= lambda_hat < 1``. Otherwise the data do not tell the kinds apart (a
command that hardly moves makes stuck, bias and PLOE alike) and the kind is ``unknown``.
Standard errors account for the serial correlation of the residuals (an AR(1) effective
sample size), so they are not the over-confident ones of independent samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

__all__ = ["Classified", "FaultEstimate", "estimate_fault", "classify_fault", "fault_parameters",
           "ploe_extent", "EVIDENCE", "KINDS", "LOOKBACK",
           "RECONSTRUCTION_FLOOR", "RECONSTRUCTION_RELATIVE", "WHOLE_WINDOW_KINDS"]

KINDS = ("stuck", "bias", "drift", "ploe")
#: the kinds estimated over the whole fault window: a PLOE's effectiveness shows only as
#: the command sweeps, and the surface still follows its command (scaled), so the loop
#: leaves the vehicle oscillating about trim and the linear model's error averages out.
#: The others shift the operating point (the loop offsets or winds up the command and the
#: healthy surfaces take over), and the linear model's error grows as the vehicle settles
WHOLE_WINDOW_KINDS = ("ploe",)
#: how many times more residual every other kind must leave
EVIDENCE = 2.0
#: the residuals are compared beyond the noise of ``g_hat`` (estimated from its
#: sample-to-sample steps); a misfit below this share of the noise counts as none
NOISE_SHARE = 0.25
#: a PLOE leaving less effectiveness than this is not told from a stuck surface (both
#: hardly follow the command); the kind is then decided between stuck and the others
MIN_EFFECTIVENESS = 0.15
#: the reconstruction's error model: ``floor`` [rad] plus a part proportional to ``g_hat``.
#: The boundary layer's lag alone is ``a / LAYER_GAIN`` of ``g`` (0.6 % for the HSV bank);
#: the linearisation's error grows as the loop drives the surfaces and the vehicle from
#: trim, which a large ``g`` means (6 % at ``g`` = 0.14 rad after a stuck flap).
RECONSTRUCTION_FLOOR = 1e-4
RECONSTRUCTION_RELATIVE = 0.05
#: [s] how long before the estimation window the reconstruction is read (its mean over the
#: half of that before it) for the drift's continuity. A surface that sticks steps the
#: reconstruction at its onset, and a loop that then winds the command up makes the stuck
#: model's ``f - u_l`` a ramp over the window too (0.28 rad/s after a 0.1 rad stuck rudder),
#: which the step tells apart; a ramp reaches the window from there for any look-back. Short,
#: so that the ramp's rise over it stays below the step; a fault detected later than this
#: (noise) leaves the look-back inside the fault and the test without effect
LOOKBACK = 0.1


@dataclass(frozen=True)
class FaultEstimate:
    """``kind`` is one of :data:`KINDS` or ``unknown``; ``lam`` the remaining effectiveness,
    ``offset`` the stuck value or bias [rad] (deviation from trim), ``rate`` the drift
    [rad/s], each with its standard error, for the chosen kind (``stuck``: ``lam = 0``;
    ``bias``, ``drift``: ``lam = 1``; ``ploe``: ``offset = 0``; ``unknown``: the free fit
    ``g_hat = (lam - 1) u_l + offset``); ``samples`` the points used; ``residuals`` the RMS
    residual of each kind's fit, in units of the reconstruction's error model (the weights'
    standard deviations: 1 where a model fits as well as that model says it can)."""

    kind: str
    lam: float
    lam_std: float
    offset: float
    offset_std: float
    samples: int
    rate: float = 0.0
    rate_std: float = 0.0
    residuals: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "lambda": self.lam, "lambda_std": self.lam_std,
                "stuck_value": self.offset if self.kind == "stuck" else None,
                "offset": self.offset, "offset_std": self.offset_std,
                "drift_rate": self.rate if self.kind == "drift" else None,
                "drift_rate_std": self.rate_std if self.kind == "drift" else None,
                "samples": self.samples,
                "residuals": dict(self.residuals)}


def ploe_extent(g_hat: np.ndarray, u_l: np.ndarray) -> int:
    """How many leading samples a PLOE that may have ended spans: the prefix over which
    ``g_hat = (lambda - 1) u_l`` explains the most, ``(sum g u)^2 / sum u^2`` (the samples
    after it are taken as healthy, ``g_hat = 0``: the two-segment model with the least
    residual), among the prefixes with ``MIN_EFFECTIVENESS <= lambda_hat < 1``; all the
    samples when none has."""
    g_hat = np.asarray(g_hat, float)
    u_l = np.asarray(u_l, float)
    gu = np.cumsum(g_hat * u_l)
    uu = np.cumsum(u_l * u_l)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = gu / uu
        explained = np.where((uu > 0) & (slope >= MIN_EFFECTIVENESS - 1.0) & (slope < 0.0),
                             gu * gu / uu, -np.inf)
    if g_hat.size == 0 or not np.any(np.isfinite(explained)):
        return int(g_hat.size)
    return int(np.argmax(explained)) + 1


def _fit(X: np.ndarray, y: np.ndarray, w: np.ndarray):
    """Weighted least squares ``y = X theta`` (weights ``w``, the inverse error standard
    deviations): ``(theta, standard errors, RMS weighted residual)``, the errors from the
    AR(1) effective sample size of the residuals."""
    n, k = X.shape
    y = y * w
    if k == 1:  # one regressor (every kind but drift and the free fit): in closed form
        x = X[:, 0] * w
        xx = float(x @ x)
        theta = np.array([float(x @ y) / xx if xx > 0 else 0.0])
        gram_inverse = np.array([1.0 / xx if xx > 0 else np.inf])
        residual = y - x * theta[0]
    else:
        X = X * w[:, None]
        solved = _two_regressors(X, y) if k == 2 else None
        if solved is None:  # more regressors, or two nearly collinear ones
            theta, *_ = np.linalg.lstsq(X, y, rcond=None)
            gram_inverse = None
        else:
            theta, gram_inverse = solved
        residual = y - X @ theta
    rss = float(residual @ residual)
    r1 = 0.0
    if n > 3 and rss > 0:
        r1 = min(max(float(residual[1:] @ residual[:-1]) / rss, 0.0), 0.999)
    effective = max(n * (1.0 - r1) / (1.0 + r1), k + 1.0)
    s2 = rss / max(effective - k, 1.0)
    try:
        if gram_inverse is None:
            gram_inverse = np.diag(np.linalg.inv(X.T @ X))
        std = np.sqrt(np.maximum(gram_inverse * s2 * n / effective, 0.0))
    except np.linalg.LinAlgError:
        std = np.full(k, np.inf)
    return theta, std, math.sqrt(rss / max(n, 1))


#: two weighted regressors whose second leaves less than this share of its norm beside the
#: first are solved by ``numpy.linalg.lstsq`` (its rank decision) instead of in closed form
COLLINEAR = 1e-8


def _two_regressors(X: np.ndarray, y: np.ndarray):
    """``theta`` of ``min ||y - X theta||`` for two columns, and the diagonal of
    ``(X^T X)^-1``, from the QR factors of ``X = [a b]`` by Gram-Schmidt: ``r11 = ||a||``,
    ``q1 = a / r11``, ``r12 = q1.b``, ``r22 = ||b - r12 q1||``; ``theta = R^-1 Q^T y``
    refined once on its residual (which also undoes any error of ``r12``: ``R`` is
    triangular), and ``diag((R^T R)^-1) = (1/r11^2 + r12^2 / (r11 r22)^2, 1/r22^2)``.
    On the estimator's windows (a few hundred rows) a fraction of the cost of an SVD
    (``numpy.linalg.lstsq``) and ``inv(X^T X)``, within ``10 cond(X) eps`` of the exact
    solution as the SVD is, and its inverse Gram diagonal too, where ``inv(X^T X)`` loses
    ``cond(X)^2 eps`` (tests/test_detection.py); ``None`` where the columns are (nearly)
    collinear (:data:`COLLINEAR`)."""
    a, b = X[:, 0], X[:, 1]
    r11 = math.sqrt(float(a @ a))
    if not r11 > 0.0:
        return None
    q1 = a / r11
    r12 = float(q1 @ b)
    rest = b - r12 * q1
    r22 = math.sqrt(float(rest @ rest))
    if not r22 > COLLINEAR * math.hypot(r11, r12):
        return None
    q2 = rest / r22

    def solve(v):  # R^-1 Q^T v
        second = float(q2 @ v) / r22
        return np.array([(float(q1 @ v) - r12 * second) / r11, second])

    theta = solve(y)
    theta += solve(y - X @ theta)  # one step of refinement on the residual
    inverse = np.array([1.0 / r11 ** 2 + (r12 / (r11 * r22)) ** 2, 1.0 / r22 ** 2])
    return theta, inverse


def _median(values: np.ndarray) -> float:
    """``numpy.median`` of a finite 1-D array (the same value: the middle order statistic,
    or the mean of the two), by one partition without its generic machinery."""
    m = values.size
    k = m // 2
    if m == 0 or not np.isfinite(values).all():  # numpy's answer (NaN) and its warnings
        return float(np.median(values))
    if m % 2:
        return float(np.partition(values, k)[k])
    part = np.partition(values, (k - 1, k))
    return float((part[k - 1] + part[k]) / 2.0)


def _models(g_hat: np.ndarray, u_l: np.ndarray, t: np.ndarray, motion=0.0) -> dict:
    """Each kind's linear model of the table above as ``(regressors, target)``; ``motion``
    the operating point's own change since the window's start (a scheduled trim), which a
    stuck surface does not follow."""
    ones = np.ones((g_hat.size, 1))
    return {"stuck": (ones, g_hat + u_l + motion), "bias": (ones, g_hat),
            "drift": (np.column_stack([ones, t - t[0]]), g_hat), "ploe": (u_l[:, None], g_hat)}


class Classified(NamedTuple):
    """A window's kind, decided by :func:`classify_fault` from ``g_hat``, with what
    :func:`fault_parameters` needs for that kind's parameters: every kind's fit
    (``_fit``'s), the weights and the noise in their units, and the window's samples."""

    kind: str
    fits: dict
    w: np.ndarray | None
    noise_w: float
    moves: bool
    g_hat: np.ndarray
    u_l: np.ndarray
    t: np.ndarray | None
    motion: np.ndarray | float


def estimate_fault(g_hat: np.ndarray, u_l: np.ndarray, t: np.ndarray | None = None,
                   values: np.ndarray | None = None, motion=None,
                   before: float | None = None) -> FaultEstimate:
    """Fit every kind's model to ``g_hat`` (1-D, over the fault window, samples with the
    sliding lost already removed) against ``u_l`` and the times ``t`` (default the sample
    index) and classify, as the module says. ``values``, another reconstruction of the same
    samples (noisier per sample, without lag), gives the chosen kind's parameters instead;
    the kind and the weights are ``g_hat``'s. ``motion`` (per sample, default none): the
    change of the operating point's deflection since the window's start along a scheduled
    trajectory; the stuck value is then relative to the operating point at the start.
    ``before``: the reconstruction :data:`LOOKBACK` before the window's start (``None``:
    not known), for the drift's continuity. The two steps are :func:`classify_fault` and
    :func:`fault_parameters`."""
    return fault_parameters(classify_fault(g_hat, u_l, t, motion, before), values)


def classify_fault(g_hat: np.ndarray, u_l: np.ndarray, t: np.ndarray | None = None,
                   motion=None, before: float | None = None) -> Classified:
    """The kind of :func:`estimate_fault` (the same arguments but ``values``) without the
    parameters of the kind chosen: what a caller that needs only the kind computes."""
    g_hat = np.asarray(g_hat, float)
    u_l = np.asarray(u_l, float)
    motion = 0.0 if motion is None else np.asarray(motion, float)
    n = g_hat.size
    if n < 3:
        return Classified("unknown", {}, None, 0.0, False, g_hat, u_l, None, motion)
    t = np.arange(n, dtype=float) if t is None else np.asarray(t, float)
    # the reconstruction's error grows with the reconstructed input (relative weights),
    # above a floor: the model's, or the noise of g_hat (from its sample-to-sample steps),
    # so that noise does not choose the weights
    noise = 1.4826 * _median(np.abs(np.diff(g_hat))) / math.sqrt(2.0)
    w = 1.0 / np.hypot(max(RECONSTRUCTION_FLOOR, 3.0 * noise),
                       RECONSTRUCTION_RELATIVE * g_hat)
    moves = bool(np.std(u_l) > 1e-9)
    fits = {kind: _fit(X, y, w) for kind, (X, y) in _models(g_hat, u_l, t, motion).items()
            if moves or kind != "ploe"}
    # the misfit beyond the noise decides: a model that leaves only noise has none
    noise_w = noise * float(np.sqrt(np.mean(w * w)))
    continuous = True
    if before is not None and np.isfinite(before):
        # a ramp reaches the window's start from where it was LOOKBACK earlier, within the
        # reconstruction's error model (three of its standard deviations)
        (b, r), _, _ = fits["drift"]
        error = math.hypot(max(RECONSTRUCTION_FLOOR, 3.0 * noise), RECONSTRUCTION_RELATIVE * b)
        continuous = abs(b - before) <= 1.25 * abs(r) * LOOKBACK + 3.0 * error
    kind = _classify(fits, moves, float(t[-1] - t[0]), noise_w, continuous)
    return Classified(kind, fits, w, noise_w, moves, g_hat, u_l, t, motion)


def fault_parameters(classified: Classified, values: np.ndarray | None = None
                     ) -> FaultEstimate:
    """The estimate of the window :func:`classify_fault` classified: the chosen kind's
    parameters (from ``values``, as :func:`estimate_fault` says, when given)."""
    kind, w, noise_w = classified.kind, classified.w, classified.noise_w
    g_hat, u_l, t, motion = classified.g_hat, classified.u_l, classified.t, classified.motion
    n = g_hat.size
    if n < 3:  # too few samples to classify (classify_fault fitted nothing)
        return FaultEstimate("unknown", np.nan, np.inf, np.nan, np.inf, n)
    fits = dict(classified.fits)
    residuals = {k: fit[2] for k, fit in fits.items()}
    if kind in fits:  # the chosen kind's model, its parameters from the other reconstruction
        X, y = _models(g_hat if values is None else np.asarray(values, float), u_l, t,
                       motion)[kind]
        if values is not None:
            fits[kind] = _fit(X, y, w)
    if kind == "stuck":
        (f,), (f_std,), _ = fits["stuck"]
        # where the reconstruction of f drifts over the window (the loop winds the stuck
        # surface's command up and the vehicle leaves the trim that the linear model holds
        # at) so that a linearly growing model error leaves EVIDENCE times less squared
        # residual beyond the noise (one parameter more, not another kind: the sum of
        # squares), the stuck value is that of the window's start: its intercept
        (f0, _), (f0_std, _), trend_rms = _fit(np.column_stack([X, t - t[0]]), y, w)
        if EVIDENCE * _beyond(trend_rms, noise_w) ** 2 <= _beyond(fits["stuck"][2], noise_w) ** 2:
            f, f_std = f0, f0_std
        return FaultEstimate("stuck", 0.0, 0.0, float(f), float(f_std), n,
                             residuals=residuals)
    if kind == "bias":
        (b,), (b_std,), _ = fits["bias"]
        return FaultEstimate("bias", 1.0, 0.0, float(b), float(b_std), n, residuals=residuals)
    if kind == "drift":
        (b, r), (b_std, r_std), _ = fits["drift"]
        return FaultEstimate("drift", 1.0, 0.0, float(b), float(b_std), n, float(r),
                             float(r_std), residuals=residuals)
    if kind == "ploe":
        (a,), (a_std,), _ = fits["ploe"]
        return FaultEstimate("ploe", float(1.0 + a), float(a_std), 0.0, 0.0, n,
                             residuals=residuals)
    if classified.moves:  # the free fit, for what it tells
        (a, b), (a_std, b_std), _ = _fit(np.column_stack([u_l, np.ones(n)]), g_hat, w)
        return FaultEstimate("unknown", float(1.0 + a), float(a_std), float(b), float(b_std),
                             n, residuals=residuals)
    return FaultEstimate("unknown", np.nan, np.inf, float(np.mean(g_hat)), np.inf, n,
                         residuals=residuals)


def _beyond(rms: float, noise: float) -> float:
    """A fit's weighted RMS residual beyond the noise (at least :data:`NOISE_SHARE` of it)."""
    return math.sqrt(max(rms ** 2 - noise ** 2, (NOISE_SHARE * noise) ** 2))


def _classify(fits: dict, moves: bool, span: float, noise: float = 0.0,
              continuous: bool = True) -> str:
    """The kind whose residual every other kind exceeds :data:`EVIDENCE`-fold, or
    ``unknown``; drift has two parameters (it holds bias, and a ramp of the command can
    mimic a stuck surface), so it is a candidate only where it beats every one-parameter
    kind so, and where the reconstruction reached the window ``continuous``ly."""
    if not moves:  # without a moving command stuck, bias and PLOE leave the same residual
        return "unknown"
    rss = {k: _beyond(fits[k][2], noise) for k in ("stuck", "bias", "ploe", "drift")}
    (a,), _, _ = fits["ploe"]
    if not MIN_EFFECTIVENESS <= 1.0 + a < 1.0:
        rss["ploe"] = math.inf  # no loss, or so much that the surface is as good as stuck
    (b, r), _, _ = fits["drift"]
    rise = abs(r) * span
    singles = [k for k in ("stuck", "bias", "ploe") if np.isfinite(rss[k])]
    if not (all(rss[k] >= EVIDENCE * rss["drift"] for k in singles)
            and all(fits[k][2] >= EVIDENCE * fits["drift"][2] for k in singles)
            and rise >= abs(b) and continuous):
        # two parameters: only where no one-parameter kind comes near, beyond the noise and
        # in all (near the noise the two differ by chance), and where the ramp rises over
        # the window more than its offset at the start (else: a bias that the linear
        # model's slow error tilts)
        del rss["drift"]
    best = min(rss, key=rss.get)
    others = [v for k, v in rss.items() if k != best and not (best == "drift" and k == "bias")]
    return best if all(v >= EVIDENCE * rss[best] for v in others) else "unknown"
