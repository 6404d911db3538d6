"""The Section 4 experiments of the paper, run on two models side by side.

* ``own``: the project's nonlinear HSV (winged-cone data), its design recomputed from the
  method: trim, linearisation, LQR, SMO detector and isolation bank, calibrated threshold.
* ``paper-linear``: the printed linear model of eq. (27), with an LQR recomputed (the
  published gain does not stabilise it) and SMOs for the unknown-input choices the
  conditions allow.

* ``own-sensors``: the project's model measured as a flight computer does
  (:data:`PAPER_SENSORS`: white noise of 2e-4 rad/s on the rates and 1e-3 rad on alpha,
  sampled at 100 Hz) with every observer run as a discrete-time update at that frame rate,
  designed and calibrated for it.

All run the paper's fault cases: no fault, stuck 0.006 rad on each input over 5-10 s, and
PLOE of 20/40/60/80 % on input 2 over 5-10 s, plus the same PLOE cases under excitation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from ..closed_loop import ClosedLoop, closed_loop
from ..design.lqr import design_lqr
from ..detection.calibration import calibrate, calibration_scenarios
from ..detection.scheme import DetectorSettings, FDIScheme, build_detectors, build_scheme
from ..faults import PLOE, Stuck
from ..models.linear_system import load_linear_system
from ..simulation import LinearLoop, Scenario, Sensors

__all__ = ["CASES", "Case", "ModelStudy", "run_study", "PAPER_INITIAL_STATE",
           "ESTIMATION_INITIAL_STATE", "PAPER_SENSORS"]

#: Initial deviation of the paper runs: the measured states (rates, alpha) perturbed, the
#: unmeasured ones (beta, gamma_v) at trim, where the observers start.
PAPER_INITIAL_STATE = (0.01, -0.01, 0.01, 0.005, 0.0, 0.0)
#: The state-estimation case (Fig. 2) starts the unmeasured beta and gamma_v 0.005 rad away
#: from where the observers start, so that it shows their estimates converging.
ESTIMATION_INITIAL_STATE = (0.01, -0.01, 0.01, 0.005, 0.005, 0.005)
#: The sensors of the noisy study: white noise per sample of 2e-4 rad/s on each rate and
#: 1e-3 rad on alpha, sampled at 100 Hz, observers run by frames.
PAPER_SENSORS = Sensors(noise_std=(2e-4, 2e-4, 2e-4, 1e-3), frame_rate=100.0)
#: seed of the noise of the studied flights (the calibration's come from its own draws)
CASE_NOISE_SEED = 3059


@dataclass(frozen=True)
class Case:
    key: str
    figure: str | None
    title: str
    faults: tuple
    maneuver: str = "none"
    initial_state: tuple = PAPER_INITIAL_STATE


def _cases() -> list[Case]:
    cases = [Case("no_fault", "fig02_state_estimation", "State estimation without faults", (),
                  initial_state=ESTIMATION_INITIAL_STATE)]
    for i in (1, 2, 3, 4):
        cases.append(Case(f"stuck_{i}", f"fig0{3 + i}_stuck_input{i}",
                          f"Stuck fault 0.006 rad on input {i}, 5-10 s",
                          (Stuck(i, 5.0, 10.0, value=0.006),)))
    for k, loss in enumerate((20, 40, 60, 80)):
        lam = round(1.0 - loss / 100.0, 2)
        cases.append(Case(f"ploe_{loss}", f"fig{9 + k:02d}_ploe{loss}_input2",
                          f"{loss} % PLOE on input 2 (lambda = {lam}), 5-10 s",
                          (PLOE(2, 5.0, 10.0, effectiveness=lam),)))
    for maneuver in ("sines", "doublet"):
        for loss in (20, 40, 60, 80):
            lam = round(1.0 - loss / 100.0, 2)
            cases.append(Case(f"ploe_{loss}_{maneuver}", None,
                              f"{loss} % PLOE on input 2 with the {maneuver} manoeuvre",
                              (PLOE(2, 5.0, 10.0, effectiveness=lam),), maneuver))
    return cases


CASES = _cases()


@dataclass
class ModelStudy:
    """Everything one model's study produced."""

    name: str
    description: str
    schemes: dict = field(default_factory=dict)  # maneuver -> calibrated FDIScheme
    runners: dict = field(default_factory=dict)  # maneuver -> Simulator / LinearLoop
    results: dict = field(default_factory=dict)  # case key -> SimulationResult
    diagnoses: dict = field(default_factory=dict)  # case key -> Diagnosis
    baselines: dict = field(default_factory=dict)  # name -> calibrated ResidualDetector
    baseline_diagnoses: dict = field(default_factory=dict)  # case key -> {name: Diagnosis}
    loop: ClosedLoop | None = None
    linear: object = None
    lqr: object = None
    notes: list = field(default_factory=list)
    sensors: Sensors | None = None

    def table(self) -> dict:
        """Machine-readable detection results per case."""
        rows = {}
        for case in CASES:
            if case.key not in self.results:
                continue
            result, diagnosis = self.results[case.key], self.diagnoses[case.key]
            metrics = diagnosis.metrics(case.faults)
            deviation = result.x_deviation if result.t.size else np.zeros((1, 6))
            rows[case.key] = {
                "title": case.title,
                "maneuver": case.maneuver,
                "status": result.status.value,
                "t_end": result.t_end,
                "max_state_deviation": np.max(np.abs(deviation), axis=0).tolist(),
                "delay": metrics.delay,
                "missed": metrics.missed,
                "correct_isolation": metrics.correct_isolation,
                "estimate_error": metrics.estimate_error,
                **diagnosis.to_dict(case.faults),
            }
        return rows


