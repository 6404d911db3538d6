"""Four distinguishable rudders (canted twin fins), the limited command, tau from the limits
and the flag of a lost sliding motion (issue: four actuators, large faults)."""

import math

import numpy as np
import pytest

from smofdi.design.conditions import rank
from smofdi.design.smo import parse_unknown_input
from smofdi.detection.scheme import build_scheme, fault_bound
from smofdi.errors import ConfigError
from smofdi.faults import Stuck
from smofdi.models import HSVModel, load_vehicle
from smofdi.simulation import Scenario
from smofdi.simulation.scenario import Uncertainty

QUIET = Uncertainty(amplitude=(0.0,))

STATE = np.array([0.01, -0.02, 0.015, math.radians(3.0), 0.01, 0.0])
INPUT = np.radians([-2.9, -2.9, 1.5, -0.7])


def _derivatives(model, state=STATE, inputs=INPUT):
    """d[Cx, Cy, Cz, mx, my, mz] / d(delta_3, delta_4) by complex step (6, 2)."""
    out = np.zeros((6, 2))
    for k, j in enumerate((2, 3)):
        u = inputs.astype(complex)
        u[j] += 1e-30j
        out[:, k] = model.table.evaluate(model.variables(state, u)).imag / 1e-30
    return out


def test_the_canted_fins_are_the_single_fin_rotated_by_hand():
    """Each coefficient's derivative with respect to a rudder, on the canted-fin vehicle,
    against the hand computation from the single fin's: the side force and yaw scaled by
    cos G, lift -s sin G times the side force, pitch the single fin's plus s sin G times its
    yaw, roll plus (z_r / L) sin G times the side force (docs/model.md); s = +1 right
    (delta_3), -1 left (delta_4). At a state off trim, so the alpha terms count."""
    canted = HSVModel.build("winged-cone")
    single = HSVModel.build("winged-cone-single-fin")
    tails = canted.vehicle.tails
    assert tails.configuration == "canted-twin" and tails.cant == pytest.approx(math.radians(20))
    G, zr, L = tails.cant, tails.root_station, canted.vehicle.L
    d_canted, d_single = _derivatives(canted), _derivatives(single)
    Cx, Cy, Cz, mx, my, mz = range(6)
    for k, s in ((0, 1.0), (1, -1.0)):
        one = d_single[:, k]
        hand = np.array([one[Cx], -s * math.sin(G) * one[Cz], math.cos(G) * one[Cz],
                         one[mx] + zr / L * math.sin(G) * one[Cz], math.cos(G) * one[my],
                         one[mz] + s * math.sin(G) * one[my]])
        np.testing.assert_allclose(d_canted[:, k], hand, rtol=1e-12, atol=1e-15)
    assert abs(d_canted[Cz, 0]) > 1e-3  # the side force is there to rotate


def test_b_has_rank_4_with_canted_fins_and_3_with_the_single_fin():
    canted = HSVModel.build("winged-cone").linearize()
    single = HSVModel.build("winged-cone-single-fin").linearize()
    assert rank(canted.B) == 4 and rank(canted.C @ canted.B) == 4  # Assumption 1
    assert rank(single.B) == 3
    np.testing.assert_allclose(single.B[:, 2], single.B[:, 3], rtol=1e-9, atol=1e-12)
    # the canted rudders differ in pitch, in opposite directions
    pitch = canted.B[2, 2:]
    assert pitch[0] == pytest.approx(-pitch[1], rel=1e-6) and abs(pitch[0]) > 0.05


def test_a_vehicle_file_with_a_bad_tail_is_refused(tmp_path):
    text = (load_vehicle("winged-cone").origin)
    source = open(text).read()
    bad = source.replace("cant_deg = 20.0", "cant_deg = 95.0")
    path = tmp_path / "bad.toml"
    path.write_text(bad)
    with pytest.raises(ConfigError, match=r"cant_deg: expected an angle in \(0, 90\)"):
        load_vehicle(path)
    path.write_text(source.replace('configuration = "canted-twin"', 'configuration = "twin"'))
    with pytest.raises(ConfigError, match="configuration: expected one of"):
        load_vehicle(path)


def test_tau_follows_from_the_travel():
    limit = math.radians(20.0)
    one = parse_unknown_input("actuators:1+uncertainty", 4)
    two = parse_unknown_input("actuators:1,2", 4)
    assert fault_bound(one, limit, 0.01) == pytest.approx(math.hypot(2 * limit, 0.01))
    assert fault_bound(two, limit, 0.01) == pytest.approx(2 * limit * math.sqrt(2))


@pytest.fixture(scope="module")
def schemes(loop):
    tight = build_scheme(loop.linear, bounds={"tau": 0.01}, sigma=1e-3,
                         position_limit=loop.position_limit)
    limits = build_scheme(loop.linear, position_limit=loop.position_limit)
    return tight, limits


