"""The nonlinear HSV model, its coefficient sets, trim and linearisation (eqs. 1-4)."""

import math
import shutil
import tomllib

import control
import numpy as np
import pytest

from smofdi.atmosphere import exponential, ussa76
from smofdi.errors import ConfigError, TrimError
from smofdi.models import HSVModel, TrimSpec, load_aero
from smofdi.models.linearize import complex_step_jacobian


def central_difference(function, point, step=1e-6):
    columns = []
    for j in range(point.size):
        e = np.zeros(point.size)
        e[j] = step
        columns.append((function(point + e) - function(point - e)) / (2 * step))
    return np.column_stack(columns)


# ---------------------------------------------------------------- atmosphere
@pytest.mark.parametrize(
    "altitude, temperature, pressure, density",
    [  # U.S. Standard Atmosphere 1976, geometric altitude (NOAA-S/T 76-1562, Table I)
        (0.0, 288.150, 101325.0, 1.2250),
        (10000.0, 223.252, 26499.9, 0.41351),
        (20000.0, 216.650, 5529.30, 0.088910),
        (30000.0, 226.509, 1197.03, 0.018410),
        (40000.0, 250.350, 287.143, 3.9957e-3),
        (50000.0, 270.650, 79.7787, 1.0269e-3),
        (70000.0, 219.585, 5.22082, 8.2829e-5),
    ],
)
def test_ussa76_matches_the_published_table(altitude, temperature, pressure, density):
    air = ussa76(altitude)
    assert air.temperature == pytest.approx(temperature, abs=0.01)
    assert air.pressure == pytest.approx(pressure, rel=2e-4)
    assert air.density == pytest.approx(density, rel=2e-4)


def test_atmosphere_at_the_cruise_point():
    # hsv-aero-data.md section 4: 33,528 m -> rho 0.010647 (USSA76), 0.012520 (exponential)
    assert ussa76(33528.0).density == pytest.approx(0.010647, rel=1e-4)
    assert ussa76(33528.0).speed_of_sound == pytest.approx(305.63, abs=0.01)
    assert exponential(33528.0).density == pytest.approx(0.012520, rel=1e-4)


def test_atmosphere_rejects_altitudes_outside_the_model():
    with pytest.raises(ValueError, match="outside the US Standard Atmosphere"):
        ussa76(120000.0)


# ---------------------------------------------------------------- coefficient sets
def reference_model():
    """The flight condition of hsv-aero-data.md section 5.2 (its single fin, the rudder
    split into two halves)."""
    return HSVModel.build("winged-cone-single-fin", velocity=4590.288,
                          atmosphere="exponential")


def test_dynamic_pressure_and_gravity_of_the_reference_condition():
    model = reference_model()
    assert model.condition.dynamic_pressure == pytest.approx(131907.5, rel=1e-5)
    g = 9.80665 * (6.371e6 / (6.371e6 + 33528.0)) ** 2
    assert model.condition.gravity == pytest.approx(136080.0 * g, rel=1e-12)


# hsv-aero-data.md section 5.2 ([derived]): d(coefficient)/d(alpha, beta, d1..d4, Ma) per rad
TABLE_5_2 = {
    "Cx": [2.466e-2, 0, -5.602e-3, -5.602e-3, -4.22e-5, -4.22e-5, -4.26e-4],
    "Cy": [6.791e-1, 0, -1.713e-2, -1.713e-2, 0, 0, 1.367e-3],
    "Cz": [0, -3.703e-1, 3.9e-5, -3.9e-5, 5.820e-3, 5.820e-3, 0],
    "mx": [0, -1.386e-2, 5.383e-3, -5.383e-3, 1.211e-3, 1.211e-3, 0],
    "my": [0, 4.652e-2, 1.208e-3, -1.208e-3, 5.511e-3, 5.511e-3, 0],
    "mz": [3.704e-3, 0, 1.240e-2, 1.240e-2, 0, 0, -1.040e-3],
}