def _run_cases(study: ModelStudy, duration: float, dt: float, tick) -> None:
    for case in CASES:
        if case.maneuver not in study.schemes:
            continue
        runner = study.runners[case.maneuver]
        scenario = Scenario(duration=duration, dt=dt, faults=case.faults,
                            initial_state=case.initial_state, maneuver=case.maneuver,
                            label=case.key, sensors=study.sensors, seed=CASE_NOISE_SEED)
        result = runner.run(scenario)
        study.results[case.key] = result
        study.diagnoses[case.key] = study.schemes[case.maneuver].diagnose(result)
        if case.maneuver == "none" and study.baselines:
            study.baseline_diagnoses[case.key] = {
                name: detector.diagnose(result) for name, detector in study.baselines.items()}
    tick(f"{study.name}: {len(study.results)} fault cases simulated")


def _calibrate(study: ModelStudy, scheme: FDIScheme, make_runner, runs: int, duration: float,
               dt: float, seed: int, maneuvers, baselines: dict | None = None) -> None:
    """Calibrate the scheme per manoeuvre (and the baselines without manoeuvre) on the same
    fault-free runs."""
    extra = [o for d in (baselines or {}).values() for o in d.observers()]
    for k, maneuver in enumerate(maneuvers):
        with_baselines = maneuver == "none" and bool(baselines)
        runner = make_runner(scheme, extra if with_baselines else [])
        scenarios = calibration_scenarios(runs, np.random.default_rng(seed + k),
                                          duration=duration, dt=dt, maneuver=maneuver,
                                          sensors=study.sensors)
        detectors = {"smo": scheme, **(baselines if with_baselines else {})}
        calibrated = calibrate(detectors, runner, scenarios)
        study.schemes[maneuver] = calibrated.pop("smo")
        study.runners[maneuver] = runner
        if with_baselines:
            study.baselines = calibrated


