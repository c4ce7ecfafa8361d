"""hsv_design trim, design schedule and the hsv-trim command line.

Verifies: the note's trim values (flat and spherical Earth) and residuals; how mass and inertia
move the trim; the nominal trajectory of the design schedule against an independent
re-implementation of the translational equations with ambiance; that the schedule depends on
the nominal vehicle only (the 'disturbed' a4 values, while a heavier plant trims at its own
pitch) and is always integrated to the last feature time; interpolation and the b0 sources
(B0Config as data); the CLI's output and its one-line errors with exit code 2.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from ambiance import Atmosphere
from scipy.integrate import solve_ivp

from hsv_design import cli
from hsv_design.linearize import fin_effectiveness_radps2, linear_coefficients
from hsv_design.schedule import DesignConfig, DesignSchedule
from hsv_design.trim import TRIM_RESIDUAL_TOLERANCE, moment_trim_fin_rad, trim
from hsv_msgs_py.b0 import B0Config, compile_b0
from hsv_msgs_py.config import ConfigError, flatten, from_flat
from hsv_msgs_py.kernels import b0_radps2
from hsv_plant.atmosphere import AtmosphereRangeError
from hsv_plant.dynamics import PlantConfig, compile_plant, state_derivative
from hsv_plant.vehicle import FT_M, WingedCone, aero_coefficients
from hsv_reference.profiles import reentry_profile, waypoint_profile
from hsv_testing.printed import DISTURBED_A4, assert_all_printed, assert_printed

VEHICLE = WingedCone()
# q̄ from ambiance sits 5e-6 below the note's exactly chained US76 (112 160.4 vs 112 161 Pa).
NOTE_QBAR_REL_TOL = 1e-5
# Wang & Stengel's μ = 1.39e16 ft^3/s^2 (3.936e14 m^3/s^2): reproduces the note's "≈ 2.12 deg".
MU_WANG_STENGEL_M3PS2 = 1.39e16 * FT_M ** 3
# Nominal trajectory (compiled RK4 at 0.01 s on the atmosphere table) vs the independent
# integration (DOP853 at rtol 1e-10 on a 1 m grid of ambiance): measured 6.4e-11 in h, 3e-12 in
# V and 1.1e-11 rad in θ.
NOMINAL_TRAJECTORY_REL_TOL = 1e-8
NOMINAL_FLIGHT_PATH_ABS_TOL = 1e-9
# Trim α ∝ m (lift linear in α): the scaling is exact up to the trim residual.
TRIM_SCALE_REL_TOL = 1e-9
# Inertia does not enter θ̇ = 0 nor C_M = 0: the same trim up to rounding.
SAME_TRIM_REL_TOL = 1e-12
# Interpolation computed two ways (a few operations): rounding only.
INTERP_REL_TOL = 1e-14
DISTURBED_PLANT_PITCH_DEG = '3.961'          # the plant's own trim, mass 1.2, inertia 0.8
# C_M at the fin that zeroes it: rounding of its O(1e-3) terms.
MOMENT_TRIM_TOL = 1e-17
# The independent nominal trajectory uses the schedule's own solver settings.
INDEPENDENT_RTOL = 1e-10
INDEPENDENT_ATOL = (1e-7, 1e-12, 1e-6)
# a1..a6 interpolated at a midpoint vs the mean of the rows: a5 (~1e-5) carries cancellation.
COEFF_INTERP_REL_TOL = 1e-12
# Live b0 = (S c̄ c_e / J_z) · q̄ vs a4 = q̄ S c̄ c_e / J_z: the same product in another order.
LIVE_B0_REL_TOL = 1e-12


# -- trim ----------------------------------------------------------------------------------

def test_flat_earth_trim_matches_the_note():
    tp = trim(33_528.0, 4590.0, 0.0)
    print(f'\ntrim (flat): alpha {tp.alpha_deg:.6f} deg, fin {tp.fin_deg:.6f} deg, '
          f'qbar {tp.dynamic_pressure_pa:.2f} Pa, Mach {tp.mach:.4f}, residuals '
          f'{tp.theta_dot_residual_radps:.2e} rad/s, {tp.omega_dot_residual_radps2:.2e} rad/s^2')
    assert_printed(tp.alpha_deg, '3.301')
    assert_printed(tp.fin_deg, '-0.621')
    assert tp.dynamic_pressure_pa == pytest.approx(112_161.0, rel=NOTE_QBAR_REL_TOL)
    assert_printed(tp.mach, '15.0')
    assert abs(tp.theta_dot_residual_radps) < TRIM_RESIDUAL_TOLERANCE
    assert abs(tp.omega_dot_residual_radps2) < TRIM_RESIDUAL_TOLERANCE
    assert tp.pitch_rad == tp.alpha_rad                  # θ = 0
    assert tp.speed_dot_mps2 < 0.0                       # unpowered glide decelerates
    assert (tp.earth, tp.mass_scale, tp.inertia_scale) == ('flat', 1.0, 1.0)


def test_spherical_trim_and_the_origin_of_the_notes_value():
    tp = trim(33_528.0, 4590.0, 0.0, earth='spherical')
    r = VEHICLE.earth_radius_m + 33_528.0
    weight_net = VEHICLE.mass_kg * (VEHICLE.mu_m3ps2 / r ** 2 - 4590.0 ** 2 / r)
    analytic = weight_net / (tp.dynamic_pressure_pa * VEHICLE.area_m2 * 0.6203)   # C_L = 0.6203 α
    assert tp.alpha_rad == pytest.approx(analytic, rel=TRIM_SCALE_REL_TOL)
    assert_printed(tp.alpha_deg, '2.163')                 # with the note's μ = 3.986004e14
    legacy = trim(33_528.0, 4590.0, 0.0, vehicle=WingedCone(mu_m3ps2=MU_WANG_STENGEL_M3PS2),
                  earth='spherical')
    assert_printed(legacy.alpha_deg, '2.12')              # the note's "α ≈ 2.12 deg"
    assert abs(tp.theta_dot_residual_radps) < TRIM_RESIDUAL_TOLERANCE
    assert abs(tp.omega_dot_residual_radps2) < TRIM_RESIDUAL_TOLERANCE


def test_trim_residuals_are_zero_in_the_plant_equations():
    tp = trim(36_000.0, 4400.0, math.radians(-1.0))
    params = compile_plant(PlantConfig(fin_limit_deg=90.0))
    d = state_derivative(0.0, (tp.speed_mps, tp.flight_path_rad, 0.0, tp.pitch_rad,
                               tp.altitude_m), tp.fin_rad, params)
    assert abs(d[1]) < TRIM_RESIDUAL_TOLERANCE and abs(d[2]) < TRIM_RESIDUAL_TOLERANCE
    assert d[1] == tp.theta_dot_residual_radps and d[2] == tp.omega_dot_residual_radps2
    assert d[0] == tp.speed_dot_mps2


def test_mass_moves_alpha_and_inertia_does_not():
    base = trim(33_528.0, 4590.0, 0.0)
    heavy = trim(33_528.0, 4590.0, 0.0, mass_scale=1.2)
    stiff = trim(33_528.0, 4590.0, 0.0, inertia_scale=1.2)
    assert heavy.alpha_rad == pytest.approx(1.2 * base.alpha_rad, rel=TRIM_SCALE_REL_TOL)
    assert heavy.fin_rad == pytest.approx(moment_trim_fin_rad(heavy.alpha_rad, 0.0, 4590.0),
                                          rel=TRIM_SCALE_REL_TOL)
    assert stiff.alpha_rad == pytest.approx(base.alpha_rad, rel=SAME_TRIM_REL_TOL)
    assert stiff.fin_rad == pytest.approx(base.fin_rad, rel=SAME_TRIM_REL_TOL)


def test_moment_trim_fin_zeroes_the_moment():
    for alpha, omega in ((0.03, 0.0), (0.08, 0.02), (-0.02, -0.01)):
        fin = moment_trim_fin_rad(alpha, omega, 4500.0)
        assert abs(aero_coefficients(alpha, fin, omega, 4500.0, VEHICLE)[2]) < MOMENT_TRIM_TOL


@pytest.mark.parametrize('args, error, needle', [
    ((33_528.0, math.nan, 0.0), ValueError, 'speed_mps'),
    ((33_528.0, -5.0, 0.0), ValueError, '-5.0'),
    ((33_528.0, 4590.0, math.inf), ValueError, 'flight_path_rad'),
    ((200_000.0, 4590.0, 0.0), AtmosphereRangeError, '200000'),
    ((80_000.0, 4590.0, 0.0), ValueError, 'no trim at altitude 80000'),
])
def test_trim_rejects_bad_inputs_in_one_line(args, error, needle):
    with pytest.raises(error) as info:
        trim(*args)
    assert '\n' not in str(info.value) and needle in str(info.value)


def test_trim_rejects_bad_model_options():
    with pytest.raises(ConfigError, match="earth = 'round'"):
        trim(33_528.0, 4590.0, 0.0, earth='round')
    with pytest.raises(ConfigError, match='mass_scale = -1'):
        trim(33_528.0, 4590.0, 0.0, mass_scale=-1)


# -- design schedule -----------------------------------------------------------------------

def reentry_reference(phi0: float, transition_s: float = 10.0):
    """The note's reference, written out here independently of cli.py and hsv_reference."""
    def s_curve(t, t0):
        x = min(1.0, max(0.0, (t - t0) / transition_s))
        return 0.5 - 0.5 * math.cos(math.pi * x)

    def phi(t):
        out = phi0 + math.radians(3 * s_curve(t, 20) - 5 * s_curve(t, 60) + 2 * s_curve(t, 100))
        return out + (math.radians(1.5) * math.sin(2 * math.pi * (t - 120) / 15) if t >= 120
                      else 0.0)
    return phi


