"""Trajectories, the scheduled trim and LQR, and the TS-fuzzy observer bank (issue: across the
flight envelope)."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smofdi.atmosphere import ussa76
from smofdi.cli import main
from smofdi.detection.calibration import calibration_scenarios
from smofdi.errors import ConfigError
from smofdi.faults import Stuck
from smofdi.models import Trajectory, parse_trajectory
from smofdi.schedule import (
    DEFAULT_GRID,
    DEFAULT_TRIM_GRID,
    EnvelopeGrid,
    ScheduledLoop,
    TrimTable,
    common_lyapunov,
    schedule_scheme,
    scheduled_scheme_for,
)
from smofdi.simulation import Scenario, Sensors
from smofdi.simulation.engine import trajectory_plant

ACCELERATE = "0:14:33528,20:16:33528"
FRAMES = Sensors(frame_rate=100.0)


# ---------------------------------------------------------------- trajectories
@pytest.mark.parametrize("spec, message", [
    ("0:14:33528,0:15:33528", "breakpoint 2"),
    ("0:14:33528,5:15:33528,4:16:33528", "breakpoint 3"),
    ("0:-1:33528", "breakpoint 1"),
    ("0:14:33528,5:15", None),
    ("a:b:c", "must be numbers"),
])
def test_bad_trajectories_are_refused_naming_the_breakpoint(spec, message):
    with pytest.raises(ValueError, match=message or "breakpoint"):
        parse_trajectory(spec)


def test_trajectory_outside_the_coefficients_or_the_atmosphere_names_the_breakpoint(model):
    with pytest.raises(ValueError, match="breakpoint 2.*Mach is outside the valid range"):
        parse_trajectory("0:15:33528,10:40:33528").check(model.aero)
    with pytest.raises(ValueError, match="breakpoint 3.*US Standard Atmosphere"):
        parse_trajectory("0:15:33528,5:15:34000,10:15:95000").check(model.aero)


def test_cli_refuses_a_bad_trajectory_with_its_message(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--trajectory", "0:14:33528,0:15:33528"])
    assert "breakpoint 2" in capsys.readouterr().err


def test_trajectory_interpolates_linearly_and_holds_outside():
    tr = parse_trajectory("2:14:30000,12:16:35000")
    mach, altitude = tr.at([0.0, 2.0, 7.0, 12.0, 30.0])
    np.testing.assert_allclose(mach, [14, 14, 15, 16, 16])
    np.testing.assert_allclose(altitude, [30000, 30000, 32500, 35000, 35000])


def test_plant_parameters_follow_the_trajectory_against_ussa76(model):
    tr = parse_trajectory("0:14:30000,10:16:36000,20:16:36000")
    plant = trajectory_plant(model, tr, 20.0)
    times = np.arange(plant.params.shape[0]) * plant.step
    v = model.vehicle
    for k in (0, 137, 250, 499, plant.params.shape[0] - 1):
        mach, altitude = tr.at(times[k])
        air = ussa76(float(altitude))  # independent: the atmosphere and q = rho V^2 / 2
        speed = mach * air.speed_of_sound
        q = 0.5 * air.density * speed**2
        row = plant.params[k]
        np.testing.assert_allclose(row[5], q * v.S, rtol=1e-12)  # q S
        np.testing.assert_allclose(row[4], speed, rtol=1e-12)
        np.testing.assert_allclose(row[8], mach, rtol=1e-12)
        gravity = v.mass * v.g0 * (v.r0 / (v.r0 + altitude)) ** 2
        np.testing.assert_allclose(row[7], gravity, rtol=1e-12)
        np.testing.assert_allclose(row[10], model.condition.velocity / speed, rtol=1e-12)


def test_a_constant_trajectory_flies_as_the_fixed_model(simulator):
    base = Scenario(duration=4.0, initial_state=(0.01, 0, 0, 0.005, 0, 0))
    fixed = simulator.run(base)
    c = simulator.model.condition
    flown = simulator.run(replace(base, trajectory=Trajectory.point(c.mach, c.altitude)))
    np.testing.assert_allclose(flown.x, fixed.x, atol=1e-13, rtol=0)


def test_the_dynamics_along_a_trajectory_are_the_model_at_that_condition(simulator, model):
    """The trajectory right-hand side at a time is the model rebuilt at that condition (a
    new coefficient table compiled at that speed), to rounding."""
    tr = parse_trajectory("0:14:31000,10:17:37000")
    f = simulator.dynamics_of(Scenario(trajectory=tr))
    x = model.trim().x + np.array([0.01, -0.02, 0.015, 0.01, 0.004, 0.003])
    u = model.trim().u + 0.01
    for t in (0.0, 3.7, 10.0):
        mach, altitude = tr.at(t)
        other = model.with_condition(mach=float(mach), altitude=float(altitude))
        np.testing.assert_allclose(f(t, x, u), other.rhs(x, u), rtol=1e-11, atol=1e-13)


def test_compiled_run_along_a_trajectory_matches_the_reference_integrator(simulator):
    scenario = Scenario(duration=3.0, dt=0.005, initial_state=(0.01, 0, 0, 0.005, 0, 0),
                        trajectory=parse_trajectory("0:14:33000,3:16:34500"))
    run = simulator.run(scenario)
    ref = simulator.run_reference(scenario, times=run.t)
    # RK4 at 5 ms against Radau at 1e-10 (the reference computes the parameters at each t,
    # the loop interpolates its 20 ms table)
    np.testing.assert_allclose(run.x, ref.x, atol=2e-8, rtol=0)


def test_relative_stuck_along_a_trajectory_holds_the_onset_trim(simulator, model):
    """The surface holds trim + value from the onset on (the trim table's trim there, which
    is the exact trim to the table's accuracy), whatever the trim does afterwards."""
    from smofdi.models.envelope import trim_table

    tr = parse_trajectory(ACCELERATE)
    scenario = Scenario(duration=14.0, faults=(Stuck(1, 12.0, 14.0, value=0.006),),
                        trajectory=tr)
    run = simulator.run(scenario)
    mach, altitude = tr.at(12.0)
    _, table_u = trim_table(simulator.model).operating_points(mach, altitude)
    exact = model.with_condition(mach=float(mach), altitude=float(altitude)).trim().u[0]
    assert abs(table_u[0, 0] - exact) < 2.5e-4
    after = (run.t > 12.05) & (run.t < 13.95)
    held = run.u[after, 0] + run.u_trim[0]
    np.testing.assert_allclose(held, table_u[0, 0] + 0.006, atol=1e-12, rtol=0)


# ---------------------------------------------------------------- membership and trims
@settings(max_examples=60, deadline=None)
@given(st.floats(10.0, 18.0), st.floats(28000.0, 38000.0))
def test_memberships_are_a_partition_that_reproduces_bilinear_functions(mach, altitude):
    vertex, weight = DEFAULT_GRID.membership(mach, altitude)
    assert np.all(weight >= 0)
    assert abs(weight.sum() - 1.0) < 1e-12
    corners = np.array([DEFAULT_GRID.vertex(k) for k in vertex[0]])
    f = 2.0 + 3.0 * corners[:, 0] - 1e-4 * corners[:, 1] + 1e-5 * corners[:, 0] * corners[:, 1]
    exact = 2.0 + 3.0 * mach - 1e-4 * altitude + 1e-5 * mach * altitude
    assert abs(weight[0] @ f - exact) < 1e-9 * max(abs(exact), 1.0)


def test_membership_is_one_at_its_own_vertex_and_refuses_points_outside():
    for k in (0, 17, DEFAULT_GRID.size - 1):
        vertex, weight = DEFAULT_GRID.membership(*DEFAULT_GRID.vertex(k))
        assert weight[0, list(vertex[0]).index(k)] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="outside the schedule's grid"):
        DEFAULT_GRID.membership(19.0, 33000.0)


