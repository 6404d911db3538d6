"""Plants other than the HSV: the stepped-plant loop, a user's plant module, JSBSim aircraft.

The stepped-plant loop (:class:`smofdi.simulation.external.ExternalLoop`) is checked against
the compiled sampled-data loop on a linear plant (the same flight computer, the plant
integrated outside), a user's module against closed forms and a tight-tolerance reference,
and JSBSim's aircraft (skipped without the ``jsbsim`` extra) against JSBSim's own
``FGLinearization`` and its surfaces.
"""

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from smofdi.closed_loop import external_closed_loop, plant_loop
from smofdi.detection.calibration import calibrated_scheme
from smofdi.errors import ConfigError
from smofdi.faults import PLOE, Bias, Stuck, parse_fault
from smofdi.models.jsbsim_plant import available
from smofdi.models.plant import ContinuousPlant, load_plant
from smofdi.simulation import Scenario, Sensors, Uncertainty
from smofdi.simulation.linear import LinearLoop

ROOT = Path(__file__).resolve().parents[1]
PITCH = f"{ROOT / 'docs' / 'plants' / 'pitch_plant.py'}:PitchPlant"
needs_jsbsim = pytest.mark.skipif(not available(), reason="jsbsim not installed "
                                  "(pip install -e '.[jsbsim]')")


class LinearModelPlant:
    """A linear plant written as a user would: xdot = A (x - x0) + B (u - u0)."""

    state_names = ("x1", "x2", "x3", "x4")
    input_names = ("u1", "u2")
    limits = (0.5, 0.5)
    A = np.array([[-0.5, 1.0, 0.0, 0.0], [-2.0, -0.8, 0.3, 0.0], [0.0, 0.0, -1.0, 1.0],
                  [0.1, 0.0, -3.0, -0.6]])
    B = np.array([[0.0, 0.1], [1.5, 0.0], [0.0, 0.2], [0.3, 2.0]])
    x0 = np.array([0.1, 0.0, -0.2, 0.0])
    u0 = -np.linalg.solve(B.T @ B, B.T @ A @ np.zeros(4))  # zero: x0 is the equilibrium

    def dynamics(self, t, x, u):
        return self.A @ (np.asarray(x) - self.x0) + self.B @ (np.asarray(u) - self.u0)

    def trim(self):
        return self.x0.copy(), self.u0.copy()


def test_stepped_loop_equals_the_compiled_sampled_data_loop_on_a_linear_plant():
    """The same flight computer, the plant stepped in Python by RK4 or integrated by the
    compiled loop's RK4 on the same steps: equal to rounding, with a stuck and a PLOE fault,
    noise and an observer."""
    plant = ContinuousPlant(LinearModelPlant(), dt=0.0025)
    loop = external_closed_loop(plant)
    sensors = Sensors(noise_std=(1e-3, 2e-4, 1e-3, 2e-4), frame_rate=100.0)
    from smofdi.detection.scheme import build_scheme

    scheme = build_scheme(loop.linear, sensors=sensors, position_limit=0.5)
    external = loop.simulator(observers=scheme.observers())
    lin = loop.linear
    compiled = LinearLoop(lin.A, lin.B, lin.C, lin.D, loop.lqr.K, observers=scheme.observers(),
                          position_limit=0.5)
    scenario = Scenario(duration=4.0, dt=0.0025, initial_state=(0.01, -0.02, 0.01, 0.0),
                        faults=(Stuck(1, 1.0, math.inf, value=0.05), PLOE(2, 2.0, 3.0,
                                                                          effectiveness=0.3)),
                        uncertainty=Uncertainty.none(lin.D.shape[1]), sensors=sensors, seed=3)
    a, b = external.run(scenario), compiled.run(scenario)
    assert a.status.value == b.status.value == "completed"
    np.testing.assert_allclose(a.t, b.t, atol=1e-12)
    np.testing.assert_allclose(a.x - lin.x_trim, b.x, atol=1e-10)
    np.testing.assert_allclose(a.u, b.u, atol=1e-10)  # the surfaces the plant applied
    for name in a.observers:
        np.testing.assert_allclose(a.observers[name].nu, b.observers[name].nu, atol=1e-8)
    # the stuck surface held its trim + 0.05 from 1 s on, the PLOE scaled the command
    after = a.t > 1.0 + 0.011
    np.testing.assert_allclose(a.u[after, 0], 0.05, atol=1e-12)
    inside = (a.t > 2.011) & (a.t < 3.0)
    np.testing.assert_allclose(a.u[inside, 1], 0.3 * a.u_c[inside, 1], atol=1e-12)


