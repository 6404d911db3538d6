"""Fault estimation: stuck value and remaining effectiveness from the reconstruction.

With the fault on actuator ``i`` the reconstruction follows ``g_i = (lambda_i - 1) u_c,i + f_i``
(eq. (9)); least squares of ``g_hat_i`` on ``[u_c,i, 1]`` over a window gives
``lambda_hat = 1 + a`` and ``f_hat = b`` with their standard errors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FaultEstimate", "estimate_fault"]


@dataclass(frozen=True)
class FaultEstimate:
    """``kind`` is ``stuck``, ``ploe``, ``bias`` or ``unknown``; ``lam`` the remaining
    effectiveness, ``offset`` the stuck value / bias [rad] (deviation from trim), each with a
    standard error; ``samples`` the points used."""

    kind: str
    lam: float
    lam_std: float
    offset: float
    offset_std: float
    samples: int

    def to_dict(self) -> dict:
        return {"kind": self.kind, "lambda": self.lam, "lambda_std": self.lam_std,
                "stuck_value": self.offset if self.kind == "stuck" else None,
                "offset": self.offset, "offset_std": self.offset_std, "samples": self.samples}


def estimate_fault(g_hat: np.ndarray, u_c: np.ndarray) -> FaultEstimate:
    """Fit ``g_hat = a u_c + b`` (1-D arrays over the estimation window) and classify.

    Classification, with ``s`` the standard errors and ``A = rms(a u_c)`` the size of the
    command-proportional part: ``stuck`` when ``lambda_hat`` is within ``max(0.15, 3 s)`` of 0
    and more than ``3 s`` from 1 (an interval holding both 0 and 1 tells nothing);
    ``ploe`` when ``lambda_hat`` lies in (0, 1), clear of 1 by ``3 s``, and ``|b| <= 0.25 A``;
    ``bias`` when ``lambda_hat`` is within ``max(0.1, 3 s)`` of 1 and ``b`` is significant;
    ``unknown`` otherwise (including a command too flat to separate ``a`` from ``b``).
    """
    g_hat = np.asarray(g_hat, float)
    u_c = np.asarray(u_c, float)
    n = g_hat.size
    if n < 3:
        return FaultEstimate("unknown", np.nan, np.inf, np.nan, np.inf, n)
    X = np.column_stack([u_c, np.ones(n)])
    if np.std(u_c) <= 1e-9 or np.linalg.cond(X) > 1e8:  # lambda and f cannot be separated
        return FaultEstimate("unknown", np.nan, np.inf, float(np.mean(g_hat)), np.inf, n)
    coef, *_ = np.linalg.lstsq(X, g_hat, rcond=None)
    residual = g_hat - X @ coef
    dof = max(n - 2, 1)
    s2 = float(residual @ residual) / dof
    try:
        cov = s2 * np.linalg.inv(X.T @ X)
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        std = np.array([np.inf, np.inf])
    a, b = coef
    lam, offset = 1.0 + a, b
    lam_std, offset_std = float(std[0]), float(std[1])
    proportional = float(np.sqrt(np.mean((a * u_c) ** 2)))
    if not np.isfinite(lam_std) or lam_std > 0.5:
        kind = "unknown"
    elif abs(lam) <= max(0.15, 3 * lam_std) and abs(lam - 1.0) > 3 * lam_std:
        kind = "stuck"  # lambda = 0 within the interval, and 1 (a healthy gain) outside it
    elif 0.0 < lam < 1.0 and abs(offset) <= 0.25 * proportional and 1.0 - lam > 3 * lam_std:
        kind = "ploe"
    elif abs(lam - 1.0) <= max(0.1, 3 * lam_std) and abs(offset) > 3 * offset_std:
        kind = "bias"
    else:
        kind = "unknown"
    return FaultEstimate(kind, float(lam), lam_std, float(offset), offset_std, n)