def test_winged_cone_derivatives_reproduce_table_5_2():
    model = reference_model()
    alpha, delta = math.radians(2.608), math.radians(-2.9155)
    v = np.array([15.0, alpha, 0.0, delta, delta, 0.0, 0.0, 0.0, 0.0, 0.0])
    J = complex_step_jacobian(model.table.evaluate, v)[:, [1, 2, 3, 4, 5, 6, 0]]
    value = model.table.evaluate(v)
    # values at trim: Cx = 0.004952, Cy = 0.029918 (printed to 4 significant digits)
    assert value[0] == pytest.approx(0.004952, rel=5e-4)
    assert value[1] == pytest.approx(0.029918, rel=5e-4)
    for row, channel in enumerate(("Cx", "Cy", "Cz", "mx", "my", "mz")):
        expected = np.array(TABLE_5_2[channel])
        # the table prints 3-4 significant digits: 0.15 % relative, 1e-9 absolute for zeros
        np.testing.assert_allclose(J[row], expected, rtol=1.5e-3, atol=1e-9, err_msg=channel)


def test_winged_cone_trim_reproduces_section_5_2():
    model = reference_model()
    # the reference used g0 = 9.81; gravity enters through CL_req = G / (q S)
    point = model.trim()
    alpha_ref = 2.608 + (9.80665 / 9.81 - 1) * 0.02992 / 0.6791 * 180 / math.pi
    assert math.degrees(point.x[3]) == pytest.approx(alpha_ref, abs=2e-3)
    assert math.degrees(point.u[0]) == pytest.approx(-2.916, abs=3e-3)
    assert point.u[0] == pytest.approx(point.u[1], abs=1e-10)  # symmetric surfaces
    assert abs(point.u[2]) < 1e-6 and abs(point.u[3]) < 1e-6


def test_paper_lsq_derivatives_reproduce_section_5_3():
    model = HSVModel.build(aero="paper-lsq")
    alpha, delta = math.radians(2.531), math.radians(-4.437)
    v = np.array([15.0, alpha, 0.0, delta, delta, 0.0, 0.0, 0.0, 0.0, 0.0])
    J = complex_step_jacobian(model.table.evaluate, v)
    assert J[1, 1] == pytest.approx(0.678, abs=5e-4)  # dCy/dalpha
    assert J[5, 1] == pytest.approx(-0.0051, abs=5e-5)  # dmz/dalpha: stable, unlike the GHV
    assert J[5, 3] == pytest.approx(0.0123, abs=1e-4)
    assert J[5, 4] == pytest.approx(0.0123, abs=3e-4)


def test_paper_lsq_set_has_exactly_the_terms_of_eq_3():
    aero = load_aero("paper-lsq")
    assert len(aero.data["coefficients"]) == 45
    table = aero.table(4584.0, 24.384)
    # no rate terms (the paper's structure has no damping)
    assert not np.any(table.var[table.power > 0] >= 7)


def _write_modified(tmp_path, mutate):
    source = load_aero("paper-lsq").origin
    path = tmp_path / "custom.toml"
    shutil.copy(source, path)
    text = mutate(path.read_text())
    path.write_text(text)
    return path


def test_user_coefficient_file_loads_from_a_path(tmp_path):
    path = _write_modified(tmp_path, lambda t: t.replace("Cmz_a = -1.053620e-01",
                                                         "Cmz_a = -2.0e-01"))
    model = HSVModel.from_file(path)
    assert model.aero.data["coefficients"]["Cmz_a"] == -0.2
    assert model.trim().residual <= 1e-9