def test_a_user_module_is_trimmed_linearised_and_simulated():
    plant = load_plant(PITCH)
    point = plant.trim()
    assert point.residual < 1e-12
    linear = plant.linearize(point)
    m = plant.model  # the closed-form Jacobian of the module's equations
    alpha, theta = point.x[0], point.x[2]
    g_v = m.g * math.sin(theta - alpha) / m.V
    A = np.array([[-m.L_a * math.cos(2 * alpha) + g_v, 1.0, -g_v],
                  [m.M_a * math.cos(alpha), m.M_q, 0.0], [0.0, 1.0, 0.0]])
    B = np.array([[-m.L_e, -m.L_c], [m.M_e, m.M_c], [0.0, 0.0]])
    np.testing.assert_allclose(linear.A, A, atol=1e-8)
    np.testing.assert_allclose(linear.B, B, atol=1e-8)
    # fault-free from a deviation: the RK4 stepping against Radau at rtol 1e-11
    loop = external_closed_loop(plant)
    x0 = np.array([0.02, -0.01, 0.01])
    result = loop.simulator().run(Scenario(duration=5.0, dt=0.005, initial_state=tuple(x0),
                                           uncertainty=Uncertainty.none(0),
                                           sensors=Sensors(frame_rate=200.0)))
    K, xt, ut = loop.lqr.K, point.x, point.u
    frames = result.t  # the command is held over each 5 ms frame: integrate frame by frame
    x, states = xt + x0, [xt + x0]
    for a, b in zip(frames[:-1], frames[1:], strict=True):
        u = np.clip(ut - K @ (x - xt), -plant.limits, plant.limits)
        x = solve_ivp(lambda t, s, u=u: m.dynamics(t, s, u), (a, b), x, method="Radau",
                      rtol=1e-11, atol=1e-13).y[:, -1]
        states.append(x)
    np.testing.assert_allclose(result.x, np.array(states), atol=1e-8)


def test_user_plant_faults_are_detected_and_isolated_by_name():
    loop = plant_loop(PITCH)
    sensors = Sensors(noise_std=(1e-3, 2e-4, 1e-3), frame_rate=100.0)
    scheme, simulator = calibrated_scheme(loop, runs=8, rng=np.random.default_rng(4),
                                          duration=8.0, uncertainty=Uncertainty.none(0),
                                          sensors=sensors, spread=loop.spread)
    assert scheme.threshold.reference == 0.01  # a user's plant keeps the adaptive one
    for spec, actuator in (("stuck:elevator:0.02:4:inf", 1), ("stuck:canard:-0.02:4:inf", 2)):
        fault = parse_fault(spec, loop.model.input_names)
        assert fault.actuator == actuator
        result = simulator.run(Scenario(duration=8.0, dt=0.01, faults=(fault,), seed=11,
                                        uncertainty=Uncertainty.none(0), sensors=sensors))
        diagnosis = scheme.diagnose(result)
        assert diagnosis.detected and 4.0 <= diagnosis.detection_time <= 4.3, spec
        assert diagnosis.isolated_actuators == (actuator,), spec
    clean = simulator.run(Scenario(duration=8.0, dt=0.01, seed=12, sensors=sensors,
                                   uncertainty=Uncertainty.none(0),
                                   initial_state=(0.005, 0.005, -0.005)))
    assert not scheme.diagnose(clean).detected


