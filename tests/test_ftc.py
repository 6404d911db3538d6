"""Fault-tolerant control: the allocation against QP solvers and closed forms, compensation
against the fault-free response, engagement only after an alarm, the conservative
allocation of an ambiguous isolation, and the reconfigured HSV."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smofdi.design.allocation import allocate, attainable, reconfigure, regularisation
from smofdi.design.lqr import design_lqr
from smofdi.faults import Stuck
from smofdi.simulation import LinearLoop, Scenario, Uncertainty
from smofdi.simulation.allocation import box_qp


def _box_qp(H, g, lower, upper):
    m = g.size
    x = np.empty(m)
    code = box_qp(H, g, lower, upper, x, np.empty((m, m + 2)), np.empty(m),
                  np.zeros(m, np.int64), np.zeros(m, np.int64))
    return x, code


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 4), held=st.booleans())
def test_the_loop_allocation_is_the_qp_solution(seed, m, held):
    """The compiled active-set enumeration returns the minimiser daqp and OSQP find."""
    import qpsolvers

    rng = np.random.default_rng(seed)
    Bv = rng.normal(size=(3, m))
    lam = rng.uniform(0.0, 1.0, m)
    A = Bv * lam
    H = A.T @ A + regularisation(Bv) * 1e3 * np.eye(m)
    g = rng.normal(size=m)
    lower = -rng.uniform(0.05, 0.5, m)
    upper = rng.uniform(0.05, 0.5, m)
    if held:
        lower[0] = upper[0] = rng.uniform(lower[0], upper[0])
    x, code = _box_qp(H, g, lower, upper)
    assert code > 0
    assert np.all(x >= lower - 1e-12) and np.all(x <= upper + 1e-12)
    # the solvers' points, put back inside the box they may leave by their tolerance
    reference = np.clip(qpsolvers.solve_qp(H, g, lb=lower, ub=upper, solver="daqp"), lower,
                        upper)
    cost = lambda u: 0.5 * u @ H @ u + g @ u  # noqa: E731
    assert cost(x) <= cost(reference) + 1e-12 * max(1.0, abs(cost(reference)))
    np.testing.assert_allclose(x, reference, atol=1e-6)
    loose = np.clip(qpsolvers.solve_qp(H, g, lb=lower, ub=upper, solver="osqp", eps_abs=1e-10,
                                       eps_rel=1e-10, max_iter=200000), lower, upper)
    assert cost(x) <= cost(loose) + 1e-12 * max(1.0, abs(cost(loose)))


def test_allocation_meets_the_moments_within_the_limits():
    rng = np.random.default_rng(4)
    Bv = rng.normal(size=(3, 4))
    u_true = rng.uniform(-0.1, 0.1, 4)
    v = Bv @ u_true
    out = allocate(Bv, v, -0.3, 0.3)
    assert out.feasible
    np.testing.assert_allclose(out.moment, v, atol=1e-7)
    assert np.all(np.abs(out.u) <= 0.3 + 1e-12)
    # a stuck surface (lambda 0) at a known position: the others make up its moment
    lam = np.array([1.0, 1.0, 0.0, 1.0])
    f = np.array([0.0, 0.0, 0.05, 0.0])
    out = allocate(Bv, v, -0.3, 0.3, lam=lam, f=f)
    assert out.feasible
    np.testing.assert_allclose(Bv @ (lam * out.u + f), v, atol=1e-7)


def test_an_unattainable_moment_reports_its_deficit():
    # one surface of effectiveness 2 with travel 0.2 asked for 1: closed form u = 0.2,
    # deficit 1 - 0.4
    out = allocate([[2.0]], [1.0], -0.2, 0.2)
    assert not out.feasible
    np.testing.assert_allclose(out.u, [0.2], atol=1e-9)
    np.testing.assert_allclose(out.deficit, [0.6], atol=1e-8)
    # two surfaces on one axis, one stuck at 0.3 (moment 0.3), the other of travel 0.1
    check = attainable([[1.0, 1.0]], [-0.1, -0.1], [0.1, 0.1], lam=[0.0, 1.0], f=[0.3, 0.0],
                       travel=1.0)
    assert not check.feasible
    np.testing.assert_allclose(check.deficit, [-0.2], atol=1e-8)
    assert attainable([[1.0, 1.0]], [-0.4, -0.4], [0.4, 0.4], lam=[0.0, 1.0],
                      f=[0.3, 0.0]).feasible


def _redundant_loop():
    """Two states, three surfaces, the third with the effect of the first two together."""
    A = np.array([[-0.2, 1.0], [0.3, -0.1]])
    B = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    C = np.eye(2)
    K = design_lqr(A, B).K
    return A, B, C, LinearLoop(A, B, C, np.zeros((2, 0)), K, position_limit=1.0)


def _scenario(faults=(), duration=8.0):
    return Scenario(duration=duration, dt=0.01, faults=faults, initial_state=(0.1, -0.05),
                    uncertainty=Uncertainty.none(0))


def test_an_allocation_with_nothing_failed_is_the_nominal_loop():
    A, B, C, plant = _redundant_loop()
    free = plant.run(_scenario())
    rc = reconfigure(A, B, plant.K, engage=0.0, actuators=(), mode="bias", lam=1.0, f=0.0,
                     lower=-1.0, upper=1.0, state_names=plant.state_names, transition=0.0)
    same = plant.run(_scenario(), reconfiguration=rc)
    assert np.max(np.abs(same.x - free.x)) < 1e-9
    assert np.max(np.abs(same.u_c - free.u_c)) < 1e-8  # the QP solver's tolerance in u_t


def test_compensating_a_known_stuck_value_restores_the_fault_free_response():
    A, B, C, plant = _redundant_loop()
    free = plant.run(_scenario())
    stuck = (Stuck(actuator=3, start=2.0, value=0.2),)
    faulty = plant.run(_scenario(stuck))
    assert np.max(np.abs(faulty.x - free.x)) > 0.05  # the fault matters
    rc = reconfigure(A, B, plant.K, engage=2.0, actuators=(3,), mode="stuck",
                     lam=[1.0, 1.0, 0.0], f=[0.0, 0.0, 0.2], lower=-1.0, upper=1.0,
                     state_names=plant.state_names, transition=0.0)
    assert rc.feasible and rc.stable
    restored = plant.run(_scenario(stuck), reconfiguration=rc)
    assert np.max(np.abs(restored.x - free.x)) < 1e-6
    # the compiled command is the qpsolvers allocation of the LQR's moments
    after = restored.t > 2.0
    u0 = -restored.x[after] @ plant.K.T
    for k in np.flatnonzero(after)[::97]:
        j = int(np.searchsorted(np.flatnonzero(after), k))
        # min ||B Lambda (u - u_t) - B u0||^2 + eps ||u - u_t - u0||^2 within the travel
        out = allocate(B, B @ u0[j] + B @ (rc.lam * rc.trim), -1.0, 1.0, lam=rc.lam,
                       preferred=rc.trim + u0[j])
        np.testing.assert_allclose(restored.u_c[k, :2], out.u[:2], atol=1e-7)


def test_an_ambiguous_isolation_holds_every_candidate():
    """Surfaces 3 and 4 of this plant have the same effect: the data cannot say which is
    stuck. Holding both still and compensating as the best candidate says is right whichever
    it is; trusting the best candidate and moving the other is not."""
    A = np.array([[-0.2, 1.0], [0.3, -0.1]])
    B = np.array([[1.0, 0.0, 0.5, 0.5], [0.0, 1.0, 1.0, 1.0]])
    K = design_lqr(A, B).K
    plant = LinearLoop(A, B, np.eye(2), np.zeros((2, 0)), K, position_limit=1.0)
    model = {"lam": [1.0, 1.0, 0.0, 1.0], "f": [0.0, 0.0, 0.15, 0.0], "lower": -1.0,
             "upper": 1.0, "state_names": plant.state_names, "transition": 0.0}
    conservative = reconfigure(A, B, K, engage=2.0, actuators=(3, 4), mode="conservative",
                               held={3: 0.0, 4: 0.0}, **model)
    np.testing.assert_array_equal(conservative.lower[2:], conservative.upper[2:])
    assert conservative.feasible and conservative.stable
    trusting = reconfigure(A, B, K, engage=2.0, actuators=(3,), mode="stuck", **model)
    errors, misled = {}, {}
    for actual in (3, 4):
        scenario = _scenario((Stuck(actuator=actual, start=2.0, value=0.15),), 20.0)
        run = plant.run(scenario, reconfiguration=conservative)
        np.testing.assert_allclose(run.u_c[run.t > 2.0][:, 2:], 0.0, atol=1e-12)
        errors[actual] = float(np.max(np.abs(run.x[-200:])))
        misled[actual] = float(np.max(np.abs(plant.run(scenario, reconfiguration=trusting
                                                       ).x[-200:])))
    assert max(errors.values()) < 1e-6  # regulated whichever candidate is stuck
    assert misled[4] > 1e-3  # the other candidate was the stuck one


# ------------------------------------------------------------------ the HSV
@pytest.fixture(scope="module")
def tolerant(loop):
    from smofdi.detection.calibration import calibrated_scheme
    from smofdi.ftc import FaultTolerantLoop

    scheme, simulator = calibrated_scheme(loop, runs=8, rng=np.random.default_rng(11),
                                          duration=30.0)
    return FaultTolerantLoop.of(scheme, simulator, loop.linear, lqr=loop.lqr)


def test_no_reconfiguration_without_an_alarm(tolerant):
    out = tolerant.run(Scenario(duration=12.0, seed=3))
    assert not out.nominal_diagnosis.detected
    assert not out.engaged and out.reason == "no alarm"
    assert out.result is out.nominal
    assert out.to_dict()["engaged_at"] is None


def test_a_stuck_rudder_is_reconfigured_and_the_vehicle_flies_on(tolerant):
    from smofdi.ftc import attitude_error, survived

    out = tolerant.run(Scenario(duration=30.0, seed=3,
                                faults=(Stuck(actuator=3, start=5.0, value=0.05),)))
    assert out.nominal.status.value == "diverged"  # the paper's warning
    rc = out.reconfiguration
    assert out.engaged and rc.actuators == (3,) and rc.mode == "stuck" and rc.feasible
    detected = out.nominal_diagnosis.detection_time
    assert 0.0 < rc.engage - detected <= 0.5
    assert abs(rc.f[2] - 0.05) < 0.005  # the estimated stuck position
    # identical to the nominal run until the flight computer engages (causality)
    before = out.nominal.t <= rc.engage
    np.testing.assert_array_equal(out.result.x[:before.sum()], out.nominal.x[before])
    rms, largest = attitude_error(out.result)
    assert out.result.status.value == "completed" and np.all(largest < 0.01)
    assert survived(out.result) and not survived(out.nominal)
    payload = out.to_dict()
    assert payload["engaged_at"] == rc.engage and payload["actuator"] == [3]
    assert payload["survived"] and not payload["survived_without_ftc"]


def test_surfaces_that_cannot_hold_trim_are_reported_not_engaged(tolerant):
    # a body flap stuck 0.1 rad off trim: the rudders' pitch authority (0.127 per rad,
    # opposite on the two fins) cannot cancel its pitching moment within their travel
    out = tolerant.run(Scenario(duration=12.0, seed=3,
                                faults=(Stuck(actuator=1, start=5.0, value=0.1),)))
    assert not out.engaged and out.reason == "infeasible"
    payload = out.to_dict()
    assert payload["feasible"] is False and payload["moment_deficit_norm"] > 1e-3
    assert out.result is out.nominal
    rc = out.refused
    # the deficit is the residual of the vehicle's moment equations at the commands found
    residual = tolerant.trim_moments(rc.lam * rc.trim + rc.f)
    np.testing.assert_allclose(-residual, rc.check.deficit, atol=1e-12)
    # and what no command within the travel makes up: the linear model (another solver)
    # agrees it is unattainable, and no sampled command does better
    linear = attainable(rc.Bv, rc.lower, rc.upper, lam=rc.lam, f=rc.f, solver="clarabel")
    assert not linear.feasible and linear.deficit_norm > 1e-3
    rng = np.random.default_rng(5)
    lo, hi = 0.9 * rc.lower, 0.9 * rc.upper
    samples = rng.uniform(lo, hi, size=(400, 4))
    best = min(np.linalg.norm(tolerant.trim_moments(rc.lam * u + rc.f)) for u in samples)
    assert best >= payload["moment_deficit_norm"] * (1 - 1e-6)
    assert not math.isnan(best)


def test_window_moments_are_the_plants_own_equations(tolerant):
    """The compiled moments of a hypothesis window equal eq. (1) evaluated by the model's
    own (Python) dynamics along the same Heun integration of the unmeasured states."""
    from smofdi.ftc import MomentWindow, until

    run = tolerant.simulator.run(Scenario(duration=6.0, seed=3,
                                          faults=(Stuck(actuator=2, start=5.0, value=0.03),)))
    alarm = tolerant.scheme.diagnose(run).alarms[0]
    window = MomentWindow.of(tolerant, until(run, alarm.time + 0.3), alarm.onset, 40)
    rng = np.random.default_rng(4)
    u = window.u_c + rng.normal(scale=0.01, size=window.u_c.shape)
    dynamics = tolerant.simulator.dynamics
    x = window.seen[0].copy()
    x[window.hidden] = window.z0
    expected = []
    for q in range(u.shape[0]):  # the rule written out, with the model's dynamics
        rate = dynamics(0.0, window.x_op + x, window.u_op + u[q])
        expected.append(rate[window.rows])
        if q + 1 == u.shape[0]:
            break
        ahead = window.seen[q + 1].copy()
        ahead[window.hidden] = x[window.hidden] + window.dt[q] * rate[window.hidden]
        rate_ahead = dynamics(0.0, window.x_op + ahead, window.u_op + u[q + 1])
        hidden = x[window.hidden] + 0.5 * window.dt[q] * (rate + rate_ahead)[window.hidden]
        x = window.seen[q + 1].copy()
        x[window.hidden] = hidden
    from smofdi.ftc import window_moments

    got = window_moments(window.plant, window.scratch, window.x_op, window.u_op, window.seen,
                         window.hidden, window.z0, u, window.dt, window.rows)
    np.testing.assert_allclose(got, np.array(expected), rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(got)) > 1e-3  # the window holds the fault's moments
    # and the attainable-moment check's moments at trim, by the same compiled plant
    pk = tolerant.simulator.packed
    rows = list(window.rows)
    for deflection in rng.normal(scale=0.05, size=(3, 4)):
        moved = dynamics(0.0, pk.loop.x_op, pk.loop.u_op + deflection)[rows]
        np.testing.assert_allclose(tolerant.trim_moments(deflection),
                                   moved - dynamics(0.0, pk.loop.x_op, pk.loop.u_op)[rows],
                                   rtol=1e-12, atol=1e-12)


def test_moment_hypotheses_find_a_large_stuck_rudder(tolerant):
    """A rudder stuck 0.2 rad off trim moves its pitching moment far from B's column (the
    fin's moment grows with the square of the deflection): the plant's own equations still
    name it and its position."""
    from smofdi.ftc import until

    run = tolerant.simulator.run(Scenario(duration=6.0, seed=3,
                                          faults=(Stuck(actuator=3, start=5.0, value=0.2),)))
    alarm = tolerant.scheme.diagnose(run).alarms[0]
    tests = tolerant.moment_hypotheses(until(run, alarm.time + 0.3), alarm.onset)
    ranked = sorted(tests, key=lambda key: tests[key][1])
    assert ranked[0] == (3, "stuck")
    assert abs(tests[(3, "stuck")][0] - 0.2) < 0.005
    others = min(cost for key, (_, cost) in tests.items() if key[0] != 3)
    assert others > 10 * tests[(3, "stuck")][1]


def test_simulate_ftc_json_and_plot(tmp_path):
    import json
    import subprocess
    import sys

    plot = tmp_path / "ftc.png"
    done = subprocess.run(
        [sys.executable, "-m", "smofdi.cli", "simulate", "--duration", "30", "--fault",
         "stuck:3:0.05:5:inf", "--ftc", "--calibration-runs", "4", "--json", "--plot",
         str(plot)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    payload = json.loads(done.stdout)
    ftc = payload["ftc"]
    assert ftc["actuator"] == [3] and ftc["mode"] == "stuck" and ftc["feasible"] is True
    assert 0 < ftc["engaged_at"] - payload["detection_time"] <= 0.5
    assert payload["status"] == "completed"
    assert max(payload["attitude_error_max"]) < 0.01
    assert len(payload["attitude_error_rms"]) == 3
    assert ftc["survived"] and not ftc["survived_without_ftc"]
    assert plot.stat().st_size > 10_000


FTC_CAMPAIGN = """
[campaign]
name = "ftc-small"
seed = 5
runs = 8
duration = 14.0
chunk_size = 4
ftc = true

