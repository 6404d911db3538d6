"""Residuals, thresholds, decisions, isolation, estimation and metrics (issue: FDI)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smofdi.detection import (
    Threshold,
    calibrate_threshold,
    decide,
    estimate_fault,
    moving_rms,
    run_metrics,
    summarise,
)
from smofdi.detection.calibration import calibrated_scheme, random_initial_state
from smofdi.detection.estimation import ploe_extent
from smofdi.detection.isolation import isolate
from smofdi.detection.residuals import low_pass, moving_mean, whitened
from smofdi.faults import PLOE, Stuck
from smofdi.simulation import Scenario

X0 = (0.01, -0.01, 0.01, 0.005, 0.005, 0.005)


# ---------------------------------------------------------------- command correlation
def test_the_command_correlation_of_a_ploe_is_its_lost_share_times_the_command_rms():
    """``g_hat = Theta0 u + (lambda - 1) u_2`` on two actuators: actuator 2's statistic is
    ``(1 - lambda)`` times its command's RMS over the window, actuator 1's zero; and for any
    reconstruction the statistic is bounded by the RMS of what ``Theta0`` leaves
    (Cauchy-Schwarz)."""
    from smofdi.detection.correlation import correlation_statistic

    t = np.linspace(0.0, 10.0, 1001)
    u = np.column_stack([0.02 * np.sin(1.3 * t), 0.05 * np.sin(2 * np.pi * 0.5 * t + 0.4)])
    gain = np.array([[-0.3, 0.1], [0.05, -0.2]])
    lam = 0.4
    g_hat = u @ gain.T + np.column_stack([np.zeros(t.size), (lam - 1.0) * u[:, 1]])
    stat = correlation_statistic(t, g_hat, u, gain, window=2.0)
    rms = moving_rms(t, u[:, 1], 2.0)
    np.testing.assert_allclose(stat[t > 2, 1], (1.0 - lam) * rms[t > 2], rtol=1e-12)
    np.testing.assert_allclose(stat[:, 0], 0.0, atol=1e-15)
    rng = np.random.default_rng(11)
    g_hat = rng.normal(0.0, 0.01, (t.size, 2))
    stat = correlation_statistic(t, g_hat, u, gain, window=2.0)
    left = moving_rms(t, g_hat - u @ gain.T, 2.0)
    assert np.all(stat <= left * (1 + 1e-12))


def test_the_command_correlation_is_exact_in_the_quiet_after_a_manoeuvre():
    """Against window sums taken one by one on an uneven grid: a large command for 5 s,
    then one a billion times smaller. Running-sum differences lose that quiet window to
    cancellation; the statistic must stay the window's own and within the Cauchy-Schwarz
    bound ``rms(g_hat - Theta0 u)``."""
    from smofdi.detection.correlation import correlation_statistic

    rng = np.random.default_rng(13)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.015, 1500))])
    u = np.where(t[:, None] < 5.0, 0.1, 1e-10) * rng.normal(size=(t.size, 2))
    g_hat = 0.3 * u + 1e-12 * rng.normal(size=(t.size, 2))
    gain = np.diag([0.3, 0.2])
    stat = correlation_statistic(t, g_hat, u, gain, window=1.0)
    left = g_hat - u @ gain.T
    for i in range(1, t.size, 37):
        s = np.flatnonzero(t >= t[i] - 1.0)[0]
        if s == i:
            continue
        dt = np.diff(t[s:i + 1])
        span = t[i] - t[s]
        cross = (left[s + 1:i + 1] * u[s + 1:i + 1] * dt[:, None]).sum(0) / span
        power = (u[s + 1:i + 1] ** 2 * dt[:, None]).sum(0) / span
        np.testing.assert_allclose(stat[i], np.abs(cross) / np.sqrt(power), rtol=1e-9)
        bound = np.sqrt((left[s + 1:i + 1] ** 2 * dt[:, None]).sum(0) / span)
        assert np.all(stat[i] <= bound * (1 + 1e-9))


def test_the_command_gain_is_the_least_squares_gain_pooled_over_flights():
    from smofdi.detection.correlation import command_gain

    rng = np.random.default_rng(12)
    gain = np.array([[-0.6, 0.0, -0.25], [0.01, -0.18, 0.0], [-0.3, 0.01, -0.1]])
    flights = [rng.normal(size=(n, 3)) for n in (300, 500)]
    np.testing.assert_allclose(command_gain((u @ gain.T, u) for u in flights), gain,
                               atol=1e-12)
    with pytest.raises(ValueError, match="do not move every actuator"):
        command_gain([(np.zeros((50, 2)), np.column_stack([np.ones(50), np.zeros(50)]))])


def test_a_threshold_keeps_its_command_correlation_test_through_json():
    th = Threshold(1.5, command_gain=[[-0.5, 0.0], [0.1, -0.2]], command_levels=[0.01, 0.02])
    assert Threshold(**th.to_dict()) == th
    assert "command_gain" not in Threshold(1.5, 0.01).to_dict()  # unchanged without it
    with pytest.raises(ValueError, match="both its gain and its levels"):
        Threshold(1.5, command_gain=[[1.0]])


# ---------------------------------------------------------------- evaluation functions
def test_moving_rms_of_a_sine_over_whole_periods_is_amplitude_over_root_two():
    t = np.linspace(0.0, 10.0, 10001)
    r = moving_rms(t, 3.0 * np.sin(2 * np.pi * t), window=2.0)
    np.testing.assert_allclose(r[t >= 2.0], 3.0 / math.sqrt(2.0), rtol=2e-3)
    np.testing.assert_allclose(moving_rms(t, np.full(t.size, -2.0), 0.5)[1:], 2.0, rtol=1e-12)


def test_moving_mean_is_the_time_weighted_mean_over_the_trailing_window():
    """Against a sample-by-sample sum (each value held over the interval ending at it), on
    an uneven grid, per column; and the whitened statistic is the scaled norm of it."""
    rng = np.random.default_rng(4)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.001, 0.03, 400))])
    values = rng.normal(size=(t.size, 3))
    window = 0.2
    mean = moving_mean(t, values, window)
    for i in range(0, t.size, 37):
        inside = (t > t[i] - window - 1e-15) & (t <= t[i])
        first = np.flatnonzero(inside)[0]
        if first == i:
            np.testing.assert_allclose(mean[i], values[i])
            continue
        dt = np.diff(t[first:i + 1])
        expected = (values[first + 1:i + 1] * dt[:, None]).sum(axis=0) / (t[i] - t[first])
        np.testing.assert_allclose(mean[i], expected, rtol=1e-12)
    scale = np.array([1.0, 2.0, 4.0])
    np.testing.assert_allclose(whitened(t, values, window, scale),
                               np.linalg.norm(mean / scale, axis=1), rtol=1e-14)


def test_low_pass_step_response_is_one_minus_exponential():
    t = np.linspace(0.0, 2.0, 2001)
    step = np.ones_like(t)
    step[0] = 0.0
    np.testing.assert_allclose(low_pass(t, step, 0.3), 1.0 - np.exp(-t / 0.3), atol=1e-12)


# ---------------------------------------------------------------- decisions
def test_decision_honours_arming_persistence_and_latching():
    t = np.arange(0.0, 10.0, 0.01)
    r = np.zeros_like(t)
    r[(t >= 0.5) & (t < 0.8)] = 5.0  # during the arming time: ignored
    r[(t >= 3.0) & (t < 3.03)] = 5.0  # too short for the persistence: ignored
    r[(t >= 6.0) & (t < 6.5)] = 5.0  # raises
    r[(t >= 8.0) & (t < 9.0)] = 5.0  # a second crossing
    threshold = np.ones_like(t)
    alarms = decide(t, r, threshold, residual="r", arming_time=1.0, persistence=0.05)
    assert len(alarms) == 1
    assert alarms[0].onset == pytest.approx(6.0) and alarms[0].time == pytest.approx(6.05)
    assert alarms[0].residual == "r" and alarms[0].value == 5.0 and alarms[0].threshold == 1.0
    all_alarms = decide(t, r, threshold, residual="r", arming_time=1.0, persistence=0.05,
                        latch=False)
    assert [a.onset for a in all_alarms] == pytest.approx([6.0, 8.0])


def test_adaptive_threshold_scales_with_the_command():
    threshold = Threshold(level=0.01, reference=0.02)
    np.testing.assert_allclose(threshold.values(np.array([0.0, 0.02, 0.04])), [0.01, 0.02, 0.03])
    assert not Threshold(0.01).adaptive
    np.testing.assert_allclose(Threshold(0.01).values(np.ones(3)), 0.01)


def test_calibration_takes_the_quantile_of_peaks_times_the_margin():
    peaks = np.arange(1.0, 101.0)
    assert calibrate_threshold(peaks, 0.1, margin=1.0).level == 91.0
    assert calibrate_threshold(peaks, 0.0, margin=1.5).level == 150.0
    with pytest.raises(ValueError):
        calibrate_threshold([], 0.01)


# ---------------------------------------------------------------- estimation
@pytest.mark.parametrize("lam, offset, kind", [(0.2, 0.0, "ploe"), (0.0, 0.006, "stuck"),
                                               (1.0, 0.004, "bias")])
def test_estimation_recovers_lambda_and_offset(lam, offset, kind):
    rng = np.random.default_rng(3)
    u_c = 0.01 * np.sin(np.linspace(0, 12, 600))
    g = (lam - 1.0) * u_c + offset + rng.normal(0, 1e-5, u_c.size)
    estimate = estimate_fault(g, u_c)
    assert estimate.kind == kind
    assert abs(estimate.lam - lam) <= 4 * estimate.lam_std + 1e-12
    assert abs(estimate.offset - offset) <= 4 * estimate.offset_std + 1e-12
    assert estimate.lam_std < 0.01


def test_the_extent_of_a_ploe_that_ends_is_where_its_model_stops_explaining():
    """g_hat = (lambda - 1) u_l up to sample 700 of 1000, then zero (the fault has gone)
    while the command goes on: the two-segment model's best split is at 700 (within the
    noise's few samples); a PLOE to the end spans everything; a flat reconstruction (no
    PLOE in any prefix) gives all the samples."""
    rng = np.random.default_rng(8)
    t = np.linspace(0.0, 10.0, 1000)
    u = 0.01 * np.sin(2.0 * np.pi * 0.31 * t) + 0.005 * np.sin(2.0 * np.pi * 0.73 * t)
    g = -0.5 * u + rng.normal(0.0, 2e-4, t.size)
    ended = np.where(np.arange(t.size) < 700, g, rng.normal(0.0, 2e-4, t.size))
    assert abs(ploe_extent(ended, u) - 700) <= 15
    assert ploe_extent(g, u) >= 990
    assert ploe_extent(np.zeros(t.size), u) == t.size
    assert ploe_extent(+0.5 * u, u) == t.size  # lambda > 1: no PLOE


def test_estimation_refuses_to_separate_lambda_from_a_flat_command():
    u_c = np.full(200, 1e-3)
    assert estimate_fault(-0.8 * u_c, u_c).kind == "unknown"


def test_a_drift_is_told_from_a_bias_and_a_stuck_surface():
    """g_hat = b + r t with a moving command: drift, with the rate; the same ramp without
    the command's share is not read as a stuck surface that the command follows."""
    rng = np.random.default_rng(12)
    t = np.linspace(0.0, 5.0, 1000)
    u = 0.01 * np.sin(3.0 * t) - 0.004 * t  # the loop leaning against the ramp
    g = 0.001 + 0.004 * t + rng.normal(0.0, 2e-5, t.size)
    e = estimate_fault(g, u, t)
    assert e.kind == "drift" and e.rate == pytest.approx(0.004, rel=0.01)
    assert abs(e.rate - 0.004) <= 4 * e.rate_std
    flat = estimate_fault(0.003 + rng.normal(0.0, 2e-5, t.size), u, t)
    assert flat.kind == "bias" and flat.offset == pytest.approx(0.003, rel=0.01)