def product_reentry(phi0: float, transition_s: float = 10.0):
    """The product's compiled reentry reference (the independent one above checks it)."""
    return reentry_profile(phi0, transition_s).params


def constant(phi: float):
    """A constant pitch reference φ_r(t) = phi (one waypoint)."""
    return waypoint_profile([(0.0, phi)]).params


@pytest.fixture(scope='module')
def schedule():
    tp = DesignSchedule.nominal_trim(DesignConfig())
    return DesignSchedule(DesignConfig(), product_reentry(tp.pitch_rad))


def test_design_config_validation():
    cfg = DesignConfig()
    assert cfg.feature_times_s == (0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0)
    assert (cfg.b0_source, cfg.altitude_m, cfg.speed_mps, cfg.flight_path_deg) == (
        'schedule', 33528.0, 4590.0, 0.0)
    with pytest.raises(ConfigError, match='b0_source'):
        DesignConfig(b0_source='magic')
    with pytest.raises(ConfigError, match='strictly increasing'):
        DesignConfig(feature_times_s=(0.0, 50.0, 40.0))
    with pytest.raises(ConfigError, match=r'feature_times_s\[0\]'):
        DesignConfig(feature_times_s=(-1.0, 5.0))
    with pytest.raises(ConfigError, match='at least one'):
        DesignConfig(feature_times_s=())
    with pytest.raises(ConfigError, match='altitude_m'):
        DesignConfig(altitude_m=200_000.0)
    with pytest.raises(ConfigError, match='speed_mps'):
        DesignConfig(speed_mps=0.0)