def test_trim_table_holds_trims_at_its_vertices_and_is_close_between(model):
    table = TrimTable(model, EnvelopeGrid((14.0, 14.25, 14.5), (33000.0, 34000.0)))
    scale = None
    for k in range(table.grid.size):
        point = table.point(k)
        local = model.with_condition(mach=table.grid.vertex(k)[0],
                                     altitude=table.grid.vertex(k)[1])
        scale = local.derivative_scale()
        assert np.max(np.abs(local.rhs(point.x, point.u) / scale)) <= 1e-8
    for mach, altitude in ((14.125, 33500.0), (14.4, 33200.0)):
        x_op, u_op = table.operating_points(mach, altitude)
        exact = model.with_condition(mach=mach, altitude=altitude).trim()
        # a table of Mach by 0.25 and 1 km: within 1e-3 rad (the default, twice as fine in
        # each, within 7.1e-4 rad over its cells, docs/model.md)
        assert np.max(np.abs(u_op[0] - exact.u)) < 1e-3
        assert np.max(np.abs(x_op[0] - exact.x)) < 6e-4


def test_a_vertex_without_a_trim_is_named(model):
    loop = ScheduledLoop.design(model, EnvelopeGrid((10.0, 11.0), (36000.0, 38000.0)))
    missing = [k for k, lp in enumerate(loop.loops) if lp is None]
    assert [loop.grid.vertex(k) for k in missing] == [(10.0, 38000.0)]
    with pytest.raises(ValueError, match="Mach 10, 38000 m.*no trim"):
        loop.check_vertices(range(loop.grid.size))