def _exact_least_squares(X, y):
    """The two-regressor least-squares solution and ``diag((X^T X)^-1)`` in exact rational
    arithmetic on the floats given (the normal equations, solved without rounding)."""
    from fractions import Fraction

    rows = [[Fraction(float(v)) for v in row] for row in X]
    ys = [Fraction(float(v)) for v in y]
    a = sum(r[0] * r[0] for r in rows)
    b = sum(r[0] * r[1] for r in rows)
    c = sum(r[1] * r[1] for r in rows)
    p = sum(r[0] * v for r, v in zip(rows, ys, strict=True))
    q = sum(r[1] * v for r, v in zip(rows, ys, strict=True))
    det = a * c - b * b
    return (np.array([float((c * p - b * q) / det), float((a * q - b * p) / det)]),
            np.array([float(c / det), float(a / det)]))


@pytest.mark.parametrize("spread", [1.0, 1e-2, 1e-3, 1e-5])
def test_the_two_regressor_fit_is_the_exact_least_squares_solution(spread):
    """The closed-form fit of two weighted regressors (the drift's ``[1, t - t0]``, the free
    fit's ``[u_l, 1]``) against the exact rational solution of the same floats, down to a
    command that hardly moves (``[u_l, 1]`` with condition numbers from 1.4e2 to 1.4e7):
    the parameters within ``10 cond(X) eps`` relative, as a backward-stable solver (numpy's
    SVD) is; the inverse Gram diagonal too, which ``inv(X^T X)`` misses by up to
    ``cond(X)^2 eps``; collinear columns are left to ``lstsq``."""
    from smofdi.detection.estimation import _fit, _two_regressors

    rng = np.random.default_rng(21)
    n = 400
    u = 0.01 + spread * 0.01 * np.sin(np.linspace(0.0, 9.0, n))
    w = 1.0 / np.hypot(1e-4, 0.05 * rng.normal(0.0, 0.02, n))
    X = np.column_stack([u, np.ones(n)]) * w[:, None]
    y = (-0.7 * u + 0.003 + rng.normal(0.0, 1e-5, n)) * w
    exact, gram = _exact_least_squares(X, y)
    theta, inverse = _two_regressors(X, y)
    bound = 10.0 * np.linalg.cond(X) * np.finfo(float).eps
    assert np.all(np.abs(theta - exact) <= bound * np.abs(exact))
    assert np.all(np.abs(inverse - gram) <= bound * gram)
    svd = np.linalg.lstsq(X, y, rcond=None)[0]
    assert np.all(np.abs(svd - exact) <= bound * np.abs(exact))  # the reference's own
    collinear = np.column_stack([u, 2.0 * u])
    assert _two_regressors(collinear, y) is None
    assert _two_regressors(np.column_stack([np.zeros(n), u]), y) is None
    theta, _, _ = _fit(collinear, y / w, w)  # the fit falls back to lstsq's rank decision
    assert np.allclose(theta, np.linalg.lstsq(collinear * w[:, None], y, rcond=None)[0],
                       rtol=1e-12, atol=0.0)


