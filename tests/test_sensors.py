"""Sensors sampled by a flight computer, the sampled-data loop and discrete-time observers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from smofdi.closed_loop import closed_loop
from smofdi.design.baselines import luenberger
from smofdi.design.lqr import design_lqr
from smofdi.design.smo import design_smo
from smofdi.detection.calibration import calibrated_scheme, calibration_scenarios
from smofdi.detection.scheme import build_scheme, fault_window_end
from smofdi.faults import PLOE, Stuck
from smofdi.observers import boundary_layer, discretise, layer_radius
from smofdi.paper.section4 import CASES, PAPER_INITIAL_STATE
from smofdi.simulation import LinearLoop, Scenario, Sensors, Uncertainty

NOISE = (2e-4, 2e-4, 2e-4, 1e-3)  # rad/s on the rates, rad on alpha
PERTURBED = (0.01, -0.01, 0.01, 0.005, 0.005, 0.005)


# ------------------------------------------------------------------ the sensor model
@pytest.mark.parametrize("options, message", [
    ({"noise_std": (-1e-4,) * 4}, "noise_std must be >= 0"),
    ({"frame_rate": 0.0}, "frame_rate must lie in 20-1000 Hz"),
    ({"frame_rate": 5000.0}, "frame_rate must lie in 20-1000 Hz"),
    ({"delay": -1}, "whole number of frames"),
    ({"delay": 1.5}, "whole number of frames"),
    ({"quantization": (0.0,) * 4}, "quantization must be positive"),
    ({"observer": "kalman"}, "observer must be one of"),
    ({"observer": "continuous", "delay": 2}, "use observer='discrete'"),
])
def test_bad_sensor_options_are_refused_with_a_message(options, message):
    with pytest.raises(ValueError, match=message):
        Sensors(**options)


def test_a_delay_longer_than_the_run_is_refused():
    with pytest.raises(ValueError, match="delay of 200 frames is not shorter than the run"):
        Scenario(duration=1.0, sensors=Sensors(delay=200))


def test_sensor_channels_must_match_the_outputs(simulator):
    with pytest.raises(ValueError, match="noise_std needs 4 entries"):
        simulator.run(Scenario(duration=1.0, sensors=Sensors(noise_std=(1e-3,) * 3)))


def test_noise_is_drawn_per_sample_whatever_the_integration_step(simulator):
    """The measurement error of each frame is the same at any integration step (one draw per
    frame from the seeded generator), white, with the configured spread."""
    errors = []
    for dt, observer in ((0.01, "discrete"), (0.0025, "discrete"), (0.002, "continuous")):
        sensors = Sensors(noise_std=NOISE, frame_rate=100, observer=observer)
        result = simulator.run(Scenario(duration=20.0, dt=dt, initial_state=PERTURBED,
                                        sensors=sensors, seed=11))
        frames = np.searchsorted(result.t, np.arange(2001) * 0.01 - 1e-9)
        clean = result.x_deviation[frames] @ simulator.C.T
        errors.append(result.y[frames] - clean)
    np.testing.assert_allclose(errors[0], errors[1], rtol=0, atol=1e-15)
    # (the continuous observers' last sample, at the end of the run, closes the last frame)
    np.testing.assert_allclose(errors[0][:-1], errors[2][:-1], rtol=0, atol=1e-15)
    e = errors[0]
    # 2001 samples per channel: the sample std within 6 % (5 sigma of its spread, ~1.6 %)
    np.testing.assert_allclose(e.std(axis=0), NOISE, rtol=0.08)
    lag1 = [np.corrcoef(e[1:, r], e[:-1, r])[0, 1] for r in range(4)]
    assert np.max(np.abs(lag1)) < 5 / np.sqrt(2000)  # white: no correlation between frames
    # another seed, other noise
    other = simulator.run(Scenario(duration=20.0, dt=0.01, initial_state=PERTURBED, seed=12,
                                   sensors=Sensors(noise_std=NOISE)))
    other_errors = other.y - other.x_deviation @ simulator.C.T
    assert abs(np.corrcoef(other_errors[:, 3], e[:, 3])[0, 1]) < 5 / np.sqrt(2000)


def test_bias_quantisation_and_delay_act_on_the_frames(simulator):
    bias, step, delay = (1e-3, 0.0, -2e-3, 5e-4), (1e-3,) * 4, 3
    sensors = Sensors(frame_rate=50, bias=bias, quantization=step, delay=delay)
    result = simulator.run(Scenario(duration=4.0, dt=0.005, initial_state=PERTURBED,
                                    sensors=sensors))
    np.testing.assert_allclose(result.t, np.arange(201) * 0.02, atol=1e-12)
    true = result.x_deviation @ simulator.C.T + np.array(bias)
    measured = 1e-3 * np.floor(true / 1e-3 + 0.5)
    np.testing.assert_allclose(result.y[delay:], measured[:-delay], rtol=0, atol=1e-15)
    np.testing.assert_allclose(result.y[:delay], np.broadcast_to(measured[0], (delay, 4)),
                               rtol=0, atol=1e-15)


# ------------------------------------------------------------------ the sampled-data loop
def test_sampled_data_loop_matches_a_reference_with_the_command_held(loop):
    """Without observers: the plant integrated by solve_ivp (Radau, rtol 1e-11) frame by
    frame with u_c = -K (x(t_j) - x_trim) held over each frame (and the fault applied as
    eq. (5) says) gives the engine's states at the frames."""
    simulator = loop.simulator()
    fault = PLOE(2, 1.0, 3.0, effectiveness=0.3)
    scenario = Scenario(duration=4.0, dt=0.0025, initial_state=PERTURBED, faults=(fault,),
                        uncertainty=Uncertainty.none(), sensors=Sensors(frame_rate=50))
    result = simulator.run(scenario)
    model, x_op, u_op, K = loop.model, loop.trim.x, loop.trim.u, loop.lqr.K
    limit = simulator.limits.position
    x = x_op + np.array(PERTURBED)
    states = [x]
    for j in range(200):
        uc = -K @ (x - x_op)
        t0 = 0.02 * j
        lam = np.where((np.arange(4) == 1) & (1.0 <= t0 + 0.01 < 3.0), 0.3, 1.0)
        u = np.clip(u_op + lam * uc, -limit, limit)
        x = solve_ivp(lambda t, s, u=u: model.dynamics(t, s, u), (t0, t0 + 0.02), x,
                      method="Radau", rtol=1e-11, atol=1e-13).y[:, -1]
        states.append(x)
    states = np.array(states)
    span = np.ptp(states, axis=0)
    assert np.max(np.abs(result.x - states) / span) < 1e-7
    np.testing.assert_allclose(result.u_c[:-1], -(states[:-1] - x_op) @ K.T, atol=1e-9)