# ---------------------------------------------------------------- the LMI certificate
def test_common_lyapunov_certificate_checked_without_the_solver():
    rng = np.random.default_rng(3)
    base = np.array([[-1.0, 4.0], [0.0, -2.0]])
    matrices = [base + 0.2 * rng.normal(size=(2, 2)) for _ in range(4)]
    P, decay = common_lyapunov(matrices)
    assert P is not None and decay > 0
    assert np.min(np.linalg.eigvalsh(P)) > 0
    for A in matrices:
        S = P @ A + A.T @ P + 2.0 * decay * P
        assert np.max(np.linalg.eigvalsh(0.5 * (S + S.T))) < 0


def test_common_lyapunov_refuses_a_pair_without_one():
    """Two stable matrices whose convex combination is unstable have no common Lyapunov
    matrix; the search must say so."""
    A1 = np.array([[-0.1, 5.0], [0.0, -0.1]])
    A2 = A1.T.copy()
    assert np.max(np.linalg.eigvals(0.5 * (A1 + A2)).real) > 0
    P, decay = common_lyapunov([A1, A2])
    assert P is None and decay == 0.0


# ---------------------------------------------------------------- the scheduled scheme
@pytest.fixture(scope="module")
def scheduled(model):
    tr = parse_trajectory(ACCELERATE)
    scheme = scheduled_scheme_for(model, tr, 20.0, sensors=FRAMES)
    simulator = scheme.simulator()
    calibration = calibration_scenarios(12, np.random.default_rng(11), sensors=FRAMES,
                                        trajectory=tr)
    return scheme.calibrate(simulator.run_batch(calibration)), simulator, tr


def test_scheduled_certificates_hold(scheduled):
    scheme, _, _ = scheduled
    for name, certificate in scheme.certificates.items():
        assert certificate.feasible, name
        assert certificate.margin > 0
        if certificate.P is not None:
            assert np.min(np.linalg.eigvalsh(certificate.P)) > 0