def test_nominal_trim_is_the_nominal_vehicles_trim_at_the_design_condition():
    design = DesignConfig(altitude_m=34_000.0, speed_mps=4500.0, flight_path_deg=-0.5)
    assert DesignSchedule.nominal_trim(design) == trim(34_000.0, 4500.0, math.radians(-0.5))
    assert DesignSchedule.nominal_trim(design, 'spherical') == trim(
        34_000.0, 4500.0, math.radians(-0.5), earth='spherical')


def test_schedule_starts_at_the_trim_point(schedule):
    tp = trim(33_528.0, 4590.0, 0.0)
    row = schedule.table()[0]
    assert row.t_s == 0.0
    assert row.alpha_rad == pytest.approx(tp.alpha_rad, rel=SAME_TRIM_REL_TOL)
    assert row.fin_trim_rad == pytest.approx(tp.fin_rad, rel=TRIM_SCALE_REL_TOL)
    assert row.coefficients == linear_coefficients(33_528.0, 4590.0, 0.0, row.alpha_rad)
    assert_printed(schedule.a4_radps2[0], '2.8166')
    assert schedule.a4_radps2 == tuple(r.coefficients.a4 for r in schedule.table())


def test_schedule_starts_at_its_design_condition():
    design = DesignConfig(altitude_m=34_000.0, speed_mps=4500.0, flight_path_deg=0.5,
                          feature_times_s=(0.0, 10.0))
    tp = DesignSchedule.nominal_trim(design)
    first = DesignSchedule(design, constant(tp.pitch_rad)).table()[0]
    assert (first.altitude_m, first.speed_mps) == (34_000.0, 4500.0)
    assert first.flight_path_rad == math.radians(0.5)
    assert first.alpha_rad == pytest.approx(tp.alpha_rad, rel=SAME_TRIM_REL_TOL)