def run_study(duration: float = 20.0, calibration_runs: int = 40, seed: int = 2022,
              dt: float = 0.01, quiet: bool = False) -> dict[str, ModelStudy]:
    """Run the studies; returns ``{"own": ..., "own-sensors": ..., "paper-linear": ...}``."""
    bar = tqdm(total=8, unit="step", desc="paper", disable=quiet, dynamic_ncols=True)

    def tick(message):
        bar.set_postfix_str(message, refresh=False)
        bar.update(1)

    start = time.perf_counter()
    maneuvers = ("none", "sines", "doublet")
    # --- the project's nonlinear model
    loop = closed_loop()
    own = ModelStudy("own", "nonlinear HSV, winged-cone coefficients, design recomputed")
    own.loop, own.linear, own.lqr = loop, loop.linear, loop.lqr
    tick(f"own model: trimmed (residual {loop.trim.residual:.1e}), linearised, LQR designed")
    detectors = build_detectors(loop.linear, position_limit=loop.position_limit)
    scheme = detectors.pop("smo")
    _calibrate(own, scheme, lambda s, extra: loop.simulator(observers=s.observers() + extra),
               calibration_runs, duration, dt, seed, maneuvers, baselines=detectors)
    tick(f"own model: SMO detector and bank designed, thresholds calibrated on "
         f"{calibration_runs} fault-free runs per manoeuvre")
    _run_cases(own, duration, dt, tick)
    # --- the same model with noisy sensors sampled at 100 Hz, discrete-time observers
    noisy = ModelStudy("own-sensors", "nonlinear HSV as own, sensors with white noise "
                       "(2e-4 rad/s on the rates, 1e-3 rad on alpha) sampled at 100 Hz, "
                       "discrete-time observers", sensors=PAPER_SENSORS)
    noisy.loop, noisy.linear, noisy.lqr = loop, loop.linear, loop.lqr
    detectors = build_detectors(loop.linear, sensors=PAPER_SENSORS,
                                position_limit=loop.position_limit)
    scheme = detectors.pop("smo")
    _calibrate(noisy, scheme, lambda s, extra: loop.simulator(observers=s.observers() + extra),
               calibration_runs, duration, dt, seed + 100, maneuvers, baselines=detectors)
    tick("own model under noise: observers designed for 100 Hz, thresholds calibrated")
    _run_cases(noisy, duration, dt, tick)
    # --- the printed linear model
    system = load_linear_system("paper-linear")
    paper = ModelStudy("paper-linear", "printed linear model of eq. (27), LQR recomputed")
    paper.linear = system
    published_poles = np.linalg.eigvals(system.A - system.B @ system.published["K"])
    lqr = design_lqr(system.A, system.B, Q=np.eye(6), R=np.eye(4))
    paper.lqr = lqr
    paper.notes.append(
        f"The published K leaves eig(A - BK) with real part up to "
        f"{np.max(published_poles.real):.3g}; the LQR is recomputed with Q = I, R = I "
        f"(closed-loop poles {np.array2string(lqr.poles, precision=3)}).")
    # the printed model's strong coupling needs a larger switching gain and boundary layer
    settings = DetectorSettings(arming_time=4.0)
    scheme = build_scheme(system, sigma=0.01, bounds={"Theta": 0.05}, settings=settings,
                          decay_rate=None)
    paper.notes.append(
        f"Observers: detector with unknown input {scheme.detector.unknown_input.describe()}, "
        f"rho = {scheme.detector.rho:.3g} from eq. (24) with Theta = 0.05, sigma = 0.01, arming "
        f"time 4 s (the printed model's transients are slow to leave the residual).")
    tick("paper-linear: LQR recomputed, SMOs designed")

    def make_linear(s, extra):
        return LinearLoop(system.A, system.B, system.C, system.D, lqr.K,
                          observers=s.observers() + extra)

    _calibrate(paper, scheme, make_linear, max(10, calibration_runs // 2), duration, dt, seed,
               ("none",))
    tick("paper-linear: threshold calibrated")
    _run_cases(paper, duration, dt, tick)
    bar.close()
    elapsed = time.perf_counter() - start
    own.notes.append(f"study wall time {elapsed:.1f} s")
    return {"own": own, "own-sensors": noisy, "paper-linear": paper}