def test_blended_observer_equals_the_local_one_at_a_vertex(model):
    """At a vertex the scheduled flight computer is that vertex's own loop and observers."""
    grid = EnvelopeGrid((14.0, 15.0), (32000.0, 34000.0))
    loop = ScheduledLoop.design(model, grid)
    scheme = schedule_scheme(loop, sensors=FRAMES)
    k = 3  # Mach 15, 34000 m
    local = loop.loops[k]
    plain = scheme.schemes[k].simulator_for(local)
    scenario = Scenario(duration=3.0, initial_state=(0.01, 0, -0.01, 0.004, 0.002, 0),
                        sensors=FRAMES, faults=(Stuck(2, 1.5, 3.0, value=0.01),))
    at_vertex = replace(scenario, trajectory=Trajectory.point(*grid.vertex(k)))
    a = scheme.simulator().run(at_vertex)
    b = plain.run(at_vertex)
    # the two trims of the vertex (the trim table's, the local loop's) agree to the trim's
    # own tolerance (scaled residual 1e-9), not to the last digit
    np.testing.assert_allclose(a.x, b.x, atol=1e-10, rtol=0)
    for name in b.observers:
        np.testing.assert_allclose(a.observers[name].nu, b.observers[name].nu, atol=1e-9)


def _design_arrays(scheme):
    return [np.concatenate([d.L.ravel(), d.lmi.P2.ravel(), [d.rho], d.W.ravel()])
            for d in scheme.observers()]


def test_vertex_designs_on_processes_equal_those_in_turn(model, monkeypatch):
    """The vertices' designs and the trim table's cells run on forked processes (one per
    core); the schemes and trims are those designed in turn, to the last digit."""
    import smofdi.schedule as schedule

    grid = EnvelopeGrid((14.0, 15.0), (32000.0, 34000.0))
    # a trim table of its own (the shared one may hold these cells already)
    loop = ScheduledLoop.design(model, grid, trim_grid=DEFAULT_TRIM_GRID)
    cells = [32 * 21 + 8, 32 * 21 + 9, 33 * 21 + 8, 33 * 21 + 9]  # Mach 14-14.125, 32-32.5 km
    assert loop.trims.missing(cells) == cells
    forked = schedule_scheme(loop, sensors=FRAMES, trim_cells=cells)
    used = []
    real = schedule.fork_map
    monkeypatch.setattr(schedule, "fork_map",
                        lambda f, jobs: used.append(len(jobs)) or real(f, jobs, processes=1))
    fresh = ScheduledLoop.design(model, grid, trim_grid=loop.trims.grid)
    in_turn = schedule_scheme(fresh, sensors=FRAMES, trim_cells=cells)
    assert used == [4 + len(cells)]
    for a, b in zip(forked.schemes, in_turn.schemes, strict=True):
        for x, y in zip(_design_arrays(a), _design_arrays(b), strict=True):
            np.testing.assert_array_equal(x, y)
    for k in cells:
        pa, pb = loop.trims.point(k), fresh.trims.solve(k)
        np.testing.assert_array_equal(np.concatenate([pa.x, pa.u]), np.concatenate([pb.x, pb.u]))
    assert loop.trims.missing(cells) == []


def test_scheduled_scheme_flies_the_trajectory_without_alarm_and_isolates(scheduled):
    scheme, simulator, tr = scheduled
    scenarios = calibration_scenarios(8, np.random.default_rng(99), sensors=FRAMES,
                                      trajectory=tr)
    for result in simulator.run_batch(scenarios):
        assert not scheme.diagnose(result).detected
    faulty = [replace(s, faults=(Stuck(i + 1, 12.0, 20.0, value=v),))
              for i, (s, v) in enumerate(zip(scenarios[:4], (0.006, -0.006, 0.006, -0.006),
                                             strict=True))]
    for scenario, result in zip(faulty, simulator.run_batch(faulty), strict=True):
        diagnosis = scheme.diagnose(result)
        assert diagnosis.detected
        assert 0.0 <= diagnosis.detection_time - 12.0 <= 0.3
        assert diagnosis.isolated_actuators == (scenario.faults[0].actuator,)