@pytest.mark.parametrize(
    "mutate, key",
    [
        (lambda t: t.replace("Cxd4 = -7.346846e-05\n", ""), "Cxd4"),
        (lambda t: t.replace("Cya2 = 4.386706e-03", "Cya2 = nan"), "Cya2"),
        (lambda t: t.replace("Czab =", "Czba ="), "Czba"),
        (lambda t: t.replace("[valid_range]", "[valid_ranges]"), "valid_range"),
    ],
    ids=["missing", "nan", "typo", "table-typo"],
)
def test_bad_coefficient_files_are_rejected_naming_the_key(tmp_path, mutate, key):
    path = _write_modified(tmp_path, mutate)
    with pytest.raises(ConfigError, match=key):
        load_aero(path)


def test_bad_monomial_in_winged_cone_file_is_rejected(tmp_path):
    path = tmp_path / "wc.toml"
    shutil.copy(load_aero("winged-cone").origin, path)
    path.write_text(path.read_text().replace("A2M2D2 = 2.1026e-12", "A2Q2 = 2.1026e-12"))
    with pytest.raises(ConfigError, match="A2Q2"):
        load_aero(path)
    shutil.copy(load_aero("winged-cone").origin, path)
    path.write_text(path.read_text().replace("[CLa]\n\"1\"", "[CLa]\nD"))
    with pytest.raises(ConfigError, match="no deflection"):
        load_aero(path)


def test_every_shipped_file_records_its_source():
    for name in ("winged-cone", "paper-lsq"):
        aero = load_aero(name)
        assert aero.source and all(aero.source.values())
    with open(load_aero("winged-cone").origin, "rb") as handle:
        assert "NASA TM-102610" in tomllib.load(handle)["source"]["report"]


# ---------------------------------------------------------------- dynamics
def test_inertia_fit_reproduces_the_reference_values(model):
    # hsv-aero-data.md 2.2 [derived]: fit 1 at 136,080 kg -> 1.335e6 and 1.334e7
    assert model.vehicle.Jxx == pytest.approx(1.335e6, rel=1e-3)
    assert model.vehicle.Jzz == pytest.approx(1.334e7, rel=1e-3)


def test_euler_term_option_flips_only_the_gyroscopic_terms(model, rng):
    standard = model.with_condition(euler_terms="standard")
    x = rng.normal(scale=0.05, size=6)
    u = rng.normal(scale=0.02, size=4)
    difference = model.dynamics(0, x, u) - standard.dynamics(0, x, u)
    v = model.vehicle
    expected = 2 * np.array([
        (v.Jzz - v.Jyy) * x[1] * x[2] / v.Jxx,
        (v.Jxx - v.Jzz) * x[0] * x[2] / v.Jyy,
        (v.Jyy - v.Jxx) * x[0] * x[1] / v.Jzz,
        0, 0, 0,
    ])
    np.testing.assert_allclose(difference, expected, rtol=1e-12, atol=1e-18)


def test_kinematic_rows_follow_eq_1(model, rng):
    # With the aerodynamic and gravity terms removed (G = 0 and coefficients set to 0 by a
    # zero dynamic pressure would not be a valid flight), compare the alpha row directly.
    x = rng.normal(scale=0.05, size=6)
    u = np.zeros(4)
    c = model.coefficients(x, u)
    cond, veh = model.condition, model.vehicle
    Y = cond.dynamic_pressure * veh.S * c[1]
    Z = cond.dynamic_pressure * veh.S * c[2]
    G, mV = cond.gravity, veh.mass * cond.velocity
    wx, wy, wz, a, b, g = x
    expected = [
        wz + math.tan(b) * (wy * math.sin(a) - wx * math.cos(a)) - (Y - G * math.cos(g))
        / (mV * math.cos(b)),
        wx * math.sin(a) + wy * math.cos(a) + (Z + G * math.sin(g)) / mV,
        (wx * math.cos(a) - wy * math.sin(a)) / math.cos(b)
        + (Y * math.tan(b) - G * math.tan(b) * math.cos(g)) / mV,
    ]
    np.testing.assert_allclose(model.dynamics(0, x, u)[3:], expected, rtol=1e-12)