@pytest.fixture(scope="module")
def linear_loop():
    lin = closed_loop().linear
    observer = luenberger(lin.A, lin.B, lin.C)
    return LinearLoop(lin.A, lin.B, lin.C, lin.D, design_lqr(lin.A, lin.B).K,
                      observers=(observer,))


def test_discrete_observer_tends_to_the_continuous_one_at_second_order(linear_loop):
    """On a linear plant the estimation error of the frame-rate observer (exact
    discretisation, first-order hold on y) converges to the continuous observer's as T^2."""
    common = dict(duration=3.0, dt=1e-4, initial_state=PERTURBED, uncertainty=Uncertainty.none())
    reference = linear_loop.run(Scenario(**common))
    error_c = reference.observers["luenberger"].xhat - reference.x
    gaps = []
    for rate in (125, 250, 500):
        run = linear_loop.run(Scenario(**common, sensors=Sensors(frame_rate=rate)))
        at = np.searchsorted(reference.t, run.t - 1e-9)
        error_d = run.observers["luenberger"].xhat - run.x
        gaps.append(np.max(np.abs(error_d - error_c[at])))
    assert gaps[-1] < 1e-5 * np.max(np.abs(error_c))
    ratios = np.array(gaps[:-1]) / np.array(gaps[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios


def test_discretisation_is_exact_for_held_inputs_and_linear_outputs():
    rng = np.random.default_rng(5)
    lin = closed_loop().linear
    form = luenberger(lin.A, lin.B, lin.C).observer_form()
    T = 0.01
    d = discretise(form, T)
    z0, u, nu = rng.normal(size=6), rng.normal(size=4), rng.normal(size=4)
    y0, y1 = rng.normal(size=4), rng.normal(size=4)

    def rhs(t, z):
        y = y0 + (y1 - y0) * t / T
        return form.F @ z + form.Bu @ u + form.Ky @ y + form.Gn @ nu

    exact = solve_ivp(rhs, (0, T), z0, rtol=1e-12, atol=1e-14).y[:, -1]
    step = d.Phi @ z0 + d.Gu @ u + d.Gy0 @ y0 + d.Gy1 @ y1 + d.Gn @ nu
    np.testing.assert_allclose(step, exact, rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------ discrete SMO
def test_frame_rate_design_meets_the_boundary_layer_condition(linear):
    """sigma >= 2 rho (e^{aT} - 1) / a: every eigenvalue of the layer map inside the unit
    circle, and on the output error's block mu = e^{-aT} - (1 - e^{-aT}) rho lambda_P / (a
    sigma) in [e^{-aT}/2, 1)."""
    for rate in (20.0, 100.0, 1000.0):
        design = design_smo(linear.A, linear.B, linear.C, linear.D,
                            unknown_input="actuators:1,2+uncertainty", frame_rate=rate)
        a, T = float(-np.max(np.linalg.eigvals(design.lmi.lv).real)), 1 / rate
        assert design.sigma >= 2 * design.rho * np.expm1(a * T) / a * (1 - 1e-12)
        assert design.sigma == pytest.approx(max(1e-3, boundary_layer(design.rho, a, T)))
        assert layer_radius(discretise(design.observer_form(), T)) < 1.0
        lam_P = np.linalg.eigvalsh(design.P2_unit)
        mu = np.exp(-a * T) - (1 - np.exp(-a * T)) * design.rho * lam_P / (a * design.sigma)
        assert np.all(mu >= np.exp(-a * T) / 2 - 1e-12) and np.all(mu < 1)


def test_a_continuous_design_is_refused_at_a_slow_frame(loop):
    scheme = build_scheme(loop.linear)  # sigma = 1e-3: chatter-free only above ~1 kHz
    simulator = loop.simulator(observers=scheme.observers())
    with pytest.raises(ValueError, match="cannot run at 50 Hz.*design it for the frame rate"):
        simulator.run(Scenario(duration=1.0, sensors=Sensors(frame_rate=50)))


def test_discrete_and_continuous_smo_detect_within_one_frame_at_1_khz(loop):
    """The same calibrated scheme, noise-free: run as the paper's continuous-time observer
    and as a discrete-time one at 1 kHz, on the paper's stuck cases and PLOE cases (no
    manoeuvre)."""
    scheme, simulator = calibrated_scheme(loop, runs=6, rng=np.random.default_rng(3))
    for case in CASES:
        if case.maneuver != "none" or not case.faults:
            continue
        common = dict(duration=12.0, dt=0.001, faults=case.faults,
                      initial_state=PAPER_INITIAL_STATE)
        continuous = scheme.diagnose(simulator.run(Scenario(**common))).detection_time
        discrete = scheme.diagnose(simulator.run(Scenario(
            **common, sensors=Sensors(frame_rate=1000)))).detection_time
        assert (continuous is None) == (discrete is None), case.key
        if continuous is not None:
            assert abs(discrete - continuous) <= 1e-3 + 1e-9, case.key


# ------------------------------------------------------------------ FDI under noise
@pytest.fixture(scope="module")
def noisy_schemes():
    loop = closed_loop()
    sensors = Sensors(noise_std=NOISE, frame_rate=100)
    schemes = {}
    for k, maneuver in enumerate(("none", "sines")):
        schemes[maneuver] = calibrated_scheme(loop, runs=30, rng=np.random.default_rng(40 + k),
                                              maneuver=maneuver, sensors=sensors)
    return sensors, schemes


@pytest.mark.parametrize("maneuver", ["none", "sines"])
def test_no_false_alarm_under_noise_on_other_seeds(noisy_schemes, maneuver):
    sensors, schemes = noisy_schemes
    scheme, simulator = schemes[maneuver]
    flights = calibration_scenarios(40, np.random.default_rng(900), maneuver=maneuver,
                                    sensors=sensors)
    results = simulator.run_batch(flights)
    assert all(r.status.value == "completed" for r in results)
    peaks = [scheme.peak(r, scheme.threshold.reference, scheme.threshold.scale)
             for r in results]
    assert max(peaks) < 0.8 * scheme.threshold.level
    assert not any(scheme.diagnose(r).detected for r in results)


@pytest.mark.parametrize("actuator", [1, 2, 3, 4])
def test_stuck_faults_detected_within_half_a_second_under_noise(noisy_schemes, actuator):
    sensors, schemes = noisy_schemes
    scheme, simulator = schemes["none"]
    rng = np.random.default_rng(actuator)
    for seed in (1, 2):
        scenario = Scenario(duration=12.0, dt=0.01, sensors=sensors, seed=100 * actuator + seed,
                            initial_state=tuple(rng.normal(0, 1, 6) * np.array(PERTURBED) / 2),
                            faults=(Stuck(actuator, 5.0, 10.0, value=0.006),))
        diagnosis = scheme.diagnose(simulator.run(scenario))
        assert diagnosis.detected and 5.0 <= diagnosis.detection_time <= 5.5
        assert actuator in (diagnosis.isolation.actuator, *diagnosis.isolation.candidates)


@pytest.mark.parametrize("lam, within", [(0.2, 1.0), (0.6, 2.0)])
def test_ploe_detected_under_noise_with_the_sines_manoeuvre(noisy_schemes, lam, within):
    sensors, schemes = noisy_schemes
    scheme, simulator = schemes["sines"]
    scenario = Scenario(duration=12.0, dt=0.01, sensors=sensors, seed=31, maneuver="sines",
                        faults=(PLOE(2, 5.0, 10.0, effectiveness=lam),))
    diagnosis = scheme.diagnose(simulator.run(scenario))
    assert diagnosis.detected and 5.0 <= diagnosis.detection_time <= 5.0 + within
    assert diagnosis.isolation.actuator == 2


def test_a_noisy_ploe_is_estimated_past_its_early_cleared_window(noisy_schemes):
    """A rudder's 35 % PLOE under noise and the sines: the detector's residual, which
    follows the command, stays below its threshold for a second 0.3 s after the alarm,
    so the fault window by the clear rule closes there; the reconstruction still follows
    (lambda - 1) u to the end (ploe_extent), and the estimate spans it."""
    sensors, schemes = noisy_schemes
    scheme, simulator = schemes["sines"]
    scenario = Scenario(duration=12.0, dt=0.01, sensors=sensors, seed=31, maneuver="sines",
                        faults=(PLOE(3, 5.0, 12.0, effectiveness=0.65),))
    d = scheme.diagnose(simulator.run(scenario))
    assert d.detected and d.isolation.actuator == 3
    cleared = fault_window_end(d.t, d.residual, d.threshold, d.detection_time,
                               scheme.settings.clear_time)
    assert cleared - d.detection_time < 0.5
    assert d.estimate.kind == "ploe" and d.estimate.samples > 500
    assert d.estimate.lam == pytest.approx(0.65, abs=0.05)


# ------------------------------------------------------------------ unmeasured states
def test_unmeasured_states_converge_within_five_seconds(loop):
    """The paper's Fig. 2 claim, noise-free: from an initial error of 0.005 rad in beta and
    gamma_v every state's estimation error is below 1e-3 rad (or rad/s) from t = 5 s."""
    scheme = build_scheme(loop.linear)
    assert np.max(scheme.detector.sliding_poles.real) <= -2.0 + 1e-6
    simulator = loop.simulator(observers=scheme.observers())
    result = simulator.run(Scenario(duration=20.0, dt=0.002,
                                    initial_state=(0.0, 0.0, 0.0, 0.0, 0.005, 0.005)))
    error = result.observers["smo"].xhat - result.x_deviation
    assert np.max(np.abs(error[:, 4:])[result.t <= 0.01]) > 4e-3  # it starts 0.005 off
    assert np.max(np.abs(error[result.t >= 5.0])) < 1e-3