def test_a_single_feature_time_at_zero_is_the_design_point():
    tp = DesignSchedule.nominal_trim(DesignConfig())
    single = DesignSchedule(DesignConfig(feature_times_s=(0.0,)), constant(tp.pitch_rad))
    (row,) = single.table()
    assert (row.t_s, row.altitude_m, row.speed_mps) == (0.0, 33_528.0, 4590.0)
    assert_printed(single.a4_radps2[0], '2.8166')


def test_nominal_trajectory_matches_an_independent_integration(schedule):
    """V, θ, h of eq. (1) flown with φ = φ_r, written out here with ambiance (no table)."""
    phi_r = reentry_reference(trim(33_528.0, 4590.0, 0.0).pitch_rad)
    m, s, g = VEHICLE.mass_kg, VEHICLE.area_m2, VEHICLE.g_mps2
    grid = np.arange(28_000.0, 42_000.0, 1.0)        # ambiance on a 1 m grid, linear in ln ρ
    ln_rho = np.log(Atmosphere(grid).density)       # (interpolation error ~3e-9 relative)

    def rhs(t, y):
        v, th, h = y
        a = phi_r(t) - th
        qs = 0.5 * math.exp(float(np.interp(h, grid, ln_rho))) * v * v * s
        cd = 0.6450 * a * a + 0.0043378 * a + 0.003772
        return (-qs * cd / m - g * math.sin(th), (qs * 0.6203 * a / m - g * math.cos(th)) / v,
                v * math.sin(th))

    times = list(schedule.feature_times_s)
    sol = solve_ivp(rhs, (0, times[-1]), (4590.0, 0.0, 33_528.0), method='DOP853', t_eval=times,
                    rtol=INDEPENDENT_RTOL, atol=INDEPENDENT_ATOL, max_step=0.5)
    for i, row in enumerate(schedule.table()):
        assert row.speed_mps == pytest.approx(sol.y[0, i], rel=NOMINAL_TRAJECTORY_REL_TOL)
        assert row.altitude_m == pytest.approx(sol.y[2, i], rel=NOMINAL_TRAJECTORY_REL_TOL)
        assert row.flight_path_rad == pytest.approx(sol.y[1, i], abs=NOMINAL_FLIGHT_PATH_ABS_TOL)


def test_schedule_table_is_printed(schedule):
    print('\n   t[s]      h[m]   V[m/s]    Mach  qbar[Pa]  alpha[deg] fin[deg]      a1'
          '        a2        a4        a5        a6')
    for r in schedule.table():
        c = r.coefficients
        print(f'{r.t_s:7.1f} {r.altitude_m:9.1f} {r.speed_mps:8.2f} {r.mach:7.3f} '
              f'{r.dynamic_pressure_pa:9.1f} {math.degrees(r.alpha_rad):9.4f} '
              f'{math.degrees(r.fin_trim_rad):9.4f} {c.a1:9.5f} {c.a2:9.5f} {c.a4:9.5f} '
              f'{c.a5:9.2e} {c.a6:9.6f}')
    rows = schedule.table()
    assert [r.t_s for r in rows] == list(DesignConfig().feature_times_s)
    for r in rows:                                   # the reference keeps the fit box
        assert -3.0 <= math.degrees(r.alpha_rad) <= 8.0
        assert 12.0 <= r.mach <= 17.0 and 28_000.0 <= r.altitude_m <= 42_000.0