@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=1, max_size=60))
@settings(max_examples=200, deadline=None)
def test_the_estimators_median_is_numpys_to_the_bit(values):
    from smofdi.detection.estimation import _median

    data = np.array(values)
    assert _median(data) == float(np.median(data))
    assert math.isnan(_median(np.append(data, np.nan)))


def test_classifying_then_estimating_is_estimating():
    """``estimate_fault`` is ``fault_parameters(classify_fault(...))``: a stuck surface with
    a reconstruction to read its value from, a PLOE, and a window too short to read."""
    from smofdi.detection.estimation import classify_fault, fault_parameters

    rng = np.random.default_rng(5)
    t = np.linspace(5.0, 6.0, 101)
    u = 0.02 * np.sin(2.0 * np.pi * 1.1 * t)
    for g, values in ((0.006 - u + rng.normal(0.0, 1e-4, t.size), 0.006 - u),
                      (-0.6 * u + rng.normal(0.0, 1e-4, t.size), None),
                      (np.zeros(2), None)):
        uu, tt = u[:g.size], t[:g.size]
        classified = classify_fault(g, uu, tt, before=0.0)
        direct = estimate_fault(g, uu, tt, values=values, before=0.0)
        assert classified.kind == direct.kind
        assert fault_parameters(classified, values) == direct
    assert estimate_fault(0.006 - u + rng.normal(0.0, 1e-4, t.size), u, t,
                          values=0.006 - u).offset == pytest.approx(0.006, abs=1e-12)


