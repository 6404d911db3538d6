"""Detection on JSBSim aircraft: the shipped cases (``smofdi aircraft --out DIR``).

For each aircraft (the F-16 at 10,000 ft and 400 kt, the 737 at 30,000 ft and Mach 0.78, the
X-15 at 50,000 ft and Mach 3 with its rocket running, trimmed on JSBSim's derivatives):
its JSBSim trim and linearisation, smofdi's LQR, the scheme designed for the flight
computer's frame rate, the threshold calibrated on fault-free flights from random initial
deviations with the sensors' noise (and JSBSim's turbulence, when asked), then

* false alarms on other fault-free flights (other initial deviations, noise and turbulence
  seeds);
* on each surface: stuck at +/- 2 deg from trim, a +2 deg bias (no manoeuvre), and a 50 %
  PLOE under doublets (a PLOE of a surface that does not move produces no fault signal),
  each from 10 s in a 30 s flight. The doublets are the HSV's alpha/beta ones
  (``smofdi.simulation.scenario.MANEUVERS["doublet"]``) times ``doublet_scale`` = 4: 2 deg
  of alpha and 1.2 deg of beta, 0.5 s each way (the HSV's size moves a 737's surfaces by
  a few hundredths of a degree), with bank-angle doublets of ``bank_doublet`` = 8 deg at
  the alpha ones' times, so that each surface is moved on purpose (see :func:`doublets`);

and a Fig. 4-style figure of the stuck elevator. Everything is written to ``DIR``:
``aircraft.json``, ``aircraft.md`` and the figures.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .datafiles import json_text, shipped_names
from .detection.calibration import calibrated_scheme, random_initial_state
from .faults import PLOE, Bias, Stuck
from .simulation import Scenario, Sensors, Uncertainty
from .simulation.scenario import MANEUVERS, Maneuver, ManeuverComponent

__all__ = ["CaseSettings", "run_aircraft", "doublets", "AIRCRAFT"]

#: the shipped aircraft of the cases (``data/aircraft``)
AIRCRAFT = tuple(shipped_names("aircraft"))
ONSET = 10.0


@dataclass(frozen=True)
class CaseSettings:
    """Flights of 30 s at 100 Hz; ``calibration_runs`` and ``fault_free_runs`` fault-free
    flights; ``turbulence`` JSBSim's Milspec severity (0 none, 3 light); ``seed``;
    ``doublet_scale`` the PLOE cases' alpha/beta doublets over the HSV's; ``bank_doublet``
    [deg] their bank-angle doublets (0: none)."""

    duration: float = 30.0
    frame_rate: float = 100.0
    calibration_runs: int = 20
    fault_free_runs: int = 50
    turbulence: int = 0
    seed: int = 2022
    doublet_scale: float = 4.0
    bank_doublet: float = 8.0


def _faults(inputs: tuple[str, ...]):
    deg = math.radians(2.0)
    for i, name in enumerate(inputs):
        a = i + 1
        yield name, "stuck +2 deg", Stuck(a, ONSET, math.inf, value=deg), "none"
        yield name, "stuck -2 deg", Stuck(a, ONSET, math.inf, value=-deg), "none"
        yield name, "bias +2 deg", Bias(a, ONSET, math.inf, value=deg), "none"
        yield name, "PLOE 50 %, doublets", PLOE(a, ONSET, math.inf, effectiveness=0.5), \
            "doublet"


def doublets(settings: CaseSettings) -> Maneuver:
    """The PLOE cases' manoeuvre: the HSV's alpha/beta doublets times ``doublet_scale``, and
    bank-angle doublets of ``bank_doublet`` at the alpha doublets' times.

    The bank doublets move the aileron on purpose. Under turbulence the LQR answers the roll
    gusts' moment, which acts along the aileron's own column of ``B``, with the aileron:
    ``u ~ -d / b`` for a disturbance ``d``, so the reconstruction ``g_hat = d / b + (lambda -
    1) u ~ -u`` whatever ``lambda``. A PLOE then shows only in the part of the command that
    answers no disturbance. A 50 % aileron PLOE on the F-16 in light turbulence, over four
    seeds, reached 0.79-1.0 of the command-correlation test's level with the alpha/beta
    doublets alone (not detected), 0.62-0.77 with 2 deg bank doublets added, and 2.0-2.2
    with 8 deg (found 1.5 s after onset, no false alarm in 50 flights)."""
    base = MANEUVERS["doublet"].scaled(settings.doublet_scale)
    if settings.bank_doublet <= 0:
        return base
    starts = sorted({c.start for c in base.components if c.state == "alpha"})
    bank = math.radians(settings.bank_doublet)
    return Maneuver(f"{base.name} + bank {settings.bank_doublet:g} deg", base.components
                    + tuple(ManeuverComponent("doublet", "phi", bank, start=t0, width=0.5)
                            for t0 in starts))


def run_aircraft(name: str, settings: CaseSettings, out: Path | None = None) -> dict:
    """The cases of one aircraft (see the module); with ``out`` its figure is written there."""
    from .closed_loop import plant_loop

    started = time.perf_counter()
    loop = plant_loop(f"jsbsim:{name}", "lqr", settings.turbulence)
    plant = loop.model
    h = loop.linear.D.shape[1]
    uncertainty = Uncertainty.none(h)
    sensors = Sensors(noise_std=plant.noise_std, frame_rate=settings.frame_rate)
    calibration, flights = (np.random.default_rng(s) for s in
                            np.random.SeedSequence(settings.seed).spawn(2))
    doublet = doublets(settings)
    # calibrated on flights with and without the doublets, alternately, as the false alarms
    # are counted: the doublets show the linear model's mismatch, and the flights without
    # them the small-signal gain the command-correlation test fits
    scheme, simulator = calibrated_scheme(
        loop, runs=settings.calibration_runs, rng=calibration, duration=settings.duration,
        uncertainty=uncertainty, sensors=sensors, spread=loop.spread,
        maneuver=(doublet, "none"))

    def scenario(faults=(), maneuver="none"):
        return Scenario(duration=settings.duration, dt=1.0 / settings.frame_rate,
                        faults=faults, maneuver=maneuver, uncertainty=uncertainty,
                        sensors=sensors, seed=int(flights.integers(2 ** 31)),
                        initial_state=random_initial_state(flights, loop.spread))

    false_alarms = {"none": 0, "doublet": 0}
    for k in range(settings.fault_free_runs):
        flown = "doublet" if k % 2 else "none"
        diagnosis = scheme.diagnose(simulator.run(scenario((), doublet if k % 2 else "none")))
        false_alarms[flown] += bool(diagnosis.detected)
    cases = []
    for surface, label, fault, maneuver in _faults(plant.input_names):
        result = simulator.run(scenario((fault,), doublet if maneuver == "doublet" else "none"))
        diagnosis = scheme.diagnose(result)
        isolated = [plant.input_names[a - 1] for a in diagnosis.isolated_actuators]
        delay = diagnosis.detection_time - ONSET if diagnosis.detected else None
        cases.append({
            "surface": surface, "fault": label, "maneuver": maneuver,
            "status": result.status.value, "t_end": float(result.t[-1]),
            "detected": bool(diagnosis.detected and delay is not None and delay >= 0),
            "delay_s": delay, "isolated": isolated,
            "correct": isolated == [surface],
            "kind": diagnosis.to_dict((fault,)).get("fault_kind"),
        })
        if out is not None and surface == "elevator" and label == "stuck +2 deg":
            from .plots import figure_plant_run

            figure_plant_run(result, diagnosis, out / f"{name}_stuck_elevator.png",
                             title=f"{plant.aircraft.description}: elevator stuck 2 deg from "
                                   f"trim at {ONSET:g} s (noise, {settings.frame_rate:g} Hz"
                                   + (f", turbulence {settings.turbulence}"
                                      if settings.turbulence else "") + ")",
                             units=plant.state_units)
    return {
        "aircraft": name, "description": plant.aircraft.description,
        "trim": {"x": loop.trim.x.tolist(), "u": loop.trim.u.tolist(),
                 "residual": loop.trim.residual},
        "state_names": list(plant.state_names), "input_names": list(plant.input_names),
        "noise_std": list(plant.noise_std), "frame_rate": settings.frame_rate,
        "turbulence": settings.turbulence,
        "threshold": scheme.threshold.level,
        "fault_free_runs": settings.fault_free_runs,
        "false_alarms": sum(false_alarms.values()),
        "false_alarms_by_maneuver": false_alarms,
        "cases": cases,
        "seconds": time.perf_counter() - started,
    }


def _markdown(reports: list[dict], settings: CaseSettings) -> str:
    lines = ["# Fault detection on JSBSim aircraft", "",
             f"Flights of {settings.duration:g} s, the flight computer at "
             f"{settings.frame_rate:g} Hz, smofdi's LQR on JSBSim's linearisation, sensor "
             f"noise per sample of 0.5 ft/s on the airspeed, 1e-3 rad on the angles and "
             f"2e-4 rad/s on the rates, "
             + ("no turbulence" if not settings.turbulence else
                f"JSBSim's Milspec turbulence at severity {settings.turbulence}")
             + f"; faults from {ONSET:g} s; the PLOE cases under alpha/beta doublets of "
             f"{0.5 * settings.doublet_scale:g} and {0.3 * settings.doublet_scale:g} deg"
             + (f" and bank doublets of {settings.bank_doublet:g} deg"
                if settings.bank_doublet > 0 else "") + "; "
             f"threshold calibrated on "
             f"{settings.calibration_runs} fault-free flights, half of them with those "
             f"doublets, false alarms counted on {settings.fault_free_runs} others, half "
             f"with them. Delays "
             f"in s after the onset; '-' not detected. Seed {settings.seed}; "
             f"`smofdi aircraft --out DIR` reproduces it.", ""]
    for r in reports:
        lines += [f"## {r['description']}", "",
                  f"False alarms: {r['false_alarms']} of {r['fault_free_runs']} fault-free "
                  f"flights (half of them with the doublets: "
                  f"{r['false_alarms_by_maneuver']['doublet']} there). Trim residual "
                  f"{r['trim']['residual']:.2g}.", "",
                  "| surface | fault | manoeuvre | detected after [s] | isolated to | run |",
                  "|---|---|---|---|---|---|"]
        for c in r["cases"]:
            delay = f"{c['delay_s']:.2f}" if c["detected"] else "-"
            isolated = ", ".join(c["isolated"]) or "-"
            lines.append(f"| {c['surface']} | {c['fault']} | {c['maneuver']} | {delay} | "
                         f"{isolated} | {c['status']} at {c['t_end']:.1f} s |")
        lines += ["", f"![{r['aircraft']} stuck elevator]({r['aircraft']}_stuck_elevator.png)",
                  "", "*The elevator stuck 2 deg from trim: the states and their estimates, "
                  "the residual crossing its threshold, the surfaces' commands and the "
                  "applied deflections.*", ""]
    return "\n".join(lines)


def write_aircraft(out: Path, names=AIRCRAFT, settings: CaseSettings = CaseSettings()) -> list:
    """Run the cases of ``names`` into ``out`` (``aircraft.json``, ``aircraft.md``, figures)."""
    out.mkdir(parents=True, exist_ok=True)
    reports = [run_aircraft(name, settings, out) for name in names]
    (out / "aircraft.json").write_text(json_text({"settings": settings.__dict__,
                                                  "aircraft": reports}))
    (out / "aircraft.md").write_text(_markdown(reports, settings))
    return reports


