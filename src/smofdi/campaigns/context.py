"""What every run of a campaign shares: the designed closed loop, the FDI scheme and its
calibrated threshold, built once per campaign configuration and process.

The threshold is calibrated on fault-free runs whose draws use
``default_rng([seed, 2**32])``, apart from every campaign run's ``default_rng([seed, run])``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np

from ..closed_loop import ClosedLoop, closed_loop
from ..detection.calibration import calibrated_scheme
from ..detection.decision import Threshold
from ..detection.scheme import FDIScheme, build_scheme
from ..models.hsv import HSVModel
from ..simulation import Simulator, Uncertainty
from .config import CampaignConfig

__all__ = ["CampaignContext", "context", "prepare", "nominal_uncertainty"]


@dataclass(frozen=True)
class CampaignContext:
    """The nominal closed loop, the scheme (with the campaign's threshold, when given) and
    the simulator that carries its observers."""

    loop: ClosedLoop
    scheme: FDIScheme
    simulator: Simulator


@functools.lru_cache(maxsize=64)
def _digest(config: CampaignConfig) -> str:
    return config.digest()


_DESIGNS: dict = {}
_CONTEXTS: dict = {}
_THRESHOLDS: dict = {}


def _design(config: CampaignConfig) -> CampaignContext:
    key = _digest(config)
    if key not in _DESIGNS:
        loop = closed_loop(HSVModel.build(config.vehicle, config.aero))
        scheme = build_scheme(loop.linear, sigma=config.sigma)
        _DESIGNS[key] = CampaignContext(loop, scheme, loop.simulator(observers=scheme.observers()))
    return _DESIGNS[key]


def context(config: CampaignConfig, threshold: Threshold | None = None) -> CampaignContext:
    """The shared objects of ``config`` in this process (the scheme carries ``threshold``)."""
    key = (_digest(config), None if threshold is None else (threshold.level,
                                                             threshold.reference))
    if key not in _CONTEXTS:
        base = _design(config)
        _CONTEXTS[key] = base if threshold is None else replace(
            base, scheme=replace(base.scheme, threshold=threshold))
    return _CONTEXTS[key]


def nominal_uncertainty(config: CampaignConfig) -> Uncertainty:
    """The campaign's uncertainty at the middle of its amplitude range (for calibration)."""
    return Uncertainty((float(np.mean(config.eta_amplitude)),), (1.0,), (0.0,))


def prepare(config: CampaignConfig) -> Threshold:
    """Design the observers and calibrate the threshold on fault-free runs. Deterministic,
    so it is computed once per configuration and process."""
    key = _digest(config)
    if key not in _THRESHOLDS:
        shared = context(config)
        calibrated, _ = calibrated_scheme(
            shared.loop, runs=config.calibration_runs, rng=np.random.default_rng([config.seed,
                                                                                  2**32]),
            maneuver=config.maneuver, duration=config.duration, dt=config.dt,
            false_alarm_rate=config.false_alarm_rate, margin=config.margin,
            scheme=shared.scheme, uncertainty=nominal_uncertainty(config))
        _THRESHOLDS[key] = calibrated.threshold
    return _THRESHOLDS[key]