# ---------------------------------------------------------------- metrics
def test_run_metrics_on_known_cases():
    fault = Stuck(2, 5.0, 10.0, value=0.006)
    m = run_metrics([fault], 5.04, isolated=2)
    assert m.detected and not m.false_alarm and not m.missed
    assert m.delay == pytest.approx(0.04) and m.correct_isolation
    early = run_metrics([fault], 3.0, isolated=2)
    assert early.false_alarm and early.missed and early.delay is None
    missed = run_metrics([fault], None)
    assert missed.missed and not missed.false_alarm
    clean = run_metrics([], None)
    assert not clean.false_alarm and not clean.faulty
    assert run_metrics([], 7.0).false_alarm
    wrong = run_metrics([fault], 5.1, isolated=1)
    assert wrong.correct_isolation is False
    # an ambiguity set holding the faulty actuator is not a correct isolation
    ambiguous = run_metrics([Stuck(4, 5.0, 10.0, value=0.006)], 5.1, isolated=3,
                            candidates=(3, 4))
    assert ambiguous.correct_isolation is False and ambiguous.ambiguous_isolation
    wrong_pair = run_metrics([fault], 5.1, isolated=3, candidates=(3, 4))
    assert wrong_pair.correct_isolation is False and wrong_pair.ambiguous_isolation is False


def test_the_second_fault_is_scored_from_its_own_estimate():
    """The first fault (by onset) is scored from ``estimate``, the second from the estimate
    the diagnosis holds for its actuator: its kind and its value against the fault's own
    model (a bias's offset; an absolute stuck value less the trim)."""
    from smofdi.detection.estimation import FaultEstimate
    from smofdi.faults import Bias

    trim = np.array([-0.05, -0.05, 0.01, -0.01])
    first = Stuck(1, 5.0, math.inf, value=-0.02)
    second = Bias(4, 7.0, math.inf, value=0.006)
    stuck = FaultEstimate("stuck", 0.0, 0.0, -0.02, 1e-4, 100)
    bias = FaultEstimate("bias", 1.0, 0.0, 0.0066, 1e-4, 100)
    m = run_metrics([second, first], 5.02, isolated=1, candidates=(1, 4), estimate=stuck,
                    trim_deflection=trim, estimates={1: stuck, 4: bias})
    assert m.fault_actuator == 1 and m.correct_isolation and m.kind_correct
    assert m.second_kind_correct and m.second_estimate_error == pytest.approx(0.0006)
    assert m.second_estimate_relative_error == pytest.approx(0.1)
    # another kind on the second surface, and a second surface the diagnosis did not
    # estimate: not scored as right, and not scored at all
    drift = FaultEstimate("drift", 1.0, 0.0, 0.006, 1e-4, 100)
    assert run_metrics([first, second], 5.02, isolated=1, estimate=stuck,
                       estimates={1: stuck, 4: drift}).second_kind_correct is False
    unscored = run_metrics([first, second], 5.02, isolated=1, estimate=stuck,
                           estimates={1: stuck, 3: bias})
    assert unscored.second_kind_correct is None and unscored.second_estimate_error is None
    # an absolute stuck value: compared as the surface's deviation from trim
    absolute = Stuck(3, 7.0, math.inf, value=0.05, absolute=True)
    held = FaultEstimate("stuck", 0.0, 0.0, 0.04, 1e-4, 100)
    scored = run_metrics([first, absolute], 5.02, isolated=1, estimate=stuck,
                         trim_deflection=trim, estimates={1: stuck, 3: held})
    assert scored.second_estimate_error == pytest.approx(0.0, abs=1e-12)


