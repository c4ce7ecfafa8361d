"""hsv_plant model pieces: aerodynamic fits, atmosphere, equations of motion.

Verifies: the vehicle constants and the fits against the note's coefficient spot values; the
analytic partials against finite differences; the fit-validity box; the US76 table (rebuilt
from ambiance it is the shipped file: the grid bit for bit, the cells up to the rounding of
numpy's exp and log, and that comparison sees a changed grid or cell; it matches ambiance at
random altitudes and the note's check values; a tampered file is refused); that mass, inertia,
disturbance, the fin limit, the actuator lag and the spherical option enter the right equations
of eq. (1); one-line errors for bad inputs; no rclpy in the math. (The linearisation a1..a7 is
design work: hsv_design's tests.)
"""
from __future__ import annotations

import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
from ambiance import Atmosphere

from hsv_msgs_py.config import ConfigError, from_mapping
from hsv_plant import atmosphere_kernels as AK
from hsv_plant import kernels as K
from hsv_plant.atmosphere import (
    ALTITUDE_RANGE_M,
    REBUILD_LN_RHO_TOL,
    REBUILD_SOUND_REL_TOL,
    AtmosphereRangeError,
    atmosphere_table,
    build_table,
    density_and_speed_of_sound,
    density_kgpm3,
    speed_of_sound_mps,
    table_change,
)
from hsv_plant.dynamics import PlantConfig, compile_plant, state_derivative, status_message
from hsv_plant.vehicle import (
    FT_M,
    SLUG_KG,
    WingedCone,
    aero_coefficients,
    aero_partials,
    validity_violations,
)
from hsv_testing.printed import assert_printed

VEHICLE = WingedCone()
# ambiance chains the ICAO table's rounded layer-base pressures; the note's check values come
# from an exactly chained US76 (1.064747e-2 at 33 528 m). The two differ by 5e-6 to 8e-6.
NOTE_DENSITY_REL_TOL = 1e-5
# Table vs ambiance at random altitudes (atmosphere module docstring): measured 1.6e-10 (ρ)
# and 1.5e-11 (a), set by ambiance's own finite-difference slopes, not by the grid.
TABLE_DENSITY_REL_TOL = 2e-10
TABLE_SOUND_REL_TOL = 2e-11
# Neighbouring cells of one layer join with C¹ continuity: over 1 mm ρ changes by ~1.5e-7.
CELL_JOIN_REL_TOL = 1e-6
FD_REL_TOL = 1e-6                 # central differences, truncation ~h^2, roundoff ~eps/h
FD_ABS_TOL = 1e-10
# Eq. (1) recomputed by hand: the same few operations in another order, rounding only.
HAND_REL_TOL = 1e-13
# A scale factor moved through one multiplication and one division: rounding only.
SCALE_REL_TOL = 1e-12
# Sums and differences of O(1) and O(1e-3) terms computed two ways (rounding of the larger).
GRAVITY_REL_TOL = 1e-9


# -- vehicle -------------------------------------------------------------------------------

def test_constants_are_the_converted_english_units():
    assert_printed(VEHICLE.mass_kg, '136817.84')
    assert_printed(VEHICLE.inertia_kgm2, '9490725.6')
    assert_printed(VEHICLE.area_m2, '334.72965')
    assert_printed(VEHICLE.chord_m, '24.384')
    assert_printed(VEHICLE.earth_radius_m, '6371387')
    assert VEHICLE.mass_kg == 9375 * SLUG_KG
    assert VEHICLE.inertia_kgm2 == 7.0e6 * SLUG_KG * FT_M ** 2
    assert VEHICLE.area_m2 == 3603 * FT_M ** 2 and VEHICLE.chord_m == 80 * FT_M


@pytest.mark.parametrize('alpha, fin, omega, cl, cd, cm', [
    (0.0315, -0.0070, 0.0, '1.953945e-2', '4.548642e-3', '-1.6715e-7'),
    (0.05, 0.0, 0.02, '3.101500e-2', '5.601390e-3', '2.764150e-4'),
])
def test_coefficients_match_the_note_spot_values(alpha, fin, omega, cl, cd, cm):
    c_lift, c_drag, c_moment = aero_coefficients(alpha, fin, omega, 4590.288, VEHICLE)
    assert_printed(c_lift, cl)
    assert_printed(c_drag, cd)
    assert_printed(c_moment, cm)