@pytest.mark.parametrize("argument", ["x", "u"])
def test_non_finite_arguments_raise_value_error_naming_them(model, argument):
    x, u = np.zeros(6), np.zeros(4)
    bad = {"x": x, "u": u}
    bad[argument] = bad[argument].copy()
    bad[argument][1] = np.nan
    with pytest.raises(ValueError, match=f"^{argument} must be finite"):
        model.dynamics(0.0, bad["x"], bad["u"])
    with pytest.raises(ValueError, match=f"{argument} must have"):
        model.dynamics(0.0, np.zeros(7) if argument == "x" else x,
                       np.zeros(3) if argument == "u" else u)


def test_mach_outside_the_valid_range_is_an_error():
    with pytest.raises(ValueError, match="outside the valid range"):
        HSVModel.build(mach=30.0)
    with pytest.warns(UserWarning, match="outside the valid range"):
        HSVModel.build(aero="paper-lsq", mach=10.0, strict_range=False)


# ---------------------------------------------------------------- trim
@pytest.mark.parametrize("aero", ["winged-cone", "paper-lsq"])
def test_trim_residual_is_below_1e_9(aero):
    model = HSVModel.build(aero=aero)
    point = model.trim()
    assert point.residual <= 1e-9
    scaled = model.dynamics(0, point.x, point.u) / model.derivative_scale()
    assert np.max(np.abs(scaled)) <= 1e-9
    np.testing.assert_array_equal(point.x[[0, 1, 2, 4, 5]], 0.0)


def test_paper_lsq_trim_needs_the_rudders():
    # the fitted set is not left/right symmetric: delta_1 = delta_2 with the rudders at zero
    # leaves a side force and a yaw moment that only the rudders can cancel
    model = HSVModel.build(aero="paper-lsq")
    point = model.trim()
    assert abs(point.u[0] - point.u[1]) > 1e-5
    assert abs(point.u[2]) > 1e-3
    symmetric = TrimSpec(free_inputs=("delta_1", "delta_2"), fixed={"delta_3": 0, "delta_4": 0})
    with pytest.raises(TrimError, match="residual"):
        model.trim(symmetric)


def test_user_trim_specification_with_fixed_alpha():
    model = HSVModel.default()
    spec = TrimSpec(free_states=("beta",), fixed={"alpha": 0.0},
                    free_inputs=("delta_1", "delta_2", "delta_3", "delta_4"))
    with pytest.raises(TrimError):
        model.trim(spec)  # at alpha = 0 the surfaces cannot make the lift that carries the weight
    free_gamma = TrimSpec(free_states=("alpha", "gamma_v"))
    assert model.trim(free_gamma).residual <= 1e-9


def test_trim_fails_clearly_when_no_equilibrium_exists():
    model = HSVModel.build(altitude=60000.0)  # too little dynamic pressure to carry the weight
    with pytest.raises(TrimError, match="within its valid range.*at a bound: alpha"):
        model.trim()


def test_trim_spec_rejects_bad_names(model):
    with pytest.raises(ValueError, match="unknown state 'alfa'"):
        model.trim(TrimSpec(free_states=("alfa",)))
    with pytest.raises(ValueError, match="unknown input 'delta_5'"):
        model.trim(TrimSpec(free_inputs=("delta_5",)))
    with pytest.raises(ValueError, match="both free and fixed"):
        TrimSpec(fixed={"alpha": 0.05})
    with pytest.raises(ValueError, match="both free and fixed"):
        model.trim(TrimSpec(fixed={"delta_1": 0.0}))  # every input is free by default


