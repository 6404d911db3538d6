"""The random draws of one campaign run and the scenario and plant they make.

Each run is a pure function of the campaign file and its run number: its draws come from
``numpy.random.default_rng([seed, run])``, so any worker can compute any run.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from ..faults import FAULT_KINDS, PLOE, HardOver
from ..simulation import Scenario, Simulator, Uncertainty
from .config import CampaignConfig

__all__ = ["draw_run", "calibration_draws", "calibration_flights", "scenario_for",
           "simulator_for", "CALIBRATION_RUNS"]

#: calibration run ``i`` is drawn as run ``CALIBRATION_RUNS + i``: apart from every campaign
#: run (numbered below 2**32), with its own noise seed
CALIBRATION_RUNS = 2**32


def draw_run(config: CampaignConfig, run: int, fault_free: bool = False) -> dict:
    """The parameters of run ``run``: fault, onset, initial state, dispersions, noise seed."""
    rng = np.random.default_rng([config.seed, run])
    spec: dict = {"run": run, "kind": "none", "actuator": 0, "size": np.nan, "onset": np.nan,
                  "kind2": "none", "actuator2": 0, "size2": np.nan, "onset2": np.nan}

    def fault(actuators):
        kind = config.kinds[rng.integers(len(config.kinds))]
        values = {"stuck": config.stuck_values, "ploe": config.ploe_effectiveness,
                  "bias": config.bias_values, "hardover": config.hardover_directions}[kind]
        return kind, int(actuators[rng.integers(len(actuators))]), \
            float(values[rng.integers(len(values))])

    if rng.random() >= config.fault_free_fraction and not fault_free:
        kind, actuator, size = fault(config.actuators)
        onset = (rng.uniform(*config.onset[:2]) if config.onset_range
                 else config.onset[rng.integers(len(config.onset))])
        spec.update(kind=kind, actuator=actuator, size=size, onset=float(onset))
        if config.second_fault_gap is not None:  # on another actuator
            kind2, actuator2, size2 = fault([a for a in config.actuators if a != actuator])
            spec.update(kind2=kind2, actuator2=actuator2, size2=size2,
                        onset2=float(onset + config.second_fault_gap))
    spread = np.array(config.initial_state_std)
    x0 = rng.normal(0.0, 1.0, spread.size) * spread
    spec.update({f"x0_{j}": float(v) for j, v in enumerate(x0)})
    spec["eta_amplitude"] = float(rng.uniform(*config.eta_amplitude))
    spec["mass_scale"] = float(rng.uniform(*config.mass_scale))
    spec["noise_seed"] = int(rng.integers(2**31))
    if config.trajectory is not None:  # drawn last: the other draws stay those of no trajectory
        spec["mach_offset"] = float(rng.uniform(*config.mach_offset))
        spec["altitude_offset"] = float(rng.uniform(*config.altitude_offset))
    return spec


def calibration_draws(config: CampaignConfig) -> list[dict]:
    """The fault-free runs that calibrate the campaign's threshold: the campaign's own
    dispersions (initial state, uncertainty, mass) and sensors, other noise seeds."""
    return [draw_run(config, CALIBRATION_RUNS + i, fault_free=True)
            for i in range(config.calibration_runs)]


def scenario_for(config: CampaignConfig, spec: dict, channels: int = 1,
                 estimates: bool = True) -> Scenario:
    """The scenario of a drawn run; ``channels`` the uncertainty channels of a stepped
    plant's design (it flies with its own disturbances, none of the scenario's);
    ``estimates``: the observers' state estimates recorded (a row needs only what the
    diagnosis reads, a figure of the run needs them)."""
    faults = []
    second = spec.get("kind2", "none") not in (None, "none")
    for suffix in ("", "2") if second else ("",):
        kind = spec["kind" + suffix]
        if kind == "none":
            continue
        start = spec["onset" + suffix]
        # with a second fault both last to the end (the first still acts when it starts)
        end = config.duration if second else min(start + config.fault_duration,
                                                  config.duration)
        actuator, size = int(spec["actuator" + suffix]), spec["size" + suffix]
        if kind == "ploe":
            faults.append(PLOE(actuator, start, end, effectiveness=size))
        elif kind == "hardover":
            faults.append(HardOver(actuator, start, end, direction=int(size)))
        else:
            faults.append(FAULT_KINDS[kind](actuator, start, end, value=size))
    faults = tuple(faults)
    trajectory = config.trajectory
    if trajectory is not None:
        trajectory = trajectory.shifted(spec.get("mach_offset", 0.0),
                                        spec.get("altitude_offset", 0.0))
    return Scenario(duration=config.duration, dt=config.dt, faults=faults, trajectory=trajectory,
                    initial_state=tuple(spec[f"x0_{j}"]
                                        for j in range(len(config.initial_state_std))),
                    uncertainty=Uncertainty.none(channels) if config.stepped else
                    Uncertainty((spec["eta_amplitude"],), (1.0,), (0.0,)),
                    sensors=config.sensors, seed=spec["noise_seed"],
                    maneuver=config.maneuver, record_every=1, label=f"run {spec['run']}",
                    record_estimates=estimates)


def simulator_for(spec: dict, nominal: Simulator) -> Simulator:
    """The plant of a drawn run: the nominal one, or with its mass dispersed (the controller
    and the observers stay nominal)."""
    if spec["mass_scale"] == 1.0:
        return nominal
    model = nominal.model
    vehicle = replace(model.vehicle, mass=model.vehicle.mass * spec["mass_scale"])
    return nominal.with_model(model.with_vehicle(vehicle))


def calibration_flights(config: CampaignConfig, nominal: Simulator,
                        workers: int | None = None) -> list:
    """The results of the campaign's fault-free calibration runs
    (:func:`calibration_draws`), each flown on its own dispersed plant around ``nominal``
    (which carries the observers), on ``workers`` threads (default: all cores)."""
    channels = nominal.packed.h

    def fly(spec):
        return simulator_for(spec, nominal).run(scenario_for(config, spec, channels))

    if config.stepped:  # one plant instance: one flight after another
        return [fly(spec) for spec in calibration_draws(config)]
    with ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        return list(pool.map(fly, calibration_draws(config)))