def test_python_face_is_the_kernel():
    assert aero_coefficients(0.05, 0.01, 0.02, 4590.0, VEHICLE) == K.aero_coefficients(
        0.05, 0.01, 0.02, 4590.0, VEHICLE.chord_m, VEHICLE.fin_moment_slope_per_rad)
    assert aero_partials(0.05, 0.02, 4590.0, VEHICLE) == K.aero_partials(
        0.05, 0.02, 4590.0, VEHICLE.chord_m, VEHICLE.fin_moment_slope_per_rad)


def test_positive_fin_gives_nose_up_moment():
    base = aero_coefficients(0.05, 0.0, 0.0, 4590.0, VEHICLE)[2]
    assert aero_coefficients(0.05, 0.01, 0.0, 4590.0, VEHICLE)[2] > base


@pytest.mark.parametrize('alpha, omega', [(0.0, 0.0), (0.06, 0.03), (-0.04, -0.05)])
def test_aero_partials_match_finite_differences(alpha, omega):
    speed, fin = 4500.0, -0.01
    dcl, dcm_a, dcm_w, dcm_d = aero_partials(alpha, omega, speed, VEHICLE)

    def fd(i, k, h):
        args = [alpha, fin, omega]
        lo, hi = list(args), list(args)
        lo[k] -= h
        hi[k] += h
        return (aero_coefficients(*hi, speed, VEHICLE)[i]
                - aero_coefficients(*lo, speed, VEHICLE)[i]) / (2 * h)

    assert dcl == pytest.approx(fd(0, 0, 1e-6), rel=FD_REL_TOL)
    assert dcm_a == pytest.approx(fd(2, 0, 1e-6), rel=FD_REL_TOL, abs=FD_ABS_TOL)
    assert dcm_w == pytest.approx(fd(2, 2, 1e-4), rel=FD_REL_TOL, abs=FD_ABS_TOL)
    assert dcm_d == pytest.approx(fd(2, 1, 1e-6), rel=FD_REL_TOL)


def test_validity_box_names_the_bound():
    assert validity_violations(math.radians(3), 15.0, 33_528.0) == ()
    (text,) = validity_violations(math.radians(9), 15.0, 33_528.0)
    assert text.startswith('alpha 9.000 deg')
    (text,) = validity_violations(math.radians(3), 11.8, 33_528.0)
    assert text == 'Mach 11.800 outside [12, 17]'
    (text,) = validity_violations(math.radians(3), 15.0, 43_000.0)
    assert text == 'altitude 43000.0 m outside [28000, 42000] m'
    assert len(validity_violations(math.radians(-4), 11.0, 43_000.0)) == 3
    assert len(validity_violations(math.nan, math.nan, math.nan)) == 3   # NaN is outside


def test_vehicle_rejects_non_positive_constant():
    with pytest.raises(ValueError, match='mass_kg'):
        WingedCone(mass_kg=-1.0)


# -- atmosphere ----------------------------------------------------------------------------

def test_rebuilt_table_is_the_shipped_one():
    """The grid bit for bit, the cells within the rounding of numpy's exp and log on this CPU
    (hsv_plant.atmosphere, REBUILD_LN_RHO_TOL; test/test_other_cpus.py rebuilds it with numpy's
    SIMD paths switched off)."""
    shipped = atmosphere_table()
    change = table_change(build_table(), shipped)
    print(f'\nrebuilt table vs shipped: grid {change.grid_field or "identical"}, largest change '
          f'in a cell: ln rho {change.ln_rho:.1e}, a {change.sound_rel:.1e} (relative)')
    assert change.within_rounding(), change
    assert (AK.ATM_H_LO_M, AK.ATM_H_HI_M) == (shipped.h_lo_m, shipped.h_hi_m) == ALTITUDE_RANGE_M
    assert np.array_equal(AK._ATM_COEF, shipped.coef)          # what the kernels froze: a copy


def _with(table, **fields):
    return table._replace(**{k: np.array(v) for k, v in fields.items()})