def test_stuck_values_are_scored_against_the_surface_position():
    """An absolute stuck value and a hard-over (stuck at the stop) are compared with the
    estimate as positions: the estimate is a deviation from trim, the truth converted by the
    fault's own model; the kind of a hard-over is 'stuck'."""
    from smofdi.detection.estimation import FaultEstimate
    from smofdi.faults import HardOver

    trim = np.array([-0.05, -0.05, 0.01, -0.01])
    limit = math.radians(20.0)
    estimate = FaultEstimate("stuck", 0.0, 0.0, 0.12, 1e-3, 100)  # deviation from trim
    absolute = Stuck(1, 5.0, 10.0, value=0.07, absolute=True)  # 0.07 absolute = 0.12 dev.
    m = run_metrics([absolute], 5.02, 1, (1,), estimate, trim, limit)
    assert m.estimate_error == pytest.approx(0.0, abs=1e-15) and m.kind_correct
    relative = Stuck(1, 5.0, 10.0, value=0.07)  # as a deviation: 0.05 off
    assert run_metrics([relative], 5.02, 1, (1,), estimate, trim, limit).estimate_error == \
        pytest.approx(0.05)
    hard = HardOver(3, 5.0, 10.0, direction=-1)  # -limit absolute = -limit - 0.01 deviation
    at_stop = FaultEstimate("stuck", 0.0, 0.0, -limit - 0.01, 1e-3, 100)
    m = run_metrics([hard], 5.02, 3, (3,), at_stop, trim, limit)
    assert m.estimate_error == pytest.approx(0.0, abs=1e-15) and m.kind_correct
    assert m.estimate_relative_error == pytest.approx(0.0, abs=1e-15)
    bias = FaultEstimate("bias", 1.0, 0.0, -limit - 0.01, 1e-3, 100)
    assert run_metrics([hard], 5.02, 3, (3,), bias, trim, limit).kind_correct is False


def test_summary_statistics_on_known_cases():
    fault = PLOE(2, 5.0, 10.0, effectiveness=0.2)
    metrics = [run_metrics([fault], 5.1, 2), run_metrics([fault], 5.3, 1),
               run_metrics([fault], None), run_metrics([], None), run_metrics([], 2.0)]
    s = summarise(metrics)
    assert s["runs"] == 5 and s["faulty_runs"] == 3 and s["fault_free_runs"] == 2
    assert s["detection_probability"] == pytest.approx(2 / 3)
    assert s["missed_detection_rate"] == pytest.approx(1 / 3)
    assert s["false_alarm_rate"] == pytest.approx(1 / 5)
    assert s["delay_mean"] == pytest.approx(0.2) and s["delay_max"] == pytest.approx(0.3)
    assert s["isolation_accuracy"] == pytest.approx(0.5)


# ---------------------------------------------------------------- the HSV scheme
@pytest.fixture(scope="module")
def calibrated(loop):
    return calibrated_scheme(loop, runs=40, rng=np.random.default_rng(101))


def test_calibrated_threshold_meets_its_false_alarm_target_on_fresh_runs(calibrated):
    scheme, simulator = calibrated
    rng = np.random.default_rng(202)  # fresh draws, not the calibration's
    runs = simulator.run_batch([Scenario(duration=20.0, dt=0.01,
                                         initial_state=random_initial_state(rng))
                                for _ in range(100)])
    alarms = sum(scheme.diagnose(r).detected for r in runs)
    # target 1 %: with 100 runs, 3 or more alarms would reject it at the 5 % level
    assert alarms <= 2


