"""What every run of a campaign shares: the designed closed loop, the FDI scheme and its
calibrated threshold, built once per campaign configuration and process.

The threshold is calibrated on fault-free runs drawn like the campaign's own (its
initial-state spread, uncertainty and mass dispersions and sensors) as runs ``2**32 + i``,
apart from every campaign run ``default_rng([seed, run])`` and with other noise seeds.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

from ..closed_loop import ClosedLoop, closed_loop
from ..detection.calibration import threshold_reference
from ..detection.decision import Threshold
from ..detection.scheme import FDIScheme, build_scheme
from ..errors import ConfigError
from ..models.hsv import HSVModel
from ..simulation import Simulator
from .config import CampaignConfig
from .draws import calibration_flights

__all__ = ["CampaignContext", "context", "prepare"]


@dataclass(frozen=True)
class CampaignContext:
    """The nominal closed loop, the scheme (with the campaign's threshold, when given) and
    the simulator that carries its observers."""

    loop: ClosedLoop  # an ExternalClosedLoop for a stepped plant
    scheme: FDIScheme
    simulator: Simulator  # an ExternalLoop for a stepped plant


@functools.lru_cache(maxsize=64)
def _digest(config: CampaignConfig) -> str:
    return config.digest()


_DESIGNS: dict = {}
_CONTEXTS: dict = {}
_THRESHOLDS: dict = {}


def _stepped_design(config: CampaignConfig) -> CampaignContext:
    """The context of a campaign on a stepped plant (a ``[plant]`` table), its sizes checked
    against the file's before any run."""
    from ..closed_loop import plant_loop

    loop = plant_loop(config.plant, config.controller, config.turbulence)
    plant = loop.model
    n, m, p = loop.linear.A.shape[0], loop.linear.B.shape[1], loop.linear.C.shape[0]
    if len(config.initial_state_std) != n:
        raise ConfigError(f"[dispersion] initial_state_std has {len(config.initial_state_std)} "
                          f"entries; {plant.name} has {n} states ({', '.join(plant.state_names)})")
    if max(config.actuators) > m:
        raise ConfigError(f"[faults] actuators: {plant.name} has {m} inputs "
                          f"({', '.join(plant.input_names)}), numbered 1-{m}")
    try:
        config.sensors.check(p, config.duration)
    except ValueError as exc:
        raise ConfigError(f"[sensors] {exc} ({plant.name} has {p} outputs)") from None
    scheme = build_scheme(loop.linear, sigma=config.sigma, layer_gain=config.layer_gain,
                          sensors=config.sensors, position_limit=loop.position_limit,
                          multiple_faults=config.multiple_faults,
                          known_nonlinearity=False)  # the observers know the linearisation
    return CampaignContext(loop, scheme, scheme.simulator_for(loop))


def _design(config: CampaignConfig) -> CampaignContext:
    key = _digest(config)
    if key not in _DESIGNS and config.stepped:
        _DESIGNS[key] = _stepped_design(config)
    if key not in _DESIGNS:
        model = HSVModel.build(config.vehicle, config.aero)
        if config.trajectory is not None:
            for dm in config.mach_offset:
                for dh in config.altitude_offset:
                    config.trajectory.shifted(dm, dh).check(model.aero,
                                                            model.condition.atmosphere)
        loop = closed_loop(model)
        if config.scheduled:
            from ..schedule import scheduled_scheme_for

            scheme = scheduled_scheme_for(
                model, config.trajectory, config.duration, sensors=config.sensors,
                multiple_faults=config.multiple_faults, mach_offset=config.mach_offset,
                altitude_offset=config.altitude_offset, sigma=config.sigma,
                layer_gain=config.layer_gain)
        else:
            scheme = build_scheme(loop.linear, sigma=config.sigma,
                                  layer_gain=config.layer_gain, sensors=config.sensors,
                                  position_limit=loop.position_limit,
                                  multiple_faults=config.multiple_faults,
                                  known_nonlinearity=config.known_nonlinearity)
        _DESIGNS[key] = CampaignContext(loop, scheme, scheme.simulator_for(loop))
    return _DESIGNS[key]


def context(config: CampaignConfig, threshold: Threshold | None = None) -> CampaignContext:
    """The shared objects of ``config`` in this process (the scheme carries ``threshold``)."""
    key = (_digest(config), None if threshold is None else (
        threshold.level, threshold.reference, threshold.scale, threshold.command_gain,
        threshold.command_levels))
    if key not in _CONTEXTS:
        base = _design(config)
        _CONTEXTS[key] = base if threshold is None else replace(
            base, scheme=replace(base.scheme, threshold=threshold))
    return _CONTEXTS[key]


def prepare(config: CampaignConfig) -> Threshold:
    """Design the observers and calibrate the threshold on the campaign's fault-free
    calibration runs (:func:`~smofdi.campaigns.draws.calibration_draws`). Deterministic, so
    it is computed once per configuration and process."""
    key = _digest(config)
    if key not in _THRESHOLDS:
        shared = context(config)
        results = calibration_flights(config, shared.simulator)
        _THRESHOLDS[key] = shared.scheme.calibrate(
            results, false_alarm_rate=config.false_alarm_rate, margin=config.margin,
            reference=threshold_reference(shared.loop)).threshold
    return _THRESHOLDS[key]