def test_table_comparison_sees_a_changed_grid_or_cell():
    shipped = atmosphere_table()
    ulp_later = shipped.starts_m.copy()
    ulp_later[3] = np.nextafter(ulp_later[3], np.inf)
    assert table_change(_with(shipped, starts_m=ulp_later), shipped).grid_field == 'starts_m'
    assert table_change(_with(shipped, offsets=shipped.offsets.astype(np.float64)),
                        shipped).grid_field == 'offsets'
    assert table_change(shipped._replace(h_hi_m=shipped.h_hi_m + 1.0),
                        shipped).grid_field == 'h_hi_m'
    # A few ulps in every coefficient are rounding ...
    rounded = shipped.coef * (1.0 + 8e-16 * np.random.default_rng(5).choice([-1, 1],
                                                                             shipped.coef.shape))
    assert table_change(_with(shipped, coef=rounded), shipped).within_rounding()
    # ... five times the bound in one cell of ln ρ or of a is not ...
    for row, step, tol in ((1, 5 * REBUILD_LN_RHO_TOL, REBUILD_LN_RHO_TOL),
                           (7, 5 * REBUILD_SOUND_REL_TOL * 300.0, REBUILD_SOUND_REL_TOL)):
        coef = shipped.coef.copy()
        coef[row, 900] += step
        change = table_change(_with(shipped, coef=coef), shipped)
        assert change.grid_field is None and not change.within_rounding()
        assert max(change.ln_rho, change.sound_rel) > tol
    # ... nor is a NaN.
    coef = shipped.coef.copy()
    coef[0, 5] = math.nan
    assert not table_change(_with(shipped, coef=coef), shipped).within_rounding()


def test_a_modified_table_file_is_refused(tmp_path):
    copy = tmp_path / 'us76_table.npz'
    shutil.copyfile(AK.ATMOSPHERE_TABLE_FILE, copy)
    assert AK.load_atmosphere_table(copy).coef.shape == atmosphere_table().coef.shape
    with open(copy, 'ab') as handle:
        handle.write(b'\0')
    with pytest.raises(RuntimeError, match='SHA-256') as info:
        AK.load_atmosphere_table(copy)
    assert '\n' not in str(info.value)


def test_atmosphere_matches_the_note_check_values():
    assert density_kgpm3(33_528.0) == pytest.approx(1.06475e-2, rel=NOTE_DENSITY_REL_TOL)
    assert_printed(speed_of_sound_mps(33_528.0), '305.630')
    assert density_kgpm3(40_000.0) == pytest.approx(3.99568e-3, rel=NOTE_DENSITY_REL_TOL)


def test_atmosphere_table_matches_ambiance_at_random_altitudes():
    rng = np.random.default_rng(20_240_601)
    h = rng.uniform(*ALTITUDE_RANGE_M, 20_000)
    ref = Atmosphere(h)
    rho = np.array([density_kgpm3(x) for x in h])
    sound = np.array([speed_of_sound_mps(x) for x in h])
    err_rho = float(np.max(np.abs(rho / ref.density - 1)))
    err_a = float(np.max(np.abs(sound / ref.speed_of_sound - 1)))
    print(f'\natmosphere table vs ambiance (20 000 random altitudes): max relative error '
          f'rho {err_rho:.2e}, a {err_a:.2e}')
    assert err_rho < TABLE_DENSITY_REL_TOL
    assert err_a < TABLE_SOUND_REL_TOL
    both = density_and_speed_of_sound(33_528.0)
    assert both == (density_kgpm3(33_528.0), speed_of_sound_mps(33_528.0))


def test_atmosphere_covers_its_whole_range_and_is_continuous_inside_layers():
    lo, hi = ALTITUDE_RANGE_M
    assert density_kgpm3(lo) > density_kgpm3(0.0) > density_kgpm3(hi) > 0
    # No jump between neighbouring cells: ρ changes by < 1e-6 relative over 1 mm.
    for h in np.linspace(28_000, 42_000, 57):
        assert density_kgpm3(h + 1e-3) / density_kgpm3(h) == pytest.approx(
            1.0, abs=CELL_JOIN_REL_TOL)


@pytest.mark.parametrize('h', [200_000.0, -6000.0, math.nan, math.inf])
def test_atmosphere_outside_range_raises_one_line(h):
    with pytest.raises(AtmosphereRangeError) as info:
        density_kgpm3(h)
    text = str(info.value)
    assert '\n' not in text and repr(h) in text and '81020' in text
    assert isinstance(info.value, ValueError)
    with pytest.raises(AtmosphereRangeError):
        speed_of_sound_mps(h)
    with pytest.raises(AtmosphereRangeError):
        density_and_speed_of_sound(h)


# -- equations of motion -------------------------------------------------------------------

STATE = (4590.0, math.radians(1.5), 0.02, math.radians(5.0), 33_528.0)
FIN = math.radians(-0.7)


def derivative(state=STATE, fin=FIN, t=2.0, **config):
    return state_derivative(t, state, fin, compile_plant(PlantConfig(**config)))


