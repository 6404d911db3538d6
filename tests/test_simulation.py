"""Faults of eqs. (5)-(7), LQR, and the closed-loop simulation engine."""

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from smofdi.design.lqr import design_lqr
from smofdi.errors import DesignError
from smofdi.faults import (
    PLOE,
    ActuatorLimits,
    Bias,
    Drift,
    HardOver,
    Oscillatory,
    Stuck,
    parse_fault,
)
from smofdi.simulation import Maneuver, Scenario, Sensors, Simulator, Status, Uncertainty

PERTURBED = (0.01, -0.01, 0.01, 0.01, 0.005, 0.005)


# ---------------------------------------------------------------- LQR
def test_lqr_solves_the_riccati_equation_and_stabilises(linear):
    design = design_lqr(linear.A, linear.B)
    A, B, Q, R, P = linear.A, linear.B, design.Q, design.R, design.P
    residual = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T) @ P + Q
    assert np.max(np.abs(residual)) <= 1e-8 * np.max(np.abs(P))
    np.testing.assert_allclose(design.K, np.linalg.solve(R, B.T @ P), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(np.sort_complex(design.poles),
                               np.sort_complex(np.linalg.eigvals(A - B @ design.K)), atol=1e-8)
    assert np.max(design.poles.real) < 0


def test_lqr_matches_scipy_care(linear):
    design = design_lqr(linear.A, linear.B, Q=np.eye(6), R=np.eye(4))
    P = scipy.linalg.solve_continuous_are(linear.A, linear.B, np.eye(6), np.eye(4))
    np.testing.assert_allclose(design.P, P, rtol=1e-7, atol=1e-9)


def test_lqr_refuses_a_non_stabilisable_pair():
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(DesignError, match="not stabilisable.*s = 1"):
        design_lqr(A, B)


# ---------------------------------------------------------------- faults
@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: PLOE(2, 5, 10, effectiveness=1.2), r"\[0, 1\]"),
        (lambda: PLOE(2, 5, 10, effectiveness=-0.1), r"\[0, 1\]"),
        (lambda: Stuck(5, 5, 10, value=0.006), "out of range"),
        (lambda: Stuck(0, 5, 10, value=0.006), "out of range"),
        (lambda: Stuck(1, 10, 5, value=0.006), "empty"),
        (lambda: Stuck(1, 5, 5, value=0.006), "empty"),
        (lambda: Stuck(1, 5, 10, value=math.nan), "finite"),
        (lambda: HardOver(1, 5, 10, direction=2), r"\+1 or -1"),
    ],
)
def test_invalid_fault_parameters_are_rejected(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_fault_spec_parsing():
    assert parse_fault("stuck:3:0.006:5:10") == Stuck(3, 5.0, 10.0, value=0.006)
    assert parse_fault("ploe:2:0.2:5:inf") == PLOE(2, 5.0, math.inf, effectiveness=0.2)
    assert parse_fault("oscillatory:1:0.01:2:4:3").frequency == 3.0
    for bad in ("stuck:3:0.006:5", "jam:1:0:1:2", "stuck:x:1:2:3", "ploe:2:1.5:5:10"):
        with pytest.raises(ValueError):
            parse_fault(bad)


FAULT_CASES = [
    Stuck(3, 5.0, 10.0, value=0.006),
    Stuck(1, 5.0, 10.0, value=-0.03, absolute=True),
    PLOE(2, 5.0, 10.0, effectiveness=0.2),
    Bias(4, 4.0, 8.0, value=0.004),
    Drift(1, 3.0, 7.0, rate=0.002),
    HardOver(2, 6.0, 6.5, direction=-1),
    Oscillatory(4, 2.0, 9.0, amplitude=0.003, frequency=1.5),
]


@pytest.mark.parametrize("fault", FAULT_CASES, ids=lambda f: f.kind)
def test_each_fault_changes_u_exactly_as_eq_5_inside_its_window(simulator, fault):
    scenario = Scenario(duration=12.0, dt=0.01, faults=(fault,), initial_state=PERTURBED)
    result = simulator.run(scenario)
    assert result.status is Status.COMPLETED
    t, uc, u = result.t, result.u_c, result.u
    i = fault.actuator - 1
    inside = result.fault_active[:, 0]
    np.testing.assert_array_equal(inside, (t >= fault.start) & (t < fault.end))
    trim_u = simulator.trim.u
    limit = simulator.limits.position
    expected = np.empty(t.size)
    for k in range(t.size):
        lam, f = fault.apply(1.0, 0.0, t[k], trim_u[i], limit)
        expected[k] = lam * uc[k, i] + f if inside[k] else uc[k, i]
    # eq. (5), then the position limit on the absolute deflection
    expected = np.clip(trim_u[i] + expected, -limit, limit) - trim_u[i]
    np.testing.assert_allclose(u[:, i], expected, rtol=0, atol=1e-15)
    others = [j for j in range(4) if j != i]
    applied = np.clip(trim_u[others] + uc[:, others], -limit, limit) - trim_u[others]
    np.testing.assert_allclose(u[:, others], applied, rtol=0, atol=1e-15)


def test_several_faults_at_once_combine(simulator):
    faults = (PLOE(1, 2.0, 8.0, effectiveness=0.5), Bias(1, 4.0, 6.0, value=0.002),
              Stuck(4, 3.0, 5.0, value=0.001))
    result = simulator.run(Scenario(duration=8.0, dt=0.01, faults=faults, initial_state=PERTURBED))
    k = np.searchsorted(result.t, 4.5)
    assert result.u[k, 0] == pytest.approx(0.5 * result.u_c[k, 0] + 0.002, abs=1e-15)
    assert result.u[k, 3] == 0.001


def test_time_grid_lands_on_fault_times():
    scenario = Scenario(duration=20.0, dt=0.03, faults=(Stuck(1, 5.0, 10.07, value=0.0),))
    grid = scenario.time_grid()
    for time in (0.0, 5.0, 10.07, 20.0):
        assert np.min(np.abs(grid - time)) == 0.0
    assert np.max(np.diff(grid)) <= 0.03 + 1e-12


# ---------------------------------------------------------------- engine
def test_fault_free_closed_loop_converges_to_trim(simulator):
    scenario = Scenario(duration=20.0, dt=0.01, initial_state=PERTURBED,
                        uncertainty=Uncertainty.none())
    result = simulator.run(scenario)
    deviation = np.abs(result.x_deviation)
    assert np.max(deviation[0]) == pytest.approx(0.01)
    assert np.max(deviation[-1]) < 1e-6
    # and the decay follows the slowest LQR pole
    slowest = np.max(simulator_poles(simulator).real)
    assert np.max(deviation[-1]) < 1e3 * np.exp(slowest * 20.0) * 0.01


def simulator_poles(simulator):
    from smofdi.closed_loop import closed_loop

    return closed_loop().lqr.poles


def test_engine_agrees_with_the_radau_reference_on_a_faulty_run(simulator):
    scenario = Scenario(duration=20.0, dt=0.01, faults=(Stuck(3, 5.0, 10.0, value=0.006),),
                        initial_state=PERTURBED)
    fast = simulator.run(scenario)
    reference = simulator.run_reference(scenario, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(fast.t, reference.t)
    span = np.ptp(reference.x, axis=0)
    # RK4 at 0.01 s on a loop whose fastest pole is ~4.6 rad/s: error ~ (h |s|)^4 / 120
    assert np.max(np.abs(fast.x - reference.x) / span) < 1e-6
    np.testing.assert_allclose(fast.u, reference.u, atol=1e-8)


def test_engine_with_noise_and_actuator_dynamics_agrees_with_the_reference(loop):
    limits = ActuatorLimits(position=math.radians(20), rate=math.radians(20), time_constant=0.05)
    simulator = loop.simulator(limits=limits)
    scenario = Scenario(duration=6.0, dt=0.005, faults=(PLOE(2, 1.0, 4.0, effectiveness=0.3),),
                        initial_state=PERTURBED, seed=7,
                        sensors=Sensors(noise_std=(1e-4,) * 4, observer="continuous"))
    fast = simulator.run(scenario)
    reference = simulator.run_reference(scenario, rtol=1e-9, atol=1e-12)
    span = np.ptp(reference.x, axis=0)
    # the rate limit's kinks cost RK4 its order (docs/model.md): 1.1e-5 measured
    assert np.max(np.abs(fast.x - reference.x) / span) < 3e-5
    rate = np.abs(np.diff(fast.u_c * 0 + fast.u, axis=0)[:, [0, 2, 3]]) / 0.005
    assert np.max(rate) <= math.radians(20) * (1 + 1e-9)


FAULTY = dict(duration=20.0, faults=(Stuck(3, 5.0, 10.0, value=0.006),), initial_state=PERTURBED)


def test_dop853_dense_output_agrees_with_the_reference_at_eighth_order(simulator):
    errors = {}
    for h in (0.25, 0.125):
        scenario = Scenario(dt=h, method="dop853", output_dt=0.02, **FAULTY)
        fast = simulator.run(scenario)
        reference = simulator.run_reference(scenario, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(fast.t, np.linspace(0.0, 20.0, 1001), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(fast.t, reference.t)
        errors[h] = np.max(np.abs(fast.x - reference.x) / np.ptp(reference.x, axis=0))
        # the signals are those of the interpolated state: u_c = -K (x - x_trim)
        np.testing.assert_allclose(fast.u_c, -(fast.x - simulator.trim.x) @ simulator.K.T,
                                   atol=1e-15)
    # a 7th-order interpolant of an 8th-order step: halving h divides the error by >= 2^6
    assert errors[0.125] < 1e-7
    assert errors[0.25] / errors[0.125] > 2.0**6


def test_graded_grid_lands_on_every_breakpoint_and_grows_as_asked():
    from smofdi.simulation.scenario import _graded_pieces

    points = np.array([0.0, 5.0, 10.0, 20.0])
    grid = _graded_pieces(points, 0.5, 0.05, 1.3)
    steps = np.diff(grid)
    assert np.all(np.isin(points, grid)) and np.all(steps > 0)
    assert np.max(steps) <= 0.5 * (1 + 1e-12)
    for a in points[:-1]:  # after each breakpoint: the first step, then ratios <= 1.3
        k = int(np.searchsorted(grid, a))
        assert steps[k] == pytest.approx(0.05)
        ratios = steps[k + 1:k + 6] / steps[k:k + 5]
        assert np.all(ratios <= 1.3 * (1 + 1e-12))
    assert np.min(steps) >= 0.05 * (1 - 1e-12)  # no sliver before a breakpoint
    scenario = Scenario(dt=0.5, first_step=0.05, step_growth=1.3, method="dop853",
                        output_dt=0.02, **FAULTY)
    np.testing.assert_array_equal(scenario.time_grid(), grid)
    for bad, message in (({"first_step": 0.0}, "first_step must be positive"),
                         ({"first_step": 1.0}, "at most dt"),
                         ({"first_step": 0.1, "step_growth": 1.0}, "step_growth")):
        with pytest.raises(ValueError, match=message):
            Scenario(dt=0.5, **bad)


def test_graded_steps_reach_the_accuracy_of_uniform_ones_with_fewer_steps(simulator):
    """The transients after a fault's onset and end set the step of a uniform grid; a
    graded one spends short steps only there: the same accuracy against the Radau
    reference with about half the steps."""
    uniform = Scenario(dt=0.125, method="dop853", output_dt=0.02, **FAULTY)
    graded = Scenario(dt=0.5, first_step=0.05, method="dop853", output_dt=0.02, **FAULTY)
    reference = simulator.run_reference(uniform, rtol=1e-10, atol=1e-13)
    span = np.ptp(reference.x, axis=0)
    errors = {}
    for name, scenario in (("uniform", uniform), ("graded", graded)):
        result = simulator.run(scenario)
        np.testing.assert_array_equal(result.t, reference.t)
        errors[name] = np.max(np.abs(result.x - reference.x) / span)
    assert errors["graded"] < 1e-6 and errors["uniform"] < 1e-6
    assert len(graded.time_grid()) < 0.5 * len(uniform.time_grid())
    # the same long steps without the grading miss by orders of magnitude
    coarse = simulator.run(Scenario(dt=0.5, method="dop853", output_dt=0.02, **FAULTY))
    assert np.max(np.abs(coarse.x - reference.x) / span) > 100 * errors["graded"]


def test_dop853_with_an_observer_and_noise_agrees_with_the_reference(loop):
    from smofdi.design.baselines import luenberger

    observer = luenberger(loop.linear.A, loop.linear.B, loop.linear.C)
    simulator = loop.simulator(observers=(observer,))
    scenario = Scenario(duration=6.0, dt=0.01, faults=(PLOE(2, 1.0, 4.0, effectiveness=0.3),),
                        initial_state=PERTURBED, seed=7, method="dop853", output_dt=0.005,
                        sensors=Sensors(noise_std=(1e-4,) * 4, observer="continuous"))
    fast = simulator.run(scenario)
    reference = simulator.run_reference(scenario, rtol=1e-10, atol=1e-13)
    np.testing.assert_array_equal(fast.t, reference.t)
    span = np.ptp(reference.x, axis=0)
    assert np.max(np.abs(fast.x - reference.x) / span) < 1e-7
    xhat, xhat_ref = fast.observers["luenberger"].xhat, reference.observers["luenberger"].xhat
    assert np.max(np.abs(xhat - xhat_ref) / span) < 1e-7
    np.testing.assert_allclose(fast.y, reference.y, rtol=0, atol=1e-9)


def test_observers_integrated_along_the_plants_path_keep_the_joint_runs_accuracy(
        loop, monkeypatch):
    """The plant integrated first, alone, on its 0.1 s DOP853 steps, then the five sliding
    mode observers on their 4 ms RK4 grid along its dense output: against Radau at rtol
    1e-10 the plant is within 1e-8 of its range (0.1 s steps of an 8th-order method), the
    injections off no more than those of the joint integration right after t = 0 and the
    fault's onset and end (RK4 at the boundary layer's step limit, the same for both), and
    within 2e-5 elsewhere (the threshold is ~2e-4). The plant's stage states are the
    tableau's combinations of the path's derivatives: its exact states at the stage times
    instead leave the observers 3e-4 to 1e-3 off after each transient (RK4's stage order
    against the stiff output error)."""
    import smofdi.simulation.engine as engine
    from smofdi.detection.scheme import build_scheme

    simulator = loop.simulator(observers=build_scheme(loop.linear).observers())
    scenario = Scenario(duration=12.0, dt=0.01, initial_state=PERTURBED, record_every=1,
                        faults=(Stuck(1, 4.0, 8.0, value=0.006),))
    along = simulator.run(scenario)
    reference = simulator.run_reference(scenario, rtol=1e-10, atol=1e-12)
    with monkeypatch.context() as patch:
        patch.setattr(engine.ClosedLoopRunner, "plant_path", lambda self, *args: None)
        joint = simulator.run(scenario)
    t = reference.t
    np.testing.assert_array_equal(along.t, t)
    span = np.ptp(reference.x, axis=0)
    assert np.max(np.abs(along.x - reference.x) / span) < 1e-8
    transient = (t < 1.0) | ((t >= 4.0) & (t < 4.5)) | ((t >= 8.0) & (t < 8.5))

    def error(result, mask):
        return max(np.max(np.abs(result.observers[k].nu[mask] - reference.observers[k].nu[mask]))
                   for k in reference.observers)
    assert error(along, transient) <= 1.01 * error(joint, transient)
    assert error(along, ~transient) < 2e-5
    np.testing.assert_allclose(along.u, joint.u, rtol=0, atol=1e-9)
    # a plant that leaves its bound: integrated with its observers, it stops where it does
    open_loop = loop.simulator(observers=simulator.observers, K=np.zeros((4, 6)))
    diverged = open_loop.run(Scenario(duration=60.0, dt=0.01, initial_state=PERTURBED))
    assert diverged.status is Status.DIVERGED and 0.0 < diverged.t_end < 60.0
    assert diverged.t[-1] <= diverged.t_end and np.all(np.isfinite(diverged.x))


def test_a_run_without_state_estimates_records_every_other_signal_bit_for_bit(loop):
    """``Scenario(record_estimates=False)``: the observers' ``xhat`` is neither computed nor
    kept (shape ``(T, 0)``), and every other recorded signal is the run with estimates to
    the last bit, continuous-time observers along the plant's path and discrete-time ones
    by frames alike; what needs the estimates says so."""
    from smofdi.detection.scheme import build_scheme
    from smofdi.ftc import FaultTolerantLoop
    from smofdi.plots import plot_states

    simulator = loop.simulator(observers=build_scheme(loop.linear).observers())
    sensors = Sensors(noise_std=(2e-4, 2e-4, 2e-4, 1e-3), frame_rate=100.0)
    framed = loop.simulator(observers=build_scheme(loop.linear, sensors=sensors).observers())
    for runner, extra in ((simulator, {}), (framed, {"sensors": sensors, "seed": 4})):
        scenario = Scenario(duration=6.0, dt=0.01, initial_state=PERTURBED,
                            faults=(Stuck(2, 3.0, 5.0, value=0.006),), **extra)
        full = runner.run(scenario)
        lean = runner.run(replace(scenario, record_estimates=False))
        for name in ("t", "x", "y", "u_c", "u"):
            np.testing.assert_array_equal(getattr(lean, name), getattr(full, name))
        assert set(lean.observers) == set(full.observers)
        for name, observer in full.observers.items():
            assert observer.xhat.shape[1] == 6 and np.any(observer.xhat != 0)
            assert lean.observers[name].xhat.shape == (full.t.size, 0)
            np.testing.assert_array_equal(lean.observers[name].nu, observer.nu)
            np.testing.assert_array_equal(lean.observers[name].e_y, observer.e_y)
        assert not any(".xhat_" in c for c in lean.to_dataframe().columns)
    with pytest.raises(ValueError, match="record_estimates=True"):
        plot_states(lean)
    scheme = build_scheme(loop.linear)
    tolerant = FaultTolerantLoop.of(scheme, loop.simulator(observers=scheme.observers()),
                                    loop.linear, lqr=loop.lqr)
    with pytest.raises(ValueError, match="record_estimates=True"):
        tolerant.run(Scenario(duration=6.0, record_estimates=False))
    with pytest.raises(ValueError, match="record_estimates must be True or False"):
        Scenario(record_estimates="no")


def test_dop853_run_that_blows_up_returns_diverged(loop):
    open_loop = loop.simulator(K=np.zeros((4, 6)))
    result = open_loop.run(Scenario(duration=60.0, dt=0.05, initial_state=PERTURBED,
                                    method="dop853", output_dt=0.01))
    assert result.status is Status.DIVERGED
    assert 0.0 < result.t_end < 60.0
    assert np.all(np.isfinite(result.x))
    assert result.t[-1] < result.t_end


def test_position_limit_is_respected(simulator):
    scenario = Scenario(duration=3.0, dt=0.01, faults=(HardOver(1, 1.0, 2.0, direction=1),))
    result = simulator.run(scenario)
    absolute = result.u + simulator.trim.u
    assert np.max(np.abs(absolute)) <= simulator.limits.position + 1e-15
    assert np.max(absolute[:, 0]) == pytest.approx(simulator.limits.position)


def test_unstable_configuration_returns_diverged_with_a_time(loop):
    open_loop = loop.simulator(K=np.zeros((4, 6)))
    result = open_loop.run(Scenario(duration=60.0, dt=0.01, initial_state=PERTURBED))
    assert result.status is Status.DIVERGED
    assert 0.0 < result.t_end < 60.0
    assert np.all(np.isfinite(result.x))
    assert "t = " in result.message
    assert result.t[-1] <= result.t_end


def test_batch_keeps_going_past_a_diverging_and_a_failing_run(simulator):
    good = Scenario(duration=5.0, dt=0.01, initial_state=PERTURBED)
    # a rudder stuck at 0.3 rad: the loop cannot hold the lateral axis (cf. the paper's input 3)
    diverging = Scenario(duration=30.0, dt=0.01, faults=(Stuck(3, 1.0, 30.0, value=0.3),))
    failing = Scenario(duration=5.0, dt=0.01,  # wrong length: 3 != 4
                       sensors=Sensors(noise_std=(1e-3,) * 3))
    results = simulator.run_batch([good, diverging, failing, good], workers=2)
    assert [r.status for r in results] == [Status.COMPLETED, Status.DIVERGED, Status.FAILED,
                                           Status.COMPLETED]
    assert "noise_std needs 4 entries" in results[2].message
    np.testing.assert_array_equal(results[0].x, results[3].x)


def test_batch_equals_sequential_runs(simulator):
    rng = np.random.default_rng(11)
    scenarios = [Scenario(duration=3.0, dt=0.01, initial_state=tuple(rng.normal(0, 0.01, 6)))
                 for _ in range(6)]
    batch = simulator.run_batch(scenarios, workers=2)
    for scenario, result in zip(scenarios, batch, strict=True):
        np.testing.assert_array_equal(result.x, simulator.run(scenario).x)


def test_results_convert_to_dataframe_and_parquet(simulator, tmp_path):
    import pandas as pd

    scenario = Scenario(duration=2.0, dt=0.01, faults=(Stuck(2, 1.0, 1.5, value=0.006),),
                        record_every=5)
    result = simulator.run(scenario)
    frame = result.to_dataframe()
    assert frame.shape[0] == result.t.size == 41
    np.testing.assert_array_equal(frame["alpha"].to_numpy(), result.x[:, 3])
    path = tmp_path / "run.parquet"
    result.to_parquet(path)
    back = pd.read_parquet(path)
    np.testing.assert_array_equal(back["u_delta_2"].to_numpy(), result.u[:, 1])
    assert back["fault_1_active"].sum() == 10


def test_plot_helper_draws_into_given_axes(simulator):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result = simulator.run(Scenario(duration=2.0, dt=0.01, initial_state=PERTURBED))
    fig, ax = plt.subplots(3, 2)
    axes = result.plot("states", ax=ax)
    assert axes[0] is ax[0, 0]
    np.testing.assert_allclose(ax[0, 0].lines[0].get_ydata(),
                               np.degrees(result.x_deviation[:, 0]))
    plt.close(fig)


def test_scenario_rejects_bad_input():
    with pytest.raises(ValueError, match="duration"):
        Scenario(duration=-1.0)
    with pytest.raises(ValueError, match="dt"):
        Scenario(dt=0.0)
    with pytest.raises(ValueError, match="initial_state"):
        Scenario(initial_state=(0.0, math.nan, 0, 0, 0, 0))
    with pytest.raises(ValueError, match="unknown manoeuvre"):
        Scenario(maneuver="loop")
    with pytest.raises(ValueError, match="unknown method 'rk45'"):
        Scenario(method="rk45")
    with pytest.raises(ValueError, match="output_dt needs method='dop853'"):
        Scenario(output_dt=0.01)
    with pytest.raises(ValueError, match="output_dt must be positive"):
        Scenario(method="dop853", output_dt=-0.01)


def test_simulator_rejects_a_wrong_gain_shape(loop):
    with pytest.raises(ValueError, match=r"K must have shape \(4, 6\)"):
        Simulator(loop.model, loop.trim, np.zeros((6, 4)))


def test_with_model_equals_a_simulator_built_for_the_dispersed_plant(loop):
    from dataclasses import replace

    from smofdi.design.baselines import luenberger

    observer = luenberger(loop.linear.A, loop.linear.B, loop.linear.C)
    nominal = loop.simulator(observers=(observer,))
    vehicle = replace(loop.model.vehicle, mass=loop.model.vehicle.mass * 1.02)
    dispersed = loop.model.with_vehicle(vehicle)
    scenario = Scenario(duration=3.0, dt=0.01, initial_state=PERTURBED)
    fast = nominal.with_model(dispersed).run(scenario)
    fresh = replace(nominal, model=dispersed).run(scenario)
    np.testing.assert_array_equal(fast.x, fresh.x)
    np.testing.assert_array_equal(fast.observers["luenberger"].xhat,
                                  fresh.observers["luenberger"].xhat)
    assert np.max(np.abs(fast.x - nominal.run(scenario).x)) > 1e-9  # the mass matters
    with pytest.raises(ValueError, match="with_model needs an HSVModel"):
        nominal.with_model("winged-cone")


# ---------------------------------------------------------------- tableaus as data
@pytest.mark.parametrize("name", ["rk4", "dop853"])
def test_tableaus_meet_their_order_conditions(name):
    from smofdi.simulation.tableaus import TABLEAUS

    t = TABLEAUS[name]
    s = t.stages
    A, b, c = t.A[:s, :s], t.b[:s], t.c[:s]
    np.testing.assert_allclose(t.A.sum(axis=1), t.c, atol=1e-14)  # row sums are the nodes
    assert np.all(np.triu(t.A) == 0.0)  # explicit
    # the conditions up to order 4 (Butcher): sum b = 1, b c = 1/2, b c^2 = 1/3, b A c = 1/6,
    # b c^3 = 1/4, b (c A c) = 1/8, b A c^2 = 1/12, b A A c = 1/24
    for value, expected in ((b.sum(), 1.0), (b @ c, 1 / 2), (b @ c**2, 1 / 3), (b @ A @ c, 1 / 6),
                            (b @ c**3, 1 / 4), (b @ (c * (A @ c)), 1 / 8),
                            (b @ A @ c**2, 1 / 12), (b @ A @ A @ c, 1 / 24)):
        assert value == pytest.approx(expected, abs=1e-14)
    if t.fsal:  # the first-same-as-last stage is f(t + h, y1)
        np.testing.assert_allclose(t.A[s, :s], b, atol=1e-15)
        assert t.c[s] == 1.0


def test_dop853_dense_output_equals_scipys_interpolant():
    from scipy.integrate._ivp import dop853_coefficients as coefficients
    from scipy.integrate._ivp.rk import Dop853DenseOutput

    from smofdi.simulation.tableaus import DOP853

    rng = np.random.default_rng(5)
    K, h, y0 = rng.normal(size=(16, 3)), 0.3, rng.normal(size=3)
    y1 = y0 + h * K[:12].T @ coefficients.B
    F = np.empty((7, 3))
    F[0], F[1] = y1 - y0, h * K[0] - (y1 - y0)
    F[2] = 2 * (y1 - y0) - h * (K[12] + K[0])
    F[3:] = h * coefficients.D @ K
    theirs = Dop853DenseOutput(0.0, h, y0, F)
    for theta in (0.0, 0.13, 0.5, 0.77, 1.0):
        ours = y0 + h * K.T @ (DOP853.P @ theta ** np.arange(1, 8))
        np.testing.assert_allclose(ours, theirs(theta * h), rtol=0, atol=1e-13)
    np.testing.assert_allclose(DOP853.P.sum(axis=1), DOP853.b, atol=1e-12)  # theta = 1: y1


def test_every_tableau_has_a_method_record():
    from smofdi.simulation.core import METHOD_RECORDS
    from smofdi.simulation.tableaus import TABLEAUS

    assert set(METHOD_RECORDS) == set(TABLEAUS)


# ---------------------------------------------------------------- linear plants, any size
def linear_plant(n=3, m=1, p=2, seed=3):
    """A random stable closed loop of any size, and its exact solution."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) - 3.0 * np.eye(n)
    B, C = rng.normal(size=(n, m)), rng.normal(size=(p, n))
    K = 0.1 * rng.normal(size=(m, n))
    return A, B, C, K


@pytest.mark.parametrize("method, sampling", [("rk4", {"record_every": 5}),
                                               ("dop853", {"output_dt": 0.037})])
def test_linear_loop_of_any_size_follows_the_matrix_exponential(method, sampling):
    from smofdi.simulation import LinearLoop

    A, B, C, K = linear_plant(n=3, m=1, p=2)
    loop = LinearLoop(A, B, C, np.zeros((3, 0)), K)
    x0 = (0.3, -0.2, 0.1)
    scenario = Scenario(duration=4.0, dt=0.01 if method == "rk4" else 0.1, initial_state=x0,
                        uncertainty=Uncertainty.none(0), method=method, **sampling)
    result = loop.run(scenario)
    expected_t = (np.arange(0, 401, 5) * 0.01 if method == "rk4"
                  else np.append(np.arange(0, 109) * 0.037, 4.0))
    np.testing.assert_allclose(result.t, expected_t, atol=1e-12)
    exact = np.array([scipy.linalg.expm((A - B @ K) * t) @ x0 for t in result.t])
    assert np.max(np.abs(result.x - exact)) < (1e-8 if method == "rk4" else 1e-9)
    np.testing.assert_allclose(result.u_c, -result.x @ K.T, atol=1e-15)
    np.testing.assert_allclose(result.y, result.x @ C.T, atol=1e-15)


def test_linear_loop_agrees_with_its_reference_under_faults_and_a_manoeuvre():
    from smofdi.design.baselines import luenberger
    from smofdi.simulation import LinearLoop, ManeuverComponent

    A, B, C, K = linear_plant(n=4, m=2, p=3, seed=8)
    D = np.array([[0.0], [0.5], [0.0], [0.1]])
    observer = luenberger(A, B, C, poles=[-2.0, -3.0, -4.0, -5.0])
    loop = LinearLoop(A, B, C, D, K, observers=(observer,), state_names=("a", "b", "c", "d"))
    maneuver = Maneuver("test", (ManeuverComponent("sine", "b", 0.05, frequency=0.4),
                                 ManeuverComponent("doublet", "c", 0.02, start=1.0, width=0.5)))
    scenario = Scenario(duration=6.0, dt=0.01, initial_state=(0.1, 0.0, -0.1, 0.05),
                        faults=(Stuck(2, 2.0, 4.0, value=0.03), PLOE(1, 3.0, 6.0, effectiveness=0.4)),
                        uncertainty=Uncertainty((0.2,), (2.0,), (0.3,)), maneuver=maneuver)
    fast = loop.run(scenario)
    reference = loop.run_reference(scenario, rtol=1e-11, atol=1e-13)
    span = np.ptp(reference.x, axis=0)
    assert np.max(np.abs(fast.x - reference.x) / span) < 1e-7
    np.testing.assert_allclose(fast.observers["luenberger"].xhat,
                               reference.observers["luenberger"].xhat, atol=1e-8)
    assert fast.u[np.searchsorted(fast.t, 3.0), 1] == pytest.approx(0.03)


def test_a_scenario_the_plant_cannot_run_is_refused(loop):
    from smofdi.simulation import LinearLoop, ManeuverComponent

    A, B, C, K = linear_plant(n=3, m=1, p=2)
    small = LinearLoop(A, B, C, np.zeros((3, 1)), K)
    with pytest.raises(ValueError, match="initial_state has 6 entries, the plant has 3 states"):
        small.run(Scenario(duration=1.0, initial_state=(0.0,) * 6))
    with pytest.raises(ValueError, match="fault on actuator 2, but the plant has 1 inputs"):
        small.run(Scenario(duration=1.0, faults=(Stuck(2, 0.1, 0.5, value=0.1),)))
    with pytest.raises(ValueError, match="manoeuvre state 'alpha' unknown"):
        small.run(Scenario(duration=1.0, maneuver="sines"))
    with pytest.raises(ValueError, match="noise_std needs 2 entries"):
        small.run(Scenario(duration=1.0, sensors=Sensors(noise_std=(1e-3,) * 4)))
    with pytest.raises(ValueError, match="uncertainty has 2 channels but D has 1"):
        small.run(Scenario(duration=1.0, uncertainty=Uncertainty((0.1, 0.1), (1, 1), (0, 0))))
    custom = Maneuver("custom", (ManeuverComponent("sine", "x9", 0.1),))
    with pytest.raises(ValueError, match="manoeuvre state 'x9' unknown"):
        loop.simulator().run(Scenario(duration=1.0, maneuver=custom))