@pytest.mark.parametrize("actuator", [1, 2, 3, 4])
def test_paper_stuck_faults_are_detected_fast_and_isolated(calibrated, actuator):
    scheme, simulator = calibrated
    fault = Stuck(actuator, 5.0, 10.0, value=0.006)
    result = simulator.run(Scenario(duration=20.0, dt=0.01, faults=(fault,), initial_state=X0))
    diagnosis = scheme.diagnose(result)
    metrics = diagnosis.metrics([fault])
    assert metrics.detected and 0.0 <= metrics.delay <= 0.1
    isolation = diagnosis.isolation  # each input to itself, the rudders too (canted fins)
    assert isolation.candidates == (actuator,) and isolation.confidence > 0.5
    assert metrics.correct_isolation and not metrics.ambiguous_isolation
    assert diagnosis.estimate.kind == "stuck" and metrics.kind_correct
    assert diagnosis.estimate.offset == pytest.approx(0.006, abs=0.002)


def test_no_alarm_in_the_fault_free_paper_run(calibrated):
    scheme, simulator = calibrated
    result = simulator.run(Scenario(duration=20.0, dt=0.01, initial_state=X0))
    assert not scheme.diagnose(result).detected


@pytest.fixture(scope="module")
def excited(calibrated, loop):
    """The scheme calibrated on runs with the sines manoeuvre."""
    return calibrated_scheme(loop, runs=30, rng=np.random.default_rng(303), maneuver="sines",
                             scheme=calibrated[0])


def test_large_ploe_is_detected_and_excitation_makes_small_ploe_clear(calibrated, excited):
    scheme, simulator = calibrated
    for lam in (0.2, 0.4):  # the paper's 80 % and 60 % PLOE on input 2
        fault = PLOE(2, 5.0, 10.0, effectiveness=lam)
        d = scheme.diagnose(simulator.run(Scenario(duration=20.0, dt=0.01, faults=(fault,),
                                                   initial_state=X0)))
        assert d.detected and d.isolation.actuator == 2
        assert d.estimate.lam == pytest.approx(lam, abs=0.05)
    small = PLOE(2, 5.0, 10.0, effectiveness=0.8)  # 20 % PLOE: u_c ~ 0 at the fault time
    quiet = scheme.diagnose(simulator.run(Scenario(duration=20.0, dt=0.01, faults=(small,),
                                                   initial_state=X0)))
    excited, sim = excited
    d = excited.diagnose(sim.run(Scenario(duration=20.0, dt=0.01, faults=(small,),
                                          initial_state=X0, maneuver="sines")))
    assert d.detected and d.isolation.actuator == 2
    assert d.estimate.kind == "ploe"
    assert d.estimate.lam == pytest.approx(0.8, abs=0.05)
    # without excitation the 20 % loss is seen late, if at all
    quiet_delay = quiet.metrics([small]).delay if quiet.detected else math.inf
    assert d.metrics([small]).delay < 0.2 < quiet_delay


@pytest.mark.parametrize("actuator, lam", [(3, 0.2), (4, 0.5), (4, 0.2)])
def test_a_ploe_is_estimated_over_the_whole_fault_window(excited, actuator, lam):
    """A PLOE's effectiveness shows only as the command sweeps: over the first second of
    the sines manoeuvre a rudder's 80 % PLOE looks stuck and its 50 % one unknown; over the
    whole fault window (7 s) the kind is right and lambda within 0.05."""
    scheme, simulator = excited
    fault = PLOE(actuator, 5.0, 12.0, effectiveness=lam)
    d = scheme.diagnose(simulator.run(Scenario(duration=12.0, dt=0.01, faults=(fault,),
                                               initial_state=X0, maneuver="sines")))
    assert d.detected and d.isolation.actuator == actuator
    assert d.estimate.kind == "ploe" and d.estimate.samples > 1000
    assert d.estimate.lam == pytest.approx(lam, abs=0.05)


@pytest.mark.parametrize("actuator", [3, 4])
def test_a_small_rudder_ploe_is_isolated_to_exactly_its_input(excited, actuator):
    """A 20 % rudder PLOE under the sines: over the half second after the alarm the flap on
    the same side explains the injection nearly as well (candidates {1, 3} or {2, 4}); over
    the whole fault window only the rudder does, and its PLOE is estimated."""
    scheme, simulator = excited
    fault = PLOE(actuator, 5.0, 12.0, effectiveness=0.8)
    result = simulator.run(Scenario(duration=12.0, dt=0.01, faults=(fault,), initial_state=X0,
                                    maneuver="sines"))
    d = scheme.diagnose(result)
    first = isolate(result.t, {i: result.observers[o.name] for i, o in scheme.bank.items()},
                    scheme.bank, d.detection_time, scheme.settings.isolation_window)
    assert len(first.candidates) == 2 and first.actuator == actuator
    assert d.isolation.actuator == actuator and d.isolation.candidates == (actuator,)
    assert d.metrics([fault]).correct_isolation and not d.metrics([fault]).ambiguous_isolation
    assert d.estimate.kind == "ploe" and d.estimate.lam == pytest.approx(0.8, abs=0.05)