def test_a_flight_flown_again_is_the_same_flight(scheduled):
    """Runs along the same trajectory share the schedule's blend and operating point
    (FlightSchedule.along); flying one leaves them as they were: the same scenario flown
    twice, and after another one, gives the same samples, and the diagnosis's operating
    point at t = 0 is the trim table's."""
    scheme, simulator, tr = scheduled
    first, other = calibration_scenarios(2, np.random.default_rng(5), sensors=FRAMES,
                                         trajectory=tr)
    a = simulator.run(first)
    simulator.run(other)
    b = simulator.run(first)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u_c, b.u_c)
    _, u_op = scheme.flight.operating_point(tr, [0.0])
    np.testing.assert_array_equal(scheme.flight.along(tr, b.t)[3][0], u_op[0])


def test_single_point_scheme_alarms_on_the_trajectory(loop):
    """The reason for the schedule: the paper's scheme, calibrated at its point, raises an
    alarm along Mach 14 -> 16 without any fault."""
    from smofdi.detection.scheme import build_scheme

    scheme = build_scheme(loop.linear, sensors=FRAMES, position_limit=loop.position_limit)
    simulator = scheme.simulator_for(loop)
    scheme = scheme.calibrate(simulator.run_batch(calibration_scenarios(
        8, np.random.default_rng(5), sensors=FRAMES)))
    flown = simulator.run(Scenario(sensors=FRAMES, trajectory=parse_trajectory(ACCELERATE),
                                   initial_state=(0.001,) * 6))
    assert scheme.diagnose(flown).detected


def test_a_scheduled_loop_needs_frames(scheduled):
    _, simulator, tr = scheduled
    with pytest.raises(ValueError, match="runs by frames"):
        simulator.run(Scenario(duration=1.0, trajectory=tr))


def test_campaign_trajectory_table_is_validated():
    from smofdi.campaigns.config import campaign_from_dict

    base = {"campaign": {"name": "t", "seed": 1, "runs": 2},
            "faults": {"kinds": ["stuck"], "actuators": [1]}}
    with pytest.raises(ConfigError, match="breakpoint 2"):
        campaign_from_dict({**base, "trajectory": {"points": [[0, 14, 33528], [0, 15, 33528]]}})
    with pytest.raises(ConfigError, match="frame_rate"):
        campaign_from_dict({**base, "trajectory": {"points": [[0, 14, 33528]],
                                                   "scheduled": True}})
    config = campaign_from_dict({**base, "sensors": {"frame_rate": 100},
                                 "trajectory": {"points": [[0, 14, 33528], [20, 16, 33528]],
                                                "mach_offset": [-0.5, 0.5],
                                                "scheduled": True}})
    assert config.trajectory.mach == (14.0, 16.0) and config.scheduled


