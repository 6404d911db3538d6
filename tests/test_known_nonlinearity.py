"""Observers that take the plant's known nonlinearity (the measured states and the healthy
surfaces' commands through the nominal plant, :mod:`smofdi.observers.form`), and the second
fault's tests that rely on them."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from smofdi.detection.residuals import unmatched_residual
from smofdi.detection.scheme import build_scheme
from smofdi.faults import Stuck
from smofdi.observers import discretise
from smofdi.simulation import Scenario, Sensors

PERTURBED = (0.01, -0.01, 0.01, 0.005, 0.005, 0.005)


@pytest.fixture(scope="module")
def schemes(loop):
    """The single-fault scheme with and without the known nonlinearity."""
    return {known: build_scheme(loop.linear, position_limit=loop.position_limit,
                                known_nonlinearity=known) for known in (False, True)}


def test_the_form_takes_the_healthy_surfaces_through_the_plant(schemes):
    """Bank observer 1: surfaces 2-4 through the plant (their columns out of Bu), Bw = I,
    Ky = L - A C^+; the linear observer's form unchanged."""
    design = schemes[True].bank[1]
    form, linear = design.observer_form(), schemes[False].bank[1].observer_form()
    np.testing.assert_array_equal(form.plant_inputs, [False, True, True, True])
    np.testing.assert_array_equal(form.Bu[:, 0], design.B[:, 0])
    np.testing.assert_array_equal(form.Bu[:, 1:], 0.0)
    np.testing.assert_array_equal(form.Bw, np.eye(6))
    np.testing.assert_allclose(form.Ky, design.L - design.A @ np.linalg.pinv(design.C))
    assert linear.Bw is None and linear.plant_inputs is None
    np.testing.assert_array_equal(linear.Bu, design.B)


def test_the_compiled_observers_agree_with_the_reference_integrator(loop, schemes):
    """The loop's psi (one nominal-plant evaluation at the measured states and one per
    surface taken through the plant) against the reference's, assembled from the model's
    own dynamics in Python and integrated by Radau at rtol 1e-10, on a run that carries
    alpha and the healthy surfaces away from trim (a stuck flap): what the known
    nonlinearity changes in each injection, known minus linear observer, agrees within 1 %
    of that change (the compiled RK4 and Radau differ by ~1e-4 after the fault's step, as
    for the linear observers; the change reaches 0.1-0.6)."""
    scenario = Scenario(duration=4.0, dt=0.01, initial_state=PERTURBED,
                        faults=(Stuck(1, 1.0, math.inf, value=-0.02),))
    names = ("smo", "smo_1", "smo_3")
    runs = {}
    for known, scheme in schemes.items():
        sim = loop.simulator(observers=(scheme.detector, scheme.bank[1], scheme.bank[3]))
        runs[known] = (sim.run(scenario), sim.run_reference(scenario, rtol=1e-10, atol=1e-13))
    for name in names:
        fast, reference = (runs[True][k].observers[name].nu - runs[False][k].observers[name].nu
                           for k in (0, 1))
        assert np.max(np.abs(reference)) > 0.05
        assert np.max(np.abs(fast - reference)) < 0.01 * np.max(np.abs(reference)), name


def test_a_stuck_flap_leaves_its_observer_little_unmatched_injection(loop, schemes):
    """After a stuck flap the loop carries alpha and the other surfaces away from trim;
    1.9 s later (the second fault's arming) the linear bank observer of the flap has an
    unmatched injection 7x that of the observer that takes the known nonlinearity
    (3.0e-3 against 4.1e-4 evaluated, docs/model.md)."""
    scenario = Scenario(duration=7.0, dt=0.01, initial_state=PERTURBED,
                        faults=(Stuck(1, 5.0, math.inf, value=-0.006),))
    level = {}
    for known, scheme in schemes.items():
        design = scheme.bank[1]
        run = loop.simulator(observers=(design,)).run(scenario)
        rows = (run.t > 6.8) & (run.t <= 6.9)
        level[known] = np.mean(unmatched_residual(run.observers[design.name], design, rows))
    assert level[True] < 0.2 * level[False]