# ---------------------------------------------------------------- linearisation
@pytest.mark.parametrize("aero", ["winged-cone", "paper-lsq"])
def test_linearisation_equals_central_differences(aero):
    model = HSVModel.build(aero=aero)
    point = model.trim()
    linear = model.linearize(point)
    A_cd = central_difference(lambda x: model.dynamics(0, x, point.u), point.x)
    B_cd = central_difference(lambda u: model.dynamics(0, point.x, u), point.u)
    for exact, approx in ((linear.A, A_cd), (linear.B, B_cd)):
        scale = np.max(np.abs(exact))
        np.testing.assert_allclose(approx, exact, rtol=0, atol=1e-6 * scale)


def test_linear_model_defaults_and_statespace(linear):
    np.testing.assert_array_equal(linear.C, np.hstack([np.eye(4), np.zeros((4, 2))]))
    assert linear.D.shape == (6, 1) and linear.D[3, 0] == 0.1
    sys = linear.to_statespace()
    assert isinstance(sys, control.StateSpace)
    np.testing.assert_allclose(np.sort_complex(sys.poles()),
                               np.sort_complex(np.linalg.eigvals(linear.A)), atol=1e-12)
    assert linear.to_statespace(include_uncertainty=True).ninputs == 5
    with pytest.raises(ValueError):
        linear.A[0, 0] = 1.0  # frozen


LONGITUDINAL, LATERAL = [2, 3], [0, 1, 4, 5]  # (omega_z, alpha) and (omega_x, omega_y, beta, gamma_v)


def modes(A):
    """Eigenvalues of the longitudinal and lateral blocks, after checking that the two
    decouple at a symmetric trim (beta = 0): then they are the eigenvalues of A."""
    for rows, cols in ((LONGITUDINAL, LATERAL), (LATERAL, LONGITUDINAL)):
        assert np.max(np.abs(A[np.ix_(rows, cols)])) <= 1e-12 * np.max(np.abs(A))
    lon = np.linalg.eigvals(A[np.ix_(LONGITUDINAL, LONGITUDINAL)])
    lat = np.linalg.eigvals(A[np.ix_(LATERAL, LATERAL)])
    np.testing.assert_allclose(np.sort_complex(np.concatenate([lon, lat])),
                               np.sort_complex(np.linalg.eigvals(A)), atol=1e-10)
    return lon, lat


def test_winged_cone_is_pitch_unstable_at_the_reference_point():
    # section 5.2: mz_alpha > 0 (pitch-unstable) and Cn_beta < 0 (directionally unstable)
    model = reference_model()
    linear = model.linearize()
    lon, lat = modes(linear.A)
    assert linear.A[2, 3] > 0  # d(omega_z dot)/d(alpha) = q S L mz_alpha / Jzz
    assert np.max(lon.real) > 0.3 and np.all(np.abs(lon.imag) < 1e-12)  # a real pitch divergence
    assert linear.A[1, 4] > 0  # d(omega_y dot)/d(beta) = q S L my_beta / Jyy, my_beta = -Cn_beta
    assert np.max(lat.real) > 0.5  # the directional divergence


def test_at_the_default_cruise_the_pitch_mode_is_stable_and_the_lateral_one_is_not(linear):
    # USSA76 air is thinner than the exponential model's: the trim alpha is 3.06 deg, where the
    # winged-cone's mz(alpha) has turned over (mz_alpha < 0); the directional divergence stays
    lon, lat = modes(linear.A)
    assert linear.A[2, 3] < 0
    assert np.max(lon.real) < 0 and np.all(np.abs(lon.imag) > 0.3)  # a damped pitch oscillation
    assert linear.A[1, 4] > 0 and np.max(lat.real) > 0.5


def test_with_vehicle_equals_a_fresh_build(model, rng):
    from dataclasses import replace

    heavier = replace(model.vehicle, mass=model.vehicle.mass * 1.02)
    fast = model.with_vehicle(heavier)
    fresh = HSVModel.build(heavier, model.aero)
    x, u = rng.normal(scale=0.02, size=6), rng.normal(scale=0.02, size=4)
    np.testing.assert_allclose(fast.dynamics(0, x, u), fresh.dynamics(0, x, u), rtol=1e-13)