def test_a_frame_of_the_schedule_blends_and_moves_to_the_new_operating_point(scheduled):
    """One call of the compiled schedule step against numpy: the bank is the weighted sum of
    the vertices' discretised observers, and the observers' states, the last measurement
    (and the delayed ones) and the last command move by minus the operating point's change."""
    import numba

    from smofdi.simulation.core import apply_schedule

    @numba.njit
    def step(schedule, j, loop, frames):
        apply_schedule(schedule, j, loop, frames)

    _, simulator, tr = scheduled
    scenario = Scenario(duration=20.0, sensors=FRAMES, trajectory=tr)
    _, frame_at, _ = scenario.layout()
    frames, _, _ = simulator._frames(scenario, frame_at)
    sc = frames.schedule
    loop = simulator.schedule.loop_record(simulator.packed.loop, sc)
    rng = np.random.default_rng(8)
    j = 730  # a frame where the blend is updated (10 Hz: every 10th frame)
    loop.x_op[:] = sc.x_op[j - 1]
    loop.u_op[:] = sc.u_op[j - 1]
    frames.z[:] = rng.normal(size=frames.z.size)
    frames.y_prev[:] = rng.normal(size=frames.y_prev.size)
    frames.u_prev[:] = rng.normal(size=frames.u_prev.size)
    z, y_prev, u_prev = frames.z.copy(), frames.y_prev.copy(), frames.u_prev.copy()
    ring = frames.ring.copy()
    step(sc, j, loop, frames)
    dx, du = sc.x_op[j] - sc.x_op[j - 1], sc.u_op[j] - sc.u_op[j - 1]
    assert np.max(np.abs(dx)) > 0
    np.testing.assert_allclose(loop.x_op, sc.x_op[j], rtol=0, atol=0)
    nz = frames.bank.nz
    offsets = np.concatenate([[0], np.cumsum(nz)])
    for o in range(nz.size):
        part = slice(offsets[o], offsets[o + 1])
        np.testing.assert_allclose(frames.z[part], z[part] - sc.shift[o, :nz[o]] @ dx,
                                   rtol=0, atol=1e-15)
    C = loop.C
    np.testing.assert_allclose(frames.y_prev, y_prev - C @ dx, rtol=0, atol=1e-15)
    np.testing.assert_allclose(frames.ring, ring - C @ dx, rtol=0, atol=1e-15)
    np.testing.assert_allclose(frames.u_prev, u_prev - du, rtol=0, atol=1e-15)
    w, v = sc.weight[j], sc.vertex[j]
    for name in ("F", "Bu", "Ky", "Gn", "P2", "rho", "sigma"):
        expected = np.tensordot(w, getattr(sc, name)[v], axes=1)
        np.testing.assert_allclose(getattr(frames.bank, name), expected, rtol=1e-14,
                                   atol=1e-300)
    np.testing.assert_allclose(loop.K, np.tensordot(w, sc.K[v], axes=1), rtol=1e-14)


def test_envelope_map_writes_its_outputs_and_separates_the_schemes(tmp_path, model):
    import json

    from smofdi.envelope import EnvelopeSettings, envelope_map

    settings = EnvelopeSettings(
        mach=(14.5, 15.5, 16.0), altitude=(33000.0,), grid=EnvelopeGrid((14.0, 15.0, 16.0),
                                                                      (32000.0, 34000.0)),
        runs=1, calibration_runs=6, duration=8.0, onset=5.0, trajectory_duration=14.0,
        trajectory_onset=10.0, sensors=FRAMES,
        trajectories=(("accelerate", "0:14.2:33000,14:15.8:33500"),))
    report = envelope_map(tmp_path, settings, model)
    for name in ("envelope.json", "envelope.html", "false_alarm_rate.png",
                 "detection_delay.png", "isolation_rate.png"):
        assert (tmp_path / name).stat().st_size > 0
    saved = json.loads((tmp_path / "envelope.json").read_text())
    assert saved["summary"]["scheduled"]["points_with_false_alarms"] == 0
    assert saved["summary"]["single-point"]["points_with_false_alarms"] >= 2
    assert report["summary"]["scheduled"]["trajectories"]["accelerate"]["isolation_rate"] == 1.0
    from smofdi.reporting import check_html

    page = (tmp_path / "envelope.html").read_text()
    assert check_html(page, tmp_path) == []  # no NaN or raw JSON: the sensors in words
    assert "sensors sampled at 100 Hz" in page


def test_cli_simulates_a_scheduled_trajectory(capsys):
    import json

    assert main(["simulate", "--trajectory", "0:14:33528,14:15.4:33528", "--scheduled",
                 "--duration", "14", "--calibration-runs", "4", "--fault",
                 "stuck:2:-0.006:10:14", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["scheduled"] and payload["trajectory"][1] == [14.0, 15.4, 33528.0]
    assert payload["isolated_actuators"] == [2]
    assert 10.0 <= payload["detection_time"] <= 10.3


def test_calibration_without_a_completed_run_says_why(scheduled):
    """A scheduled loop asked to run without frames fails every calibration run; the
    calibration's error carries the runs' own reason."""
    scheme, simulator, tr = scheduled
    failed = simulator.run_batch([Scenario(duration=1.0, trajectory=tr)] * 2, workers=1)
    with pytest.raises(ValueError, match="runs by frames"):
        scheme.calibrate(failed)