def test_config_defaults_and_yaml_mapping():
    cfg = from_mapping(PlantConfig, {'mass_scale': 1.2, 'earth': 'spherical', 'substeps': 4})
    assert (cfg.mass_scale, cfg.earth, cfg.substeps, cfg.fin_limit_deg) == (1.2, 'spherical', 4,
                                                                           30.0)
    assert cfg.fin_limit_rad == math.radians(30)
    with pytest.raises(ConfigError, match='unknown key'):
        from_mapping(PlantConfig, {'mass': 1.2})


def test_compile_plant_resolves_the_configuration():
    p = compile_plant(PlantConfig(mass_scale=1.2, inertia_scale=0.8, earth='spherical',
                                  fin_limit_deg=20.0, substeps=3,
                                  actuator_time_constant_s=0.05,
                                  actuator_rate_limit_degps=10.0), 0.01)
    assert p.mass_kg == 1.2 * VEHICLE.mass_kg and p.inertia_kgm2 == 0.8 * VEHICLE.inertia_kgm2
    assert p.inv_mass_per_kg == 1.0 / p.mass_kg and p.half_area_m2 == 0.5 * VEHICLE.area_m2
    assert p.spherical and p.actuator == K.ACT_LAG and p.substeps == 3
    assert p.fin_limit_rad == math.radians(20.0) and p.sample_time_s == 0.01
    assert p.rate_limit_radps == math.radians(10.0) and p.tau_s == 0.05
    ideal = compile_plant(PlantConfig())
    assert ideal.actuator == K.ACT_IDEAL and ideal.rate_limit_radps == math.inf
    assert not ideal.spherical
    assert compile_plant(PlantConfig(actuator_rate_limit_degps=20.0)).actuator == K.ACT_RATE


@pytest.mark.parametrize('kwargs, name', [
    ({'mass_scale': -1.0}, 'mass_scale'), ({'inertia_scale': 11.0}, 'inertia_scale'),
    ({'earth': 'round'}, 'earth'), ({'fin_limit_deg': 0.0}, 'fin_limit_deg'),
    ({'substeps': 0}, 'substeps'), ({'substeps': 1.5}, 'substeps'),
    ({'actuator_time_constant_s': -0.1}, 'actuator_time_constant_s'),
    ({'pitch_noise_std_deg': math.nan}, 'pitch_noise_std_deg'), ({'noise_seed': -3}, 'noise_seed'),
])
def test_config_rejects_bad_values_in_one_line(kwargs, name):
    with pytest.raises(ConfigError) as info:
        PlantConfig(**kwargs)
    text = str(info.value)
    assert '\n' not in text and name in text and repr(next(iter(kwargs.values()))) in text


def test_flat_earth_equations_written_out():
    """Eq. (1) recomputed by hand from the fits and the atmosphere at one state."""
    speed, theta, omega, phi, h = STATE
    qs = 0.5 * density_kgpm3(h) * speed ** 2 * VEHICLE.area_m2
    cl, cd, cm = aero_coefficients(phi - theta, FIN, omega, speed, VEHICLE)
    m, j, g = VEHICLE.mass_kg, VEHICLE.inertia_kgm2, VEHICLE.g_mps2
    expected = (-qs * cd / m - g * math.sin(theta),
                (qs * cl - m * g * math.cos(theta)) / (m * speed),
                qs * VEHICLE.chord_m * cm / j, omega, speed * math.sin(theta))
    assert derivative() == pytest.approx(expected, rel=HAND_REL_TOL)


def test_mass_scale_enters_the_translational_equations_only():
    speed, theta = STATE[0], STATE[1]
    g = VEHICLE.g_mps2
    nominal, heavy = derivative(), derivative(mass_scale=1.2)
    # m (V̇ + g sin θ) = −X and m (V θ̇ + g cos θ) = Y do not depend on m.
    assert 1.2 * (heavy[0] + g * math.sin(theta)) == pytest.approx(
        nominal[0] + g * math.sin(theta), rel=SCALE_REL_TOL)
    assert 1.2 * (speed * heavy[1] + g * math.cos(theta)) == pytest.approx(
        speed * nominal[1] + g * math.cos(theta), rel=SCALE_REL_TOL)
    assert heavy[2] == nominal[2]
    assert heavy[3:] == nominal[3:]


def test_inertia_scale_enters_the_moment_equation_only():
    nominal, stiff = derivative(), derivative(inertia_scale=1.2)
    assert 1.2 * stiff[2] == pytest.approx(nominal[2], rel=SCALE_REL_TOL)
    assert (stiff[0], stiff[1], stiff[3], stiff[4]) == (nominal[0], nominal[1], nominal[3],
                                                        nominal[4])