def test_discretisation_holds_the_known_rates_over_the_frame(schemes):
    rng = np.random.default_rng(8)
    form = schemes[True].bank[2].observer_form()
    T = 0.01
    d = discretise(form, T)
    z0, u, nu, psi = (rng.normal(size=6), rng.normal(size=4), rng.normal(size=4),
                      rng.normal(size=6))
    y0, y1 = rng.normal(size=4), rng.normal(size=4)

    def rhs(t, z):
        y = y0 + (y1 - y0) * t / T
        return form.F @ z + form.Bu @ u + form.Ky @ y + form.Gn @ nu + form.Bw @ psi

    exact = solve_ivp(rhs, (0, T), z0, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    step = d.Phi @ z0 + d.Gu @ u + d.Gy0 @ y0 + d.Gy1 @ y1 + d.Gn @ nu + d.Gw @ psi
    np.testing.assert_allclose(step, exact, rtol=1e-9, atol=1e-12)
    assert discretise(schemes[False].bank[2].observer_form(), T).Gw is None


def test_the_sampled_loop_takes_the_known_rates_too(loop, schemes):
    """By frames at 1 kHz (psi held over the frame) the known nonlinearity changes the
    injection of the flap's observer as it does in continuous time, on the stuck-flap run:
    the two changes agree within 5 % of their size."""
    common = dict(duration=3.0, dt=0.001, initial_state=PERTURBED,
                  faults=(Stuck(1, 1.0, math.inf, value=-0.02),))
    change = {}
    for sensors in (None, Sensors(frame_rate=1000.0)):
        nu = {}
        for known, scheme in schemes.items():
            run = loop.simulator(observers=(scheme.bank[1],)).run(
                Scenario(**common, sensors=sensors))
            nu[known], t = run.observers["smo_1"].nu, run.t
        change[sensors is None] = (t, nu[True] - nu[False])
    (t, framed), (tc, continuous) = change[False], change[True]
    continuous = continuous[np.searchsorted(tc, t - 1e-9)]
    late = t > 0.5
    assert np.max(np.abs(continuous[late])) > 0.05
    assert np.max(np.abs(framed[late] - continuous[late])) < 0.05 * np.max(np.abs(continuous))


def test_a_scheduled_scheme_refuses_the_known_nonlinearity():
    from smofdi.schedule import schedule_scheme

    with pytest.raises(ValueError, match="single design point"):
        schedule_scheme(None, known_nonlinearity=True)


def _pair_scheme(loop, known):
    from smofdi.detection.calibration import random_initial_state

    scheme = build_scheme(loop.linear, position_limit=loop.position_limit,
                          multiple_faults=True, known_nonlinearity=known)
    sim = loop.simulator(observers=scheme.observers())
    rng = np.random.default_rng(21)
    calibration = [sim.run(Scenario(duration=9.0, dt=0.01,
                                    initial_state=random_initial_state(rng)))
                   for _ in range(6)]
    return scheme.calibrate(calibration), sim


@pytest.fixture(scope="module")
def pair_scheme(loop):
    scheme, sim = _pair_scheme(loop, None)
    assert scheme.detector.known_nonlinearity  # with the pair bank by default
    return scheme, sim


@pytest.fixture(scope="module")
def linear_pair_scheme(loop):
    return _pair_scheme(loop, False)


def test_a_released_stuck_surface_is_not_a_second_fault(pair_scheme, monkeypatch):
    """A stuck rudder released after 3 s jumps to the command the loop wound up: its
    observer sees a step of unmatched injection, as from a second fault, but the isolating
    pair reconstructs the first surface as healthy again, which its stuck model does not
    predict. Without that check a second fault is reported."""
    scheme, sim = pair_scheme
    run = sim.run(Scenario(duration=9.5, dt=0.01, faults=(Stuck(3, 5.0, 8.0, value=0.02),)))
    d = scheme.diagnose(run)
    assert d.isolated_actuators == (3,) and d.second is None
    monkeypatch.setattr(type(scheme), "first_cleared", lambda self, *args: False)
    blind = scheme.diagnose(run)
    assert blind.second is not None and blind.second.alarm.onset >= 8.0


@pytest.mark.parametrize("faults, estimated", [
    ((Stuck(1, 5.0, math.inf, value=-0.006), Stuck(3, 7.0, math.inf, value=0.006)), True),
    ((Stuck(1, 5.0, math.inf, value=-0.006), Stuck(4, 7.0, math.inf, value=0.006)), True),
    ((Stuck(1, 5.0, math.inf, value=-0.02), Stuck(4, 7.0, math.inf, value=-0.006)), False),
])
def test_a_second_fault_after_a_stuck_flap_needs_the_known_nonlinearity(
        pair_scheme, linear_pair_scheme, faults, estimated):
    """A stuck flap, then a stuck rudder 2 s later (``two-faults`` runs 8, 42 and 137):
    both isolated, the second alarm within 0.6 s of its onset and, after a 0.006 rad flap,
    its stuck value within 10 %. (After a -0.02 rad flap the loop has wound the flap's
    command to its limit and the second's value comes out 55 % high.) The same bank of
    linear observers takes the other flap for the second fault."""
    scheme, sim = pair_scheme
    run = sim.run(Scenario(duration=9.5, dt=0.01, faults=faults))
    d = scheme.diagnose(run)
    first, second = faults
    assert d.isolated_actuators == (first.actuator, second.actuator)
    assert second.start <= d.second.alarm.onset <= second.start + 0.6
    assert d.metrics(faults).correct_isolation
    if estimated:
        estimate = d.estimates[second.actuator]
        assert estimate.kind == "stuck"
        assert estimate.offset == pytest.approx(second.value, rel=0.1)
    linear, linear_sim = linear_pair_scheme
    assert linear.diagnose(linear_sim.run(Scenario(duration=9.5, dt=0.01, faults=faults))
                           ).isolated_actuators != d.isolated_actuators



def test_a_campaign_file_takes_the_known_nonlinearity():
    from smofdi.campaigns.config import campaign_from_dict
    from smofdi.errors import ConfigError

    table = {"campaign": {"name": "t", "seed": 3, "runs": 10, "duration": 12.0},
             "detector": {"multiple_faults": True},
             "faults": {"kinds": ["stuck"], "actuators": [1, 3], "stuck_values": [0.006],
                        "onset": [5.0]}}
    default = campaign_from_dict(table)
    assert default.known_nonlinearity is None  # follows multiple_faults
    table["detector"]["known_nonlinearity"] = False
    assert campaign_from_dict(table).known_nonlinearity is False
    assert campaign_from_dict(table).digest() != default.digest()
    table["detector"]["known_nonlinearity"] = "yes"
    with pytest.raises(ConfigError, match="known_nonlinearity: expected true"):
        campaign_from_dict(table)
    table["detector"]["known_nonlinearity"] = True
    table["sensors"] = {"frame_rate": 100.0}
    table["trajectory"] = {"points": [[0.0, 15.0, 33528.0], [12.0, 15.5, 33528.0]],
                           "scheduled": True}
    with pytest.raises(ConfigError, match="scheduled flight computer moves"):
        campaign_from_dict(table)