def test_a_stuck_surface_is_estimated_over_the_first_look(excited):
    """After a stuck rudder the loop winds its command up; the first second's estimate
    stands (over the whole window the kind comes out unknown)."""
    scheme, simulator = excited
    stuck = Stuck(3, 5.0, 12.0, value=-0.05)
    result = simulator.run(Scenario(duration=12.0, dt=0.01, faults=(stuck,), initial_state=X0,
                                    maneuver="sines"))
    d = scheme.diagnose(result)
    assert d.estimate.kind == "stuck" and d.estimate.samples < 300
    assert d.estimate.offset == pytest.approx(-0.05, rel=0.1)
    whole, _ = scheme.estimate(result, 3, d.detection_time, 12.0)
    assert whole.kind == "unknown"


def test_a_stuck_surface_the_loop_winds_up_is_told_from_a_drift_by_its_step(calibrated,
                                                                           monkeypatch):
    """A rudder stuck at 0.05-0.1 rad: the loop winds its command up at about 0.3 rad/s
    and the vehicle leaves trim (the run diverges 4.7-6.8 s later), so over the first look
    ``f - u_l`` is a ramp as a drift's reconstruction is. The step at the onset tells them
    apart: the stuck kind, its value within 10 % (read at the window's start, where the
    linear model holds). Without the reconstruction before the window the kind is drift;
    real drifts stay drifts, their rates within 5 %."""
    from smofdi.faults import Drift

    scheme, simulator = calibrated
    for value in (0.1, 0.05):
        result = simulator.run(Scenario(duration=12.0, dt=0.01, initial_state=X0,
                                        faults=(Stuck(3, 5.0, 12.0, value=value),)))
        assert result.status.value == "diverged"
        d = scheme.diagnose(result)
        assert d.isolated_actuators == (3,)
        assert d.estimate.kind == "stuck" and d.estimate.offset == pytest.approx(value, rel=0.1)
        with monkeypatch.context() as patch:  # no sample that far before the window
            patch.setattr("smofdi.detection.scheme.LOOKBACK", 1e6)
            assert scheme.diagnose(result).estimate.kind == "drift"
    for fault in (Drift(1, 5.0, 12.0, rate=0.02), Drift(4, 5.0, 12.0, rate=0.003)):
        d = scheme.diagnose(simulator.run(Scenario(duration=12.0, dt=0.01, faults=(fault,),
                                                   initial_state=X0)))
        assert d.estimate.kind == "drift" and d.estimate.rate == pytest.approx(fault.rate,
                                                                               rel=0.05)


def test_calibration_on_runs_shorter_than_the_arming_time_is_refused(calibrated):
    scheme, simulator = calibrated
    short = simulator.run(Scenario(duration=1.0, dt=0.01, initial_state=X0))
    with pytest.raises(ValueError, match=r"longer than the arming time \(2 s\)"):
        scheme.calibrate([short])


def test_an_interval_holding_both_0_and_1_is_not_called_stuck():
    """lambda_hat = 0.94 +- 0.46 (a healthy gain the window cannot pin down) must not be
    classified stuck, although 0 lies within three standard errors."""
    rng = np.random.default_rng(8)
    n = 200
    u_c = 0.002 * np.sin(np.linspace(0.0, 6.0, n))
    g_hat = (0.94 - 1.0) * u_c + rng.normal(0.0, 8.5e-3, n)
    X = np.column_stack([u_c, np.ones(n)])  # the free fit by plain least squares
    coef, rss, *_ = np.linalg.lstsq(X, g_hat, rcond=None)
    std = np.sqrt(rss[0] / (n - 2) * np.linalg.inv(X.T @ X)[0, 0])
    low, high = 1 + coef[0] - 3 * std, 1 + coef[0] + 3 * std
    assert low < 0.0 < 1.0 < high and std < 0.5  # the case the rule is about
    assert estimate_fault(g_hat, u_c).kind != "stuck"
    # a real stuck fault (lambda = 0, the interval far from 1) still is
    stuck = estimate_fault(-u_c + 0.006 + rng.normal(0.0, 1e-5, n), u_c)
    assert stuck.kind == "stuck" and abs(stuck.offset - 0.006) < 1e-4