def test_the_observers_see_the_command_after_the_limits(loop, schemes):
    """A fault-free run that drives the flaps to their stop: the recorded (limited) command
    is what the healthy surfaces do. Fed the feedback's command, the flap observer would
    reconstruct the excess over the travel as a fault (``g_hat ~ -excess``); fed the limited
    one it does not."""
    _, scheme = schemes
    sim = loop.simulator(observers=scheme.observers())
    x0 = (0.0, 0.0, 0.3, 0.0, 0.0, 0.0)  # a 0.3 rad/s pitch rate: the flaps saturate
    result = sim.run(Scenario(duration=3.0, dt=0.004, initial_state=x0, uncertainty=QUIET))
    absolute = result.u_c + result.u_trim
    assert np.max(np.abs(absolute)) == pytest.approx(loop.position_limit, abs=1e-12)
    np.testing.assert_allclose(result.u_c, result.u, atol=1e-15)
    feedback = -result.x_deviation @ loop.lqr.K.T
    excess = feedback[:, 0] - result.u_c[:, 0]
    saturated = np.abs(excess) > 1e-9
    assert np.count_nonzero(saturated) > 20 and np.max(np.abs(excess)) > 0.2
    g_hat = result.observers["smo_1"].fault_estimate[saturated, 0]
    assert np.mean(np.abs(g_hat)) < 0.5 * np.mean(np.abs(excess[saturated]))


def test_a_saturated_injection_is_flagged_and_left_out(loop, schemes):
    """A stuck flap at 0.05 rad: with tau = 0.01 the matched observer's injection saturates
    for most of the window, and the diagnosis says so; with tau from the travel it does not."""
    tight, limits = schemes
    fault = Stuck(1, 3.0, math.inf, value=0.05)
    for scheme, low, high in ((tight, 0.5, 1.0), (limits, 0.0, 0.0)):
        sim = loop.simulator(observers=scheme.observers())
        result = sim.run(Scenario(duration=6.0, dt=0.004, faults=(fault,),
                                  uncertainty=QUIET))
        calibrated = scheme.calibrate([sim.run(Scenario(duration=3.0, dt=0.004,
                                                        uncertainty=QUIET))])
        d = calibrated.diagnose(result)
        assert d.detected and d.isolation.actuator == 1
        assert low <= d.sliding_lost_fraction <= high
        assert d.to_dict()["sliding_lost_fraction"] == d.sliding_lost_fraction
        held = calibrated.sliding_held(result, 1)
        nu = np.linalg.norm(result.observers["smo_1"].nu, axis=1)
        np.testing.assert_array_equal(held, nu < 0.9 * scheme.bank[1].rho)


@pytest.fixture(scope="module")
def two_fault_scheme(loop):
    scheme = build_scheme(loop.linear, position_limit=loop.position_limit,
                          multiple_faults=True)
    sim = loop.simulator(observers=scheme.observers())
    rng = np.random.default_rng(21)
    from smofdi.detection.calibration import random_initial_state

    calibration = [sim.run(Scenario(duration=9.0, dt=0.01, initial_state=random_initial_state(rng)))
                   for _ in range(6)]
    return scheme.calibrate(calibration), sim


def test_the_bank_holds_every_pair_hypothesis(two_fault_scheme):
    """Three unknown inputs (two actuators and eta) for four outputs: every pair meets the
    matching condition, and none has an unstable invariant zero on the shipped model."""
    scheme, _ = two_fault_scheme
    assert sorted(scheme.pairs) == [(1, 2), (1, 3), (1, 4), (2, 3), (2, 4), (3, 4)]
    for (i, j), design in scheme.pairs.items():
        assert design.unknown_input.spec() == f"actuators:{i},{j}+uncertainty"
        assert np.all(design.invariant_zeros.real < 0)


def test_two_faults_on_two_actuators_are_both_isolated_and_estimated(two_fault_scheme):
    scheme, sim = two_fault_scheme
    faults = (Stuck(4, 5.0, math.inf, value=0.006), Stuck(1, 7.0, math.inf, value=-0.006))
    d = scheme.diagnose(sim.run(Scenario(duration=9.0, dt=0.01, faults=faults)))
    assert d.isolated_actuators == (4, 1)
    assert 7.0 <= d.second.alarm.time <= 7.1
    for fault in faults:
        estimate = d.estimates[fault.actuator]
        assert estimate.kind == "stuck"
        assert estimate.offset == pytest.approx(fault.value, rel=0.1)
    m = d.metrics(faults)
    assert m.correct_isolation and m.detected
    payload = d.to_dict(faults)
    assert payload["isolated_actuators"] == [4, 1]
    assert set(payload["estimates"]) == {"4", "1"}
    # the first fault alone: no second fault is reported, and isolating one of two is wrong
    alone = scheme.diagnose(sim.run(Scenario(duration=9.0, dt=0.01, faults=faults[:1])))
    assert alone.isolated_actuators == (4,) and alone.second is None
    assert alone.metrics(faults).correct_isolation is False