[detector]
calibration_runs = 4

[faults]
kinds = ["stuck", "hardover"]
actuators = [3, 4]
stuck_values = [0.05, -0.1]
onset = [4.0, 6.0]
onset_range = true
fault_duration = 14.0
fault_free_fraction = 0.0
"""


def test_a_campaign_flies_every_run_with_and_without_ftc(tmp_path):
    from smofdi.campaigns import load_campaign, run_campaign, summarise_campaign

    path = tmp_path / "ftc.toml"
    path.write_text(FTC_CAMPAIGN)
    config = load_campaign(path)
    frame = run_campaign(config, tmp_path / "out", workers=2, progress=False)
    assert set(frame.kind) <= {"stuck", "hardover"} and (frame.kind == "hardover").any()
    survival = summarise_campaign(frame)["survival"]
    assert survival["faulty_runs"] == len(frame)
    # the summary's rates are the rows' own
    assert survival["survival_rate"] == pytest.approx(float(frame.survived.astype(bool).mean()))
    assert survival["survival_rate_ftc"] == pytest.approx(
        float(frame.survived_ftc.astype(bool).mean()))
    stuck = frame[frame.kind == "stuck"]
    assert len(stuck) >= 2
    # a stuck rudder of these sizes can be held: every such run survives with FTC, engaged
    # within half a second of its alarm, and none without
    assert stuck.feasible_true.all() and stuck.ftc_engaged.all() and stuck.survived_ftc.all()
    assert (stuck.ftc_after_detection <= 0.5).all() and not stuck.survived.any()
    # a hard-over rudder cannot be: the check says so and the run flies the nominal loop
    over = frame[frame.kind == "hardover"]
    assert (~over.feasible_true.astype(bool)).all()
    assert (over.ftc_reason == "infeasible").all() and not over.ftc_engaged.any()
    assert survival["worse_with_ftc"] == 0
    # both runs' isolation over the detected runs that both complete, from the rows
    both = frame[frame.detected.astype(bool) & (frame.status == "completed")
                 & (frame.status_ftc == "completed")]
    assert survival["isolation_runs"] == len(both)
    if len(both):
        assert survival["isolation_accuracy_ftc"] == pytest.approx(
            float(both.correct_isolation_ftc.astype(bool).mean()))
    else:  # every nominal run here diverges: nothing to compare
        assert survival["isolation_accuracy_ftc"] is None
    # the reconfigured run's own diagnosis: each stuck rudder isolated to itself alone
    assert stuck.correct_isolation_ftc.astype(bool).all()
    assert (stuck.isolated_actuators_ftc == stuck.actuator.astype(str)).all()


def test_campaign_ftc_options_are_validated(tmp_path):
    from smofdi.campaigns import load_campaign
    from smofdi.errors import ConfigError

    path = tmp_path / "bad.toml"
    for bad, key in ((FTC_CAMPAIGN.replace("ftc = true", "ftc = 1"), "ftc"),
                     (FTC_CAMPAIGN.replace('kinds = ["stuck", "hardover"]',
                                           'kinds = ["hardover"]\nhardover_directions = [2]'),
                      "hardover_directions")):
        path.write_text(bad)
        with pytest.raises(ConfigError, match=key):
            load_campaign(path)
    path.write_text(FTC_CAMPAIGN + "\n[trajectory]\npoints = [[0, 14, 33528], [14, 15, 33528]]\n")
    with pytest.raises(ConfigError, match="design point"):
        load_campaign(path)


def test_ftc_along_a_trajectory_is_refused(tolerant):
    from smofdi.models.trajectory import parse_trajectory

    with pytest.raises(ValueError, match="design point"):
        tolerant.run(Scenario(duration=4.0, trajectory=parse_trajectory("0:14:33528,4:15:33528")))


def test_a_misisolated_large_fault_is_reconfigured_on_the_right_surface(tolerant):
    """The linear bank names another surface for a rudder stuck 0.2 rad off trim; the
    moment hypotheses name the right one, and the vehicle flies on."""
    from smofdi.ftc import survived

    out = tolerant.run(Scenario(duration=30.0, seed=3,
                                faults=(Stuck(actuator=3, start=5.0, value=0.2),)))
    assert out.nominal_diagnosis.isolation.actuator != 3  # the linear bank's misisolation
    rc = out.reconfiguration
    assert out.engaged and rc.actuators == (3,) and rc.mode == "stuck"
    assert abs(rc.f[2] - 0.2) < 0.01
    assert survived(out.result) and not survived(out.nominal)