def test_a_failed_bank_design_is_recorded_not_fatal(loop, monkeypatch):
    """An LMI failure of one isolation observer leaves the scheme usable: the actuator is
    reported as without observer (with the reason), the others are designed."""
    import smofdi.detection.scheme as scheme_module
    from smofdi.errors import LMIError

    real = scheme_module.design_smo

    def failing(*args, unknown_input="actuators", **kwargs):
        if unknown_input.startswith("actuators:3"):
            raise LMIError("the solver did not converge")
        return real(*args, unknown_input=unknown_input, **kwargs)

    monkeypatch.setattr(scheme_module, "design_smo", failing)
    with pytest.warns(UserWarning, match=r"no isolation observer for actuator\(s\) \[3\]"):
        scheme = scheme_module.build_scheme(loop.linear)
    assert sorted(scheme.bank) == [1, 2, 4] and "did not converge" in scheme.unavailable[3]
    simulator = loop.simulator(observers=scheme.observers())
    calibrated = scheme.calibrate(simulator.run_batch(
        [Scenario(duration=4.0, dt=0.005, initial_state=X0)]))
    diagnosis = calibrated.diagnose(simulator.run(Scenario(
        duration=7.0, dt=0.005, faults=(Stuck(1, 5.0, 7.0, value=0.006),))))
    assert diagnosis.isolation.actuator == 1
    assert diagnosis.to_dict()["actuators_without_observer"] == [3]


def test_isolation_under_noise_averages_the_injection_before_its_norm():
    """Two observers, each holding one output channel's unknown input; the fault enters
    channel 1 (0.003) under white noise of 0.01 on both. The mean of the raw norms cannot
    tell the observers apart; averaging the unmatched vector over 0.4 s first can."""
    from types import SimpleNamespace

    from smofdi.detection.isolation import isolate

    rng = np.random.default_rng(31)
    t = np.arange(0.0, 2.0, 0.001)
    nu = np.column_stack([0.003 + rng.normal(0, 0.01, t.size), rng.normal(0, 0.01, t.size)])
    designs = {1: SimpleNamespace(E2=np.array([[1.0], [0.0]])),
               2: SimpleNamespace(E2=np.array([[0.0], [1.0]]))}
    results = {i: SimpleNamespace(nu=nu, fault_estimate=nu @ np.linalg.pinv(d.E2).T)
               for i, d in designs.items()}
    raw = isolate(t, results, designs, 1.0, 0.5)
    assert raw.candidates == (1, 2)  # ambiguous: the noise dominates each sample's norm
    smoothed = isolate(t, results, designs, 1.0, 0.5, smoothing=0.4)
    assert smoothed.actuator == 1 and smoothed.candidates == (1,)
    assert smoothed.confidence > 0.5
    # the scores are the trailing means over the whole record, read over the window (the
    # isolation averages only the samples the window's means need), on a grid with a
    # finer stretch too and for windows that start within one smoothing of the record's start
    from smofdi.detection.residuals import moving_mean, unmatched_injection

    uneven = np.concatenate([t[:800], t[800] + np.arange(0.0, 0.2, 0.0002), t[1000:]])
    wiggle = np.column_stack([np.interp(uneven, t, nu[:, 0]), np.interp(uneven, t, nu[:, 1])])
    for grid, signal in ((t, nu), (uneven, wiggle)):
        runs = {i: SimpleNamespace(nu=signal, fault_estimate=signal @ np.linalg.pinv(d.E2).T)
                for i, d in designs.items()}
        for start in (0.1, 0.75, 1.5):
            inside = (grid >= start) & (grid <= start + 0.5)
            got = isolate(grid, runs, designs, start, 0.5, smoothing=0.4).residuals
            for i in designs:
                whole = moving_mean(grid, unmatched_injection(runs[i], designs[i]), 0.4)
                expected = float(np.mean(np.linalg.norm(whole[inside], axis=1)))
                assert got[i] == pytest.approx(expected, rel=1e-12, abs=0.0)


def test_failed_single_and_pair_designs_are_both_recorded(loop, monkeypatch):
    """A pair observer that cannot be designed is recorded beside a single one (keys of
    both kinds in ``unavailable``); the warning names both and the scheme still builds."""
    import smofdi.detection.scheme as scheme_module
    from smofdi.errors import LMIError

    real = scheme_module.design_smo

    def failing(*args, unknown_input="actuators", **kwargs):
        if unknown_input.startswith(("actuators:4", "actuators:1,3")):
            raise LMIError("the solver did not converge")
        return real(*args, unknown_input=unknown_input, **kwargs)

    monkeypatch.setattr(scheme_module, "design_smo", failing)
    with pytest.warns(UserWarning, match=r"actuator\(s\) \[\(1, 3\), 4\]"):
        scheme = scheme_module.build_scheme(loop.linear, multiple_faults=True)
    assert sorted(scheme.bank) == [1, 2, 3] and sorted(scheme.pairs) == [(1, 2), (2, 3)]
    assert scheme.without_observer == (4,) and (1, 3) in scheme.unavailable


def test_range_max_is_the_maximum_of_each_slice():
    from smofdi.detection.residuals import range_max

    rng = np.random.default_rng(5)
    values = rng.normal(size=200)
    starts = rng.integers(0, 200, 50)
    stops = np.minimum(starts + rng.integers(0, 20, 50), 200)
    expected = [np.max(values[a:b]) if b > a else np.inf for a, b in zip(starts, stops, strict=True)]
    np.testing.assert_array_equal(range_max(values, starts, stops), expected)