def test_a4_and_coefficients_interpolate_linearly_in_time(schedule):
    rows = schedule.table()
    a4 = [r.coefficients.a4 for r in rows]
    at = lambda t: schedule.coefficients_at(t).a4          # noqa: E731
    assert at(40.0) == pytest.approx(0.5 * (a4[1] + a4[2]), rel=INTERP_REL_TOL)
    assert at(35.0 + 0.25 * 10.0) == pytest.approx(0.75 * a4[1] + 0.25 * a4[2],
                                                   rel=INTERP_REL_TOL)
    assert at(-5.0) == a4[0] and at(500.0) == a4[-1]
    mid = schedule.coefficients_at(87.5)
    for name in ('a1', 'a2', 'a4', 'a5', 'a6'):
        expected = 0.5 * (getattr(rows[4].coefficients, name)
                          + getattr(rows[5].coefficients, name))
        assert getattr(mid, name) == pytest.approx(expected, rel=COEFF_INTERP_REL_TOL)
    assert schedule.coefficients_at(55.0) == rows[3].coefficients


def test_b0_follows_its_source(schedule):
    row = schedule.table()[2]
    live_value = fin_effectiveness_radps2(row.dynamic_pressure_pa)
    table = compile_b0(schedule.b0_config())
    for q in (1.0e3, row.dynamic_pressure_pa):                              # ignores q̄
        assert b0_radps2(table, 40.0, q) == schedule.coefficients_at(40.0).a4
    live = DesignSchedule(DesignConfig(b0_source='live'),
                          product_reentry(trim(33_528.0, 4590.0, 0.0).pitch_rad))
    assert live.b0_config().source == 'live'
    live_table = compile_b0(live.b0_config())
    for t in (0.0, 123.0):                                                   # ignores t
        assert b0_radps2(live_table, t, row.dynamic_pressure_pa) == pytest.approx(
            live_value, rel=INTERP_REL_TOL)
    # The coefficients do not depend on the b0 source.
    assert live.table() == schedule.table()


def test_b0_config_reproduces_the_design_schedule(schedule):
    params = schedule.b0_config()
    assert isinstance(params, B0Config)
    assert params.source == 'schedule' and params.feature_times_s == schedule.feature_times_s
    assert params.a4_radps2 == schedule.a4_radps2
    assert params.live_gain_per_pa == fin_effectiveness_radps2(1.0)
    table = compile_b0(params)
    for t in (-3.0, 0.0, 12.5, 35.0, 61.0, 99.9, 150.0, 170.0):
        assert b0_radps2(table, t, 5e4) == schedule.coefficients_at(t).a4
    flat = flatten(params)                               # what a node declares as parameters
    assert from_flat(B0Config, flat) == params
    live = compile_b0(dataclasses.replace(params, source='live'))
    q0 = schedule.table()[0].dynamic_pressure_pa
    assert b0_radps2(live, 0.0, q0) == pytest.approx(schedule.a4_radps2[0], rel=LIVE_B0_REL_TOL)
    gain = params.live_gain_per_pa
    with pytest.raises(ConfigError, match='equal'):
        B0Config(feature_times_s=(0.0, 10.0), a4_radps2=(2.8,), live_gain_per_pa=gain)
    with pytest.raises(ConfigError, match=r'a4_radps2\[0\]'):
        B0Config(a4_radps2=(0.0,), live_gain_per_pa=gain)