def test_fault_names_and_bad_plants_are_refused_clearly():
    with pytest.raises(ValueError, match="no input 'aileron'; its inputs are elevator, canard"):
        parse_fault("stuck:aileron:0.1:1:2", ("elevator", "canard"))
    with pytest.raises(ConfigError, match="give hsv, jsbsim:AIRCRAFT"):
        load_plant("nothing")
    with pytest.raises(ConfigError, match="does not exist"):
        load_plant("missing.py:Plant")
    with pytest.raises(ConfigError, match="has no 'Nope'"):
        load_plant(f"{ROOT / 'docs' / 'plants' / 'pitch_plant.py'}:Nope")

    class NoTrim:
        state_names, input_names = ("a",), ("u",)

        def dynamics(self, t, x, u):
            return x

    with pytest.raises(ConfigError, match="has no 'trim'"):
        ContinuousPlant(NoTrim())


def test_cli_simulates_a_user_plant_and_names_the_actuator(tmp_path):
    figure = tmp_path / "run.png"
    done = subprocess.run([sys.executable, "-m", "smofdi.cli", "simulate", "--plant", PITCH,
                           "--fault", "stuck:canard:0.02:3:inf", "--duration", "6",
                           "--calibration-runs", "6", "--noise", "1e-3,2e-4,1e-3", "--json",
                           "--plot", str(figure)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert figure.read_bytes()[:4] == b"\x89PNG"
    payload = json.loads(done.stdout)
    assert payload["isolated_actuator"] == "canard"
    assert payload["faults"] == ["stuck:canard:3.0:inf"]
    assert payload["state_names"] == ["alpha", "q", "theta"]
    refused = subprocess.run([sys.executable, "-m", "smofdi.cli", "simulate", "--plant", PITCH,
                              "--x0", "0.1,0.2"], capture_output=True, text=True)
    assert refused.returncode == 2 and "--x0 needs 3 numbers" in refused.stderr


# ---------------------------------------------------------------- JSBSim
@pytest.fixture(scope="module")
def f16():
    from smofdi.models.jsbsim_plant import JSBSimPlant, load_aircraft

    return JSBSimPlant(load_aircraft("f16"))


@needs_jsbsim
def test_f16_trims_and_its_linearisation_matches_fglinearization(f16):
    point = f16.trim()
    assert point.residual < 1e-3
    assert abs(point.x[1] - math.radians(0.4367)) < 1e-4  # JSBSim's own trim alpha
    linear = f16.linearize(point)
    A, B = f16.fglinearization()
    np.testing.assert_allclose(linear.A, A, atol=1e-3 * np.abs(A).max())
    np.testing.assert_allclose(linear.B, B, atol=1e-4 * np.abs(B).max())
    # and the elevator's pitching effect: a step of the surface, q' from JSBSim itself
    u = point.u.copy()
    u[1] += 0.01
    qdot = f16.derivative(point.x, u)[3] - f16.derivative(point.x, point.u)[3]
    assert qdot / 0.01 == pytest.approx(linear.B[3, 1], rel=1e-3)


@needs_jsbsim
def test_a_stuck_surface_holds_under_the_aircraft_fcs():
    from smofdi.models.jsbsim_plant import JSBSimPlant, load_aircraft

    plant = JSBSimPlant(load_aircraft("f16"), controller="fcs")
    point = plant.trim()
    plant.start(np.zeros(8))
    held = point.u[1] - 0.05
    commanded = []
    for _ in range(240):  # 2 s at 120 Hz
        plant.fault(np.array([1.0, 0.0, 1.0]), np.array([0.0, held, 0.0]))
        plant.step()
        commanded.append(plant.healthy()[1])
        assert plant.positions()[1] == pytest.approx(held, abs=1e-12)
    # the FCS fights the nose-down moment with ever more elevator, which never moves
    assert max(commanded) - point.u[1] > 0.05


@needs_jsbsim
def test_a_stuck_elevator_on_the_f16_is_detected_and_isolated():
    loop = plant_loop("jsbsim:f16")
    sensors = Sensors(noise_std=loop.model.noise_std, frame_rate=100.0)
    scheme, simulator = calibrated_scheme(loop, runs=6, rng=np.random.default_rng(2),
                                          duration=8.0, uncertainty=Uncertainty.none(3),
                                          sensors=sensors, spread=loop.spread)
    assert not scheme.threshold.adaptive  # an aircraft's threshold is fixed
    for fault in (Stuck(2, 4.0, math.inf, value=math.radians(2.0)),
                  Bias(3, 4.0, math.inf, value=math.radians(2.0))):
        result = simulator.run(Scenario(duration=8.0, dt=0.01, faults=(fault,), seed=5,
                                        uncertainty=Uncertainty.none(3), sensors=sensors))
        diagnosis = scheme.diagnose(result)
        assert diagnosis.detected and diagnosis.detection_time - 4.0 <= 0.5, fault
        assert diagnosis.isolated_actuators == (fault.actuator,), fault
    clean = simulator.run(Scenario(duration=8.0, dt=0.01, seed=6, sensors=sensors,
                                   uncertainty=Uncertainty.none(3)))
    assert clean.status.value == "completed" and not scheme.diagnose(clean).detected


@needs_jsbsim
def test_a_ploe_under_turbulence_is_caught_by_the_command_correlation_test():
    """The F-16 in light turbulence, its fixed threshold calibrated on flights with and
    without the shipped cases' doublets (alpha, beta and bank): a 50 % PLOE of each surface
    is detected within 2 s by the command-correlation test (calibrated with it), at least
    0.1 s before the detector's threshold alone would, and isolated to it. Fault-free
    flights with and without the doublets raise no alarm."""
    from smofdi.aircraft import CaseSettings, doublets

    loop = plant_loop("jsbsim:f16", "lqr", 3)
    sensors = Sensors(noise_std=loop.model.noise_std, frame_rate=100.0)
    doublet = doublets(CaseSettings())
    none = Uncertainty.none(3)
    scheme, simulator = calibrated_scheme(loop, runs=20, rng=np.random.default_rng(3),
                                          duration=30.0, uncertainty=none, sensors=sensors,
                                          spread=loop.spread, maneuver=(doublet, "none"))
    th = scheme.threshold
    assert th.command_gain is not None and len(th.command_levels) == 3
    without = replace(scheme, threshold=replace(th, command_gain=None, command_levels=None))
    onset = 10.0
    for surface in (1, 2, 3):
        result = simulator.run(Scenario(
            duration=30.0, dt=0.01, seed=20 + surface, uncertainty=none, sensors=sensors,
            maneuver=doublet, faults=(PLOE(surface, onset, math.inf, effectiveness=0.5),)))
        diagnosis = scheme.diagnose(result)
        assert diagnosis.detected and 0.0 < diagnosis.detection_time - onset <= 2.0, surface
        assert diagnosis.isolated_actuators == (surface,)
        assert diagnosis.alarms[0].residual == scheme.correlation_name
        alone = without.diagnose(result)  # the detector alone: later
        assert not alone.detected or alone.detection_time > diagnosis.detection_time + 0.1
    for k, maneuver in enumerate((doublet, "none")):
        clean = simulator.run(Scenario(duration=30.0, dt=0.01, seed=30 + k, uncertainty=none,
                                       sensors=sensors, maneuver=maneuver))
        assert not scheme.diagnose(clean).detected


@needs_jsbsim
def test_a_fixed_threshold_calibrates_the_same_from_an_iterator_of_runs():
    """The command-correlation test is fitted on the same runs as the threshold, so an
    iterator of calibration runs (read once) gives the threshold a list gives."""
    from smofdi.detection.calibration import calibration_scenarios

    loop = plant_loop("jsbsim:f16")
    sensors = Sensors(noise_std=loop.model.noise_std, frame_rate=100.0)
    scheme, simulator = calibrated_scheme(loop, runs=2, rng=np.random.default_rng(2),
                                          duration=6.0, uncertainty=Uncertainty.none(3),
                                          sensors=sensors, spread=loop.spread)
    runs = simulator.run_batch(calibration_scenarios(
        3, np.random.default_rng(5), duration=6.0, uncertainty=Uncertainty.none(3),
        spread=loop.spread, sensors=sensors))
    listed = scheme.calibrate(runs, adaptive=False).threshold
    assert listed.command_gain is not None
    assert scheme.calibrate(iter(runs), adaptive=False).threshold == listed


@needs_jsbsim
def test_the_x15_trims_on_jsbsim_derivatives_and_flies_there():
    """JSBSim's simple trim cannot trim the X-15's rocket (no thrust without a time step);
    smofdi's trim on JSBSim's derivatives finds level flight at Mach 3 and 50,000 ft with the
    throttle inside the XLR99's range, and JSBSim's own time stepping then stays there: the
    state hardly moves in 5 s with the surfaces held, and the held propellant keeps the
    weight. A stuck elevator is detected within 0.5 s and isolated; a fault-free flight is
    not an alarm."""
    from smofdi.models.jsbsim_plant import JSBSimPlant, load_aircraft

    plant = JSBSimPlant(load_aircraft("x15"))
    point = plant.trim()
    assert point.residual < 1e-9
    assert np.max(np.abs(point.xdot)) < 1e-9
    assert point.x[2] - point.x[1] == pytest.approx(0.0, abs=1e-9)  # level: gamma = 0
    assert plant["velocities/mach"] == pytest.approx(3.0, rel=1e-6)
    assert 0.4 <= plant._throttle <= 1.0  # the XLR99's throttle range (engine/XLR99.xml)
    assert np.all(np.abs(point.u) < plant.limits)
    plant.start(np.zeros(8))
    weight = plant["inertia/weight-lbs"]
    for _ in range(round(5.0 / plant.dt)):
        plant.step()
    drift = plant.state() - point.x
    assert abs(drift[0]) < 1.0 and np.max(np.abs(drift[1:])) < 2e-3, drift  # ft/s, rad
    assert plant["inertia/weight-lbs"] == pytest.approx(weight, abs=1.0)
    assert plant["propulsion/engine/thrust-lbs"] > 1e4  # the rocket is running

    loop = plant_loop("jsbsim:x15")
    sensors = Sensors(noise_std=loop.model.noise_std, frame_rate=100.0)
    scheme, simulator = calibrated_scheme(loop, runs=4, rng=np.random.default_rng(3),
                                          duration=6.0, uncertainty=Uncertainty.none(3),
                                          sensors=sensors, spread=loop.spread)
    fault = Stuck(2, 3.0, math.inf, value=math.radians(2.0))
    result = simulator.run(Scenario(duration=6.0, dt=0.01, faults=(fault,), seed=7,
                                    uncertainty=Uncertainty.none(3), sensors=sensors))
    diagnosis = scheme.diagnose(result)
    assert diagnosis.detected and diagnosis.detection_time - 3.0 <= 0.5
    assert diagnosis.isolated_actuators == (2,)
    clean = simulator.run(Scenario(duration=6.0, dt=0.01, seed=8, sensors=sensors,
                                   uncertainty=Uncertainty.none(3)))
    assert clean.status.value == "completed" and not scheme.diagnose(clean).detected


@needs_jsbsim
def test_bad_trim_and_propellant_entries_are_refused(tmp_path):
    from smofdi.models.jsbsim_plant import JSBSimPlant, load_aircraft

    text = (Path(__file__).resolve().parents[1] / "src" / "smofdi" / "data" / "aircraft"
            / "x15.toml").read_text()
    cases = [(text.replace('trim = "derivatives"', 'trim = "magic"'), "trim must be one of"),
             (text.replace("[5000.0, 4300.0]", "[5000.0, -1.0]"), "must not be negative"),
             (text.replace("[5000.0, 4300.0]", "5000.0"), "must list each tank")]
    for k, (bad, message) in enumerate(cases):
        path = tmp_path / f"bad{k}.toml"
        path.write_text(bad)
        with pytest.raises(ConfigError, match=message):
            load_aircraft(path)
    path = tmp_path / "tanks.toml"
    path.write_text(text.replace("[5000.0, 4300.0]", "[5000.0, 4300.0, 1.0, 1.0, 1.0]"))
    with pytest.raises(ConfigError, match="no tank 3"):
        JSBSimPlant(load_aircraft(path))
    path = tmp_path / "steep.toml"  # a climb at 60 deg needs more than the full throttle
    path.write_text(text.replace("gamma_deg = 0.0", "gamma_deg = 60.0"))
    with pytest.raises(ConfigError, match="needs a throttle"):
        JSBSimPlant(load_aircraft(path)).trim()


@needs_jsbsim
def test_aircraft_command_writes_its_tables_and_figure(tmp_path):
    done = subprocess.run([sys.executable, "-m", "smofdi.cli", "aircraft", "--out",
                           str(tmp_path), "--aircraft", "f16", "--fault-free-runs", "2",
                           "--calibration-runs", "4", "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "aircraft.json").read_text())["aircraft"][0]
    assert report["aircraft"] == "f16" and len(report["cases"]) == 12
    stuck = [c for c in report["cases"] if c["fault"].startswith("stuck")]
    assert all(c["detected"] and c["correct"] and c["delay_s"] < 0.5 for c in stuck), stuck
    markdown = (tmp_path / "aircraft.md").read_text()
    assert "| elevator | stuck +2 deg | none |" in markdown and "nan" not in markdown.lower()
    assert (tmp_path / "f16_stuck_elevator.png").read_bytes()[:4] == b"\x89PNG"
    again = subprocess.run([sys.executable, "-m", "smofdi.cli", "aircraft", "--out",
                            str(tmp_path / "aircraft.md")], capture_output=True, text=True)
    assert again.returncode == 2 and "is a file" in again.stderr


def test_the_hsv_through_the_plant_interface_flies_as_in_the_compiled_loop():
    """The paper's HSV as a stepped plant (its ``dynamics`` stepped by RK4 outside the
    compiled loop) with the same gain and observers as the compiled sampled-data loop:
    the same flight, injections and diagnosis."""
    from smofdi.closed_loop import closed_loop
    from smofdi.simulation.external import ExternalLoop

    loop = closed_loop()
    sensors = Sensors(noise_std=(2e-4, 2e-4, 2e-4, 1e-3), frame_rate=100.0)
    scheme, compiled = calibrated_scheme(loop, runs=4, rng=np.random.default_rng(5),
                                         duration=6.0, uncertainty=Uncertainty.none(1),
                                         sensors=sensors)
    external = ExternalLoop(ContinuousPlant(loop.model, dt=0.005), loop.linear, loop.lqr.K,
                            observers=scheme.observers(), limits=compiled.limits,
                            bound=compiled.bound)
    scenario = Scenario(duration=6.0, dt=0.005, faults=(Stuck(3, 3.0, math.inf, value=0.006),),
                        initial_state=(0.01, -0.01, 0.01, 0.005, 0.0, 0.0),
                        uncertainty=Uncertainty.none(1), sensors=sensors, seed=8)
    a, b = external.run(scenario), compiled.run(scenario)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-11)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-11)
    for name in b.observers:
        np.testing.assert_allclose(a.observers[name].nu, b.observers[name].nu, atol=1e-8)
    da, db = scheme.diagnose(a), scheme.diagnose(b)
    assert da.detected and da.detection_time == db.detection_time
    assert da.isolated_actuators == db.isolated_actuators == (3,)


PITCH_CAMPAIGN = """
[campaign]
name = "pitch"
seed = 5
runs = {runs}
duration = 6.0
dt = 0.01
chunk_size = 3

[plant]
spec = "{spec}"

[detector]
calibration_runs = 4

[faults]
kinds = ["stuck", "bias"]
actuators = [1, 2]
stuck_values = [0.02, -0.02]
bias_values = [0.02]
onset = [3.0]
fault_duration = 3.0
fault_free_fraction = 0.25

[dispersion]
initial_state_std = [0.005, 0.005, 0.005]

[sensors]
noise_std = [1e-3, 2e-4, 1e-3]
frame_rate = 100.0
"""


def test_a_campaign_on_a_stepped_plant_runs_on_processes_as_on_one(tmp_path):
    """A campaign file with a [plant] table: the user's plant, its faults detected and
    isolated, the same rows on two worker processes as on one."""
    from smofdi.campaigns import load_campaign, run_campaign, summarise_campaign

    path = tmp_path / "pitch.toml"
    path.write_text(PITCH_CAMPAIGN.format(runs=9, spec=PITCH))
    config = load_campaign(path)
    assert config.stepped and config.eta_amplitude == (0.0, 0.0)
    one = run_campaign(config, tmp_path / "one", workers=1, progress=False)
    two = run_campaign(config, tmp_path / "two", workers=2, progress=False)
    pd_cols = ["run", "kind", "actuator", "detected", "detection_time", "isolated_actuator"]
    assert one[pd_cols].equals(two[pd_cols])
    faulty = one[one.kind != "none"]
    assert (one.status == "completed").all() and len(faulty) >= 5
    assert faulty.detected.all() and (faulty.isolated_actuator == faulty.actuator).all()
    assert not one[one.kind == "none"].detected.any()
    summary = summarise_campaign(one)
    assert summary["false_alarm_rate"] == 0.0 and summary["detection_probability"] == 1.0


@pytest.mark.parametrize("extra, match", [
    ("[dispersion]\neta_amplitude = [0.01, 0.01]\n", "eta_amplitude is the HSV's"),
    ("[trajectory]\npoints = [[0, 15, 33528]]\n", r"\[trajectory\] is the HSV's"),
])
def test_a_plant_campaign_refuses_the_hsv_options(tmp_path, extra, match):
    from smofdi.campaigns import load_campaign

    text = PITCH_CAMPAIGN.format(runs=4, spec=PITCH)
    if extra.startswith("[dispersion]"):
        text = text.replace("[dispersion]\n", extra)
    else:
        text += extra
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_campaign(path)


def test_a_plant_campaign_checks_its_sizes_against_the_plant(tmp_path):
    from smofdi.campaigns import load_campaign, run_campaign

    path = tmp_path / "bad.toml"
    path.write_text(PITCH_CAMPAIGN.format(runs=4, spec=PITCH).replace(
        "initial_state_std = [0.005, 0.005, 0.005]", "initial_state_std = [0.005, 0.005]"))
    with pytest.raises(ConfigError, match="initial_state_std has 2 entries; PitchPlant has 3"):
        run_campaign(load_campaign(path), tmp_path / "out", workers=1, progress=False)
    assert not (tmp_path / "out" / "chunks").exists()


def test_trim_and_linearize_take_a_plant():
    done = subprocess.run([sys.executable, "-m", "smofdi.cli", "trim", "--plant", PITCH,
                           "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    trim = json.loads(done.stdout)
    assert trim["state_names"] == ["alpha", "q", "theta"] and trim["residual"] < 1e-12
    done = subprocess.run([sys.executable, "-m", "smofdi.cli", "linearize", "--plant", PITCH,
                           "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    lin = json.loads(done.stdout)
    assert np.asarray(lin["B"]).shape == (3, 2) and lin["B"][1][0] == pytest.approx(-12.0)
    bad = subprocess.run([sys.executable, "-m", "smofdi.cli", "trim", "--plant",
                          "jsbsim:nope"], capture_output=True, text=True)
    assert bad.returncode == 2 and "no shipped aircraft file named 'nope'" in bad.stderr