def test_disturbance_moment_appears_in_omega_dot_as_mgz_over_jz():
    amplitude, freq, phase, t = 1.5e6, 0.5, 0.3, 2.0
    with_d = derivative(disturbance_amplitude_nm=amplitude, disturbance_frequency_radps=freq,
                        disturbance_phase_rad=phase, inertia_scale=0.8)
    without = derivative(inertia_scale=0.8)
    expected = amplitude * math.sin(freq * t + phase) / (0.8 * VEHICLE.inertia_kgm2)
    assert with_d[2] - without[2] == pytest.approx(expected, rel=GRAVITY_REL_TOL)
    assert with_d[:2] == without[:2] and with_d[3:] == without[3:]


def test_spherical_option_changes_gravity_terms():
    speed, theta, _, _, h = STATE
    flat, sph = derivative(), derivative(earth='spherical')
    r = VEHICLE.earth_radius_m + h
    g = VEHICLE.mu_m3ps2 / r ** 2
    assert sph[1] - flat[1] == pytest.approx(
        (VEHICLE.g_mps2 - (g - speed ** 2 / r)) * math.cos(theta) / speed, rel=GRAVITY_REL_TOL)
    assert sph[0] - flat[0] == pytest.approx((VEHICLE.g_mps2 - g) * math.sin(theta),
                                             rel=GRAVITY_REL_TOL)
    assert sph[2:] == flat[2:]


def test_fin_is_limited_inside_the_derivative():
    limit = math.radians(30.0)
    assert derivative(fin=1.0) == derivative(fin=limit)
    assert derivative(fin=-1.0) == derivative(fin=-limit)
    assert derivative(fin=1.0, fin_limit_deg=10.0) == derivative(fin=math.radians(10.0))


def test_actuator_state_follows_a_first_order_lag():
    state = STATE + (0.0,)
    d = derivative(state=state, fin=0.01, actuator_time_constant_s=0.05)
    assert d[5] == 0.01 / 0.05
    assert d[:5] == derivative(fin=0.0)                             # the output acts
    limited = derivative(state=state, fin=0.01, actuator_time_constant_s=0.05,
                         actuator_rate_limit_degps=5.0)
    assert limited[5] == math.radians(5.0)
    # the actuator output is limited too: beyond the limit it acts as the limit
    beyond = derivative(state=STATE + (1.0,), fin=0.0, actuator_time_constant_s=0.05)
    at = derivative(state=STATE + (math.radians(30.0),), fin=0.0, actuator_time_constant_s=0.05)
    assert beyond[:5] == at[:5]
    with pytest.raises(ValueError, match='6 values'):
        derivative(state=STATE, actuator_time_constant_s=0.05)


@pytest.mark.parametrize('state, fin, needle', [
    (STATE, math.nan, 'nan'),
    ((4590.0, math.inf, 0.0, 0.05, 33_528.0), FIN, 'flight_path_rad'),
    ((-10.0, 0.0, 0.0, 0.05, 33_528.0), FIN, 'speed_mps'),
    ((0.0, 0.0, 0.0, 0.05, 33_528.0), FIN, 'speed_mps'),
])
def test_derivative_rejects_non_finite_inputs_in_one_line(state, fin, needle):
    with pytest.raises(ValueError) as info:
        derivative(state=state, fin=fin)
    assert '\n' not in str(info.value) and needle in str(info.value)


def test_derivative_outside_the_atmosphere_raises_range_error():
    with pytest.raises(AtmosphereRangeError, match='200000'):
        derivative(state=(4590.0, 0.0, 0.0, 0.05, 200_000.0))


def test_status_messages_are_one_line_and_name_every_reason():
    everything = (K.STATUS_FIN_NOT_FINITE | K.STATUS_STATE_NOT_FINITE
                  | K.STATUS_SPEED_NOT_POSITIVE | K.STATUS_ALTITUDE_RANGE)
    text = status_message(everything, 'at t = 1.230 s')
    assert text.startswith('plant at t = 1.230 s: ') and '\n' not in text
    for needle in ('fin input', 'state is not finite', 'speed', '81020'):
        assert needle in text
    assert 'status 64' in status_message(64, 'x')


# -- packaging -----------------------------------------------------------------------------

def test_math_modules_do_not_import_rclpy():
    code = ('import sys, hsv_plant.kernels, hsv_plant.vehicle, hsv_plant.atmosphere, '
            'hsv_plant.dynamics, hsv_plant.simulator, hsv_plant.core; '
            'assert "rclpy" not in sys.modules, "rclpy imported"')
    subprocess.run([sys.executable, '-c', code], check=True, timeout=120)
