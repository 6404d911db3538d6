"""Isolation by a bank of observers, each with one actuator column as its unknown input.

With the fault on actuator ``i``, observer ``i`` explains the injection with its own column,
so its unmatched residual ``||(I - E2 W) nu||`` stays small while the others' grow. The
isolated actuator is the observer with the smallest mean unmatched residual over a window
after the alarm; the confidence is ``1 - r_min / r_second``. Actuators whose residuals are
within a factor ``ambiguity`` of the smallest form the candidate set (two surfaces with the
same effect, such as the winged-cone's two half-rudders, cannot be told apart by any
observer and always appear together).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .residuals import moving_mean, unmatched_injection, unmatched_residual

__all__ = ["Isolation", "isolate"]


@dataclass(frozen=True)
class Isolation:
    actuator: int | None
    confidence: float
    candidates: tuple[int, ...]
    residuals: dict[int, float]

    def to_dict(self) -> dict:
        return {"actuator": self.actuator, "confidence": self.confidence,
                "candidates": list(self.candidates),
                "residuals": {str(k): v for k, v in self.residuals.items()}}


def isolate(t: np.ndarray, results: dict[int, object], designs: dict[int, object],
            start: float, window: float, ambiguity: float = 1.5,
            smoothing: float | None = None) -> Isolation:
    """Isolate from the bank's observer results (keyed by actuator number).

    With ``smoothing`` [s] (noisy sensors) each observer's unmatched injection vector is
    first averaged over that trailing window (:func:`~smofdi.detection.residuals.moving_mean`),
    channel by channel, before its norm: white measurement noise then averages out, while
    the norm of the raw vector would add it up (the same reason as the ``whitened``
    detection residual's)."""
    inside = (t >= start) & (t <= start + window)
    if not np.any(inside):
        return Isolation(None, 0.0, (), {})
    if smoothing is None:
        scores = {i: float(np.mean(unmatched_residual(results[i], designs[i], inside)))
                  for i in results}
    else:
        # the trailing means over the window need the samples from one smoothing window
        # before its first one on: the slice from there (a mean over its own samples, the
        # same terms as over the whole record)
        first = int(np.argmax(inside))
        lo = int(np.searchsorted(t, t[first] - smoothing, side="left"))
        hi = first + int(np.count_nonzero(inside))
        span, t_span = slice(lo, hi), t[lo:hi]
        scores = {}
        for i in results:
            vector = moving_mean(t_span, unmatched_injection(results[i], designs[i], span),
                                 smoothing)
            scores[i] = float(np.mean(np.linalg.norm(vector[first - lo:], axis=1)))
    ranked = sorted(scores, key=scores.get)
    best = ranked[0]
    r_min = scores[best]
    confidence = 1.0 - r_min / scores[ranked[1]] if len(ranked) > 1 and scores[ranked[1]] > 0 \
        else 1.0
    candidates = tuple(sorted(i for i in ranked if scores[i] <= ambiguity * r_min + 1e-15))
    return Isolation(best, float(confidence), candidates, scores)