def test_schedule_depends_on_the_nominal_vehicle_only():
    """The 'disturbed' design (reentry, T_r = 1 s): the nominal vehicle's schedule, whatever the
    plant's mass and inertia; the heavier plant itself starts at its own trim pitch."""
    design = DesignConfig()
    nominal = DesignSchedule.nominal_trim(design)
    a4 = DesignSchedule(design, product_reentry(nominal.pitch_rad, 1.0)).a4_radps2
    print('\ndisturbed design a4: ' + ', '.join(f'{v:.6f}' for v in a4))
    assert_all_printed(a4, DISTURBED_A4)
    assert_printed(a4[5], '2.0912')                   # the 100 s value: 2.09124 here
    plant = trim(33_528.0, 4590.0, 0.0, mass_scale=1.2, inertia_scale=0.8)
    assert_printed(plant.pitch_deg, DISTURBED_PLANT_PITCH_DEG)
    assert plant.pitch_rad != nominal.pitch_rad


def test_schedule_is_integrated_to_the_last_feature_time():
    """No run duration enters the schedule: it always reaches its last feature time, and an
    integration failure there says so in one line."""
    tp = DesignSchedule.nominal_trim(DesignConfig())
    sched = DesignSchedule(DesignConfig(), product_reentry(tp.pitch_rad))
    assert sched.feature_times_s == DesignConfig().feature_times_s
    assert sched.table()[-1].t_s == 150.0
    with pytest.raises(ValueError) as info:
        DesignSchedule(DesignConfig(feature_times_s=(0.0, 100.0)), constant(-0.5))
    text = str(info.value)
    assert '\n' not in text and 'design schedule' in text and '100 s' in text
    assert 'US Standard Atmosphere' in text


# -- command line --------------------------------------------------------------------------

def test_cli_prints_the_trim_point(capsys):
    assert cli.main(['--altitude-m', '33528', '--speed-mps', '4590']) == 0
    out = capsys.readouterr().out
    assert 'alpha                 3.3010 deg' in out
    assert 'fin                   -0.6210 deg' in out
    assert 'a4 = Mz_delta/Jz      2.81658' in out
    assert 'residual theta_dot' in out


def test_cli_schedule_prints_every_feature_point(capsys, schedule):
    assert cli.main(['--schedule']) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.lstrip().startswith('t[s]'))
    rows = [line.split() for line in lines[start + 1:] if line.strip()]
    assert [float(r[0]) for r in rows] == list(DesignConfig().feature_times_s)
    for row, a4 in zip(rows, schedule.a4_radps2):            # the same schedule, printed
        assert_printed(a4, row[9])
    assert rows[0][9] == '2.81658'


def test_cli_schedule_is_the_scenario_schedule(capsys):
    """With --transition-s 1 the CLI prints the 'disturbed' design's a4 (same computation)."""
    assert cli.main(['--schedule', '--transition-s', '1']) == 0
    lines = capsys.readouterr().out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.lstrip().startswith('t[s]'))
    a4 = [float(line.split()[9]) for line in lines[start + 1:] if line.strip()]
    assert_all_printed(a4, DISTURBED_A4)


@pytest.mark.parametrize('argv, needle', [
    (['--altitude-m', '200000'], '200000'),
    (['--speed-mps', 'abc'], 'abc'),
    (['--speed-mps', '-5'], '-5'),
    (['--earth', 'round'], 'round'),
    (['--flight-path-deg', 'nan'], 'nan'),
    (['--schedule', '--transition-s', '0'], 'transition'),
    (['--bogus'], '--bogus'),
])
def test_cli_bad_input_gives_one_line_and_exit_2(argv, needle, capsys):
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert len(captured.err.splitlines()) == 1, captured.err
    assert captured.err.startswith('hsv-trim: error:') and needle in captured.err


def test_cli_warns_outside_the_fit_box_and_errors_on_one_line(capsys):
    assert cli.main(['--altitude-m', '33528', '--speed-mps', '9000']) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hsv-trim: warning: Mach 29.447 outside [12, 17]: outside the winged-cone "
                   "fits' validity box"]
    assert cli.main(['--altitude-m', '80000', '--speed-mps', '4590']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('hsv-trim: error: trim: no trim at altitude 80000')