def test_a_reconfigured_loop_finds_the_second_fault_the_winding_loop_hides(loop,
                                                                             two_fault_scheme):
    """After a large stuck flap the LQR winds the flap's command up and drives the vehicle
    where the linear model is off: the first observer's unmatched injection stays well
    above the threshold, so the step test of the nominal run sees no second fault, or
    reads the loop's reaction as one on the other flap. Once fault-tolerant control holds
    the vehicle without the flap (``steady_after``), a second fault is the change of that
    injection: both faults are isolated; with the flap alone, no second fault is
    reported."""
    from smofdi.faults import Bias
    from smofdi.ftc import FaultTolerantLoop

    scheme, sim = two_fault_scheme
    tolerant = FaultTolerantLoop.of(scheme, sim, loop.linear, lqr=loop.lqr)
    for first, second in ((1, 4), (2, 3)):
        faults = (Stuck(first, 5.0, math.inf, value=-0.02),
                  Bias(second, 7.0, math.inf, value=0.006))
        outcome = tolerant.run(Scenario(duration=10.0, dt=0.01, faults=faults))
        assert outcome.engaged
        assert outcome.nominal_diagnosis.isolated_actuators != (first, second)
        d = outcome.diagnosis
        assert d.isolated_actuators == (first, second)
        assert 7.0 <= d.second.alarm.time <= 7.1
        assert d.metrics(faults).correct_isolation
        alone = tolerant.run(Scenario(duration=10.0, dt=0.01, faults=faults[:1]))
        assert alone.engaged and alone.diagnosis.isolated_actuators == (first,)
        # the change test would find the loop's reaction without the reconfiguration
        winding = scheme.diagnose(alone.nominal, steady_after=6.5)
        assert winding.second is not None


def test_a_campaign_can_draw_a_second_fault():
    from smofdi.campaigns.config import campaign_from_dict
    from smofdi.campaigns.draws import draw_run, scenario_for

    table = {"campaign": {"name": "t", "seed": 3, "runs": 10, "duration": 12.0},
             "detector": {"multiple_faults": True},
             "faults": {"kinds": ["stuck"], "actuators": [1, 3], "stuck_values": [0.006],
                        "onset": [5.0], "second_fault_gap": 2.0, "fault_free_fraction": 0.0}}
    config = campaign_from_dict(table)
    assert config.multiple_faults and config.second_fault_gap == 2.0
    for run in range(5):
        spec = draw_run(config, run)
        assert {spec["actuator"], spec["actuator2"]} == {1, 3} and spec["onset2"] == 7.0
        faults = scenario_for(config, spec).faults
        assert [f.start for f in faults] == [5.0, 7.0] and all(f.end == 12.0 for f in faults)
    table["faults"]["second_fault_gap"] = 8.0
    with pytest.raises(ConfigError, match="must start before the end of the run"):
        campaign_from_dict(table)


def test_the_equivalent_input_removes_the_boundary_layers_lag(loop, schemes):
    """On the linear plant with a constant fault, once the sliding motion has settled,
    ``W (nu - l_v e_y)`` is the fault (the layer's steady state ``0 = l_v e2 + E2 g - nu``),
    while ``W nu`` alone lags it by ``W l_v e2``."""
    from smofdi import simulate_linear

    _, scheme = schemes
    design = scheme.bank[1]
    L = loop.linear
    g = 0.05
    run = simulate_linear(L.A, L.B, L.C, design, t_final=6.0, x0=np.zeros(6),
                          fault=lambda t: np.array([g if t >= 1.0 else 0.0, 0, 0, 0]),
                          eta=lambda t: np.zeros(1))
    late = run.t >= 5.0
    plain = run.fault_estimate[late, 0]
    corrected = design.equivalent_input(run.nu[late], run.e_y[late])[:, 0]
    assert np.max(np.abs(plain - g)) > 1e-3 * g  # the lag is there to remove
    assert np.max(np.abs(corrected - g)) < 0.05 * np.max(np.abs(plain - g))


def test_the_interval_relation_does_not_lag_a_ramp(loop, schemes):
    """A ramping fault (what a loop winding a stuck surface's command up makes): the
    steady-state reconstruction lags it by the layer's time constant, the relation over each
    sample interval (``SMODesign.equivalent_input`` with the times) does not."""
    from smofdi import simulate_linear

    _, scheme = schemes
    design = scheme.bank[2]
    L = loop.linear
    rate = 0.05  # rad/s
    run = simulate_linear(L.A, L.B, L.C, design, t_final=4.0, x0=np.zeros(6),
                          fault=lambda t: np.array([0, rate * max(t - 1.0, 0.0), 0, 0]),
                          eta=lambda t: np.zeros(1))
    g = rate * np.maximum(run.t - 1.0, 0.0)
    late = run.t >= 3.0
    steady = design.equivalent_input(run.nu, run.e_y)[late, 0]
    lag = np.max(np.abs(steady - g[late]))
    assert lag > 1e-4  # the steady-state relation's lag, to remove
    # each interval's row is the fault's mean over the interval: g at its midpoint
    exact = design.equivalent_input(run.nu, run.e_y, run.t)[:, 0][late[:-1]]
    middle = rate * (0.5 * (run.t[:-1] + run.t[1:]) - 1.0)[late[:-1]]
    assert np.max(np.abs(exact - middle)) < 0.05 * lag
