"""hsv_plant trim, design schedule and the hsv-trim command line.

Verifies: the note's trim values (flat and spherical Earth) and residuals; how mass and inertia
move the trim; the nominal trajectory of the design schedule against an independent
re-implementation of the translational equations with ambiance; interpolation and b0 sources;
the CLI's output and its one-line errors with exit code 2.
"""
from __future__ import annotations

import math
import sys
import time
import timeit

import numpy as np
import pytest
from ambiance import Atmosphere
from scipy.integrate import solve_ivp

from hsv_msgs_py.config import ConfigError, flatten, from_flat
from hsv_plant import cli
from hsv_plant.atmosphere import AtmosphereRangeError
from hsv_plant.dynamics import PlantConfig, PlantParameters, state_derivative
from hsv_plant.linearize import fin_effectiveness_radps2, linear_coefficients
from hsv_plant.schedule import B0Schedule, DesignConfig, DesignSchedule
from hsv_plant.simulator import InitialCondition
from hsv_plant.trim import TRIM_RESIDUAL_TOLERANCE, moment_trim_fin_rad, trim
from hsv_plant.vehicle import FT_M, WingedCone, aero_coefficients

from test_plant_model import assert_printed

VEHICLE = WingedCone()
# q̄ from ambiance sits 5e-6 below the note's exactly chained US76 (112 160.4 vs 112 161 Pa).
NOTE_QBAR_REL_TOL = 1e-5
# Wang & Stengel's μ = 1.39e16 ft^3/s^2 (3.936e14 m^3/s^2): reproduces the note's "≈ 2.12 deg".
MU_WANG_STENGEL_M3PS2 = 1.39e16 * FT_M ** 3
NOMINAL_TRAJECTORY_REL_TOL = 1e-8     # measured 6e-11 (table vs 1 m-grid ambiance, DOP853)
B0_TIME_LIMIT_US = 10.0               # ~1 us measured; generous for loaded machines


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


def test_spherical_trim_and_the_origin_of_the_notes_value():
    tp = trim(33_528.0, 4590.0, 0.0, earth='spherical')
    r = VEHICLE.earth_radius_m + 33_528.0
    weight_net = VEHICLE.mass_kg * (VEHICLE.mu_m3ps2 / r ** 2 - 4590.0 ** 2 / r)
    analytic = weight_net / (tp.dynamic_pressure_pa * VEHICLE.area_m2 * 0.6203)   # C_L = 0.6203 α
    assert tp.alpha_rad == pytest.approx(analytic, rel=1e-9)
    assert_printed(tp.alpha_deg, '2.163')                 # with the note's μ = 3.986004e14
    legacy = trim(33_528.0, 4590.0, 0.0, vehicle=WingedCone(mu_m3ps2=MU_WANG_STENGEL_M3PS2),
                  earth='spherical')
    assert_printed(legacy.alpha_deg, '2.12')              # the note's "α ≈ 2.12 deg"
    assert abs(tp.theta_dot_residual_radps) < TRIM_RESIDUAL_TOLERANCE


def test_trim_residuals_are_zero_in_the_plant_equations():
    tp = trim(36_000.0, 4400.0, math.radians(-1.0))
    params = PlantParameters.from_config(PlantConfig())
    d = state_derivative(0.0, (tp.speed_mps, tp.flight_path_rad, 0.0, tp.pitch_rad,
                               tp.altitude_m), tp.fin_rad, params)
    assert abs(d[1]) < TRIM_RESIDUAL_TOLERANCE and abs(d[2]) < TRIM_RESIDUAL_TOLERANCE
    assert d[1] == tp.theta_dot_residual_radps and d[2] == tp.omega_dot_residual_radps2


def test_mass_moves_alpha_and_inertia_does_not():
    base = trim(33_528.0, 4590.0, 0.0)
    heavy = trim(33_528.0, 4590.0, 0.0, mass_scale=1.2)
    stiff = trim(33_528.0, 4590.0, 0.0, inertia_scale=1.2)
    assert heavy.alpha_rad == pytest.approx(1.2 * base.alpha_rad, rel=1e-9)   # lift ∝ α
    assert heavy.fin_rad == pytest.approx(moment_trim_fin_rad(heavy.alpha_rad, 0.0, 4590.0),
                                          rel=1e-9)
    assert stiff.alpha_rad == pytest.approx(base.alpha_rad, rel=1e-12)
    assert stiff.fin_rad == pytest.approx(base.fin_rad, rel=1e-12)


def test_moment_trim_fin_zeroes_the_moment():
    for alpha, omega in ((0.03, 0.0), (0.08, 0.02), (-0.02, -0.01)):
        fin = moment_trim_fin_rad(alpha, omega, 4500.0)
        assert abs(aero_coefficients(alpha, fin, omega, 4500.0, VEHICLE)[2]) < 1e-17


@pytest.mark.parametrize('args, error, needle', [
    ((33_528.0, math.nan, 0.0), ValueError, 'speed_mps'),
    ((33_528.0, -5.0, 0.0), ValueError, '-5.0'),
    ((200_000.0, 4590.0, 0.0), AtmosphereRangeError, '200000'),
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


@pytest.fixture(scope='module')
def schedule():
    tp = trim(33_528.0, 4590.0, 0.0)
    return DesignSchedule(DesignConfig(), InitialCondition(), reentry_reference(tp.pitch_rad))


def test_design_config_validation():
    assert DesignConfig().feature_times_s == (0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0)
    with pytest.raises(ConfigError, match='b0_source'):
        DesignConfig(b0_source='magic')
    with pytest.raises(ConfigError, match='strictly increasing'):
        DesignConfig(feature_times_s=(0.0, 50.0, 40.0))
    with pytest.raises(ConfigError, match=r'feature_times_s\[0\]'):
        DesignConfig(feature_times_s=(-1.0, 5.0))


def test_schedule_starts_at_the_trim_point(schedule):
    tp = trim(33_528.0, 4590.0, 0.0)
    row = schedule.table()[0]
    assert row.t_s == 0.0
    assert row.alpha_rad == pytest.approx(tp.alpha_rad, rel=1e-12)
    assert row.fin_trim_rad == pytest.approx(tp.fin_rad, rel=1e-9)
    assert row.coefficients == linear_coefficients(33_528.0, 4590.0, 0.0, row.alpha_rad)
    assert_printed(schedule.a4_at(0.0), '2.8166')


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
                    rtol=1e-10, atol=(1e-7, 1e-12, 1e-6), max_step=0.5)
    for i, row in enumerate(schedule.table()):
        assert row.speed_mps == pytest.approx(sol.y[0, i], rel=NOMINAL_TRAJECTORY_REL_TOL)
        assert row.altitude_m == pytest.approx(sol.y[2, i], rel=NOMINAL_TRAJECTORY_REL_TOL)
        assert row.flight_path_rad == pytest.approx(sol.y[1, i], abs=1e-9)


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
    assert schedule.a4_at(40.0) == pytest.approx(0.5 * (a4[1] + a4[2]), rel=1e-14)
    assert schedule.a4_at(35.0 + 0.25 * 10.0) == pytest.approx(0.75 * a4[1] + 0.25 * a4[2],
                                                               rel=1e-14)
    assert schedule.a4_at(-5.0) == a4[0] and schedule.a4_at(500.0) == a4[-1]
    mid = schedule.coefficients_at(87.5)
    for name in ('a1', 'a2', 'a4', 'a5', 'a6'):
        expected = 0.5 * (getattr(rows[4].coefficients, name)
                          + getattr(rows[5].coefficients, name))
        assert getattr(mid, name) == pytest.approx(expected, rel=1e-12)
    assert schedule.coefficients_at(55.0) == rows[3].coefficients


def test_b0_follows_its_source(schedule):
    row = schedule.table()[2]
    live_value = fin_effectiveness_radps2(row.dynamic_pressure_pa)
    assert schedule.a4_live(row.speed_mps, row.altitude_m) == pytest.approx(live_value, rel=1e-9)
    assert schedule.b0(40.0, 1.0e3, 30_000.0) == schedule.a4_at(40.0)     # ignores V, h
    phi_r = reentry_reference(trim(33_528.0, 4590.0, 0.0).pitch_rad)
    live = DesignSchedule(DesignConfig(b0_source='live'), InitialCondition(), phi_r,
                          duration_s=0.0)
    assert live.b0(123.0, row.speed_mps, row.altitude_m) == pytest.approx(live_value, rel=1e-9)
    timer = timeit.Timer(lambda: schedule.b0(87.3, 4400.0, 35_000.0), timer=time.process_time)
    per_call_us = min(timer.repeat(number=20_000, repeat=3)) / 20_000 * 1e6
    print(f'\nDesignSchedule.b0 (schedule): {per_call_us:.2f} us per call')
    assert per_call_us < B0_TIME_LIMIT_US


def test_b0_schedule_parameters_reproduce_the_design_schedule(schedule):
    params = schedule.b0_schedule()
    assert params.source == 'schedule' and params.feature_times_s == schedule.feature_times_s
    for t in (-3.0, 0.0, 12.5, 35.0, 61.0, 99.9, 150.0, 170.0):
        assert params.b0(t, 4400.0, 35_000.0) == schedule.b0(t, 4400.0, 35_000.0)
    flat = flatten(params)                               # what a node declares as parameters
    assert from_flat(B0Schedule, flat) == params
    live = B0Schedule(source='live')
    assert live.b0(0.0, 4590.0, 33_528.0) == pytest.approx(schedule.a4_at(0.0), rel=1e-12)
    assert_printed(B0Schedule().b0(77.0, 0.0, 0.0), '2.816581')   # default: design-point a4
    with pytest.raises(ConfigError, match='equal'):
        B0Schedule(feature_times_s=(0.0, 10.0), a4_radps2=(2.8,))
    with pytest.raises(ConfigError, match=r'a4_radps2\[0\]'):
        B0Schedule(a4_radps2=(0.0,))


def test_feature_times_after_the_duration_are_not_used():
    phi_r = reentry_reference(trim(33_528.0, 4590.0, 0.0).pitch_rad)
    short = DesignSchedule(DesignConfig(), InitialCondition(), phi_r, duration_s=50.0)
    assert short.feature_times_s == (0.0, 35.0, 45.0)
    with pytest.raises(ValueError, match='no design feature time'):
        DesignSchedule(DesignConfig(feature_times_s=(10.0,)), InitialCondition(), phi_r,
                       duration_s=5.0)


# -- command line --------------------------------------------------------------------------

def test_cli_prints_the_trim_point(capsys):
    assert cli.main(['--altitude-m', '33528', '--speed-mps', '4590']) == 0
    out = capsys.readouterr().out
    assert 'alpha                 3.3010 deg' in out
    assert 'fin                   -0.6210 deg' in out
    assert 'a4 = Mz_delta/Jz      2.81658' in out
    assert 'residual theta_dot' in out


def test_cli_schedule_prints_every_feature_point(capsys):
    assert cli.main(['--schedule']) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.lstrip().startswith('t[s]'))
    rows = [line.split() for line in lines[start + 1:] if line.strip()]
    assert [float(r[0]) for r in rows] == list(DesignConfig().feature_times_s)
    assert float(rows[0][9]) == pytest.approx(2.81658, abs=1e-5)


def test_cli_falls_back_when_hsv_reference_is_missing(capsys, monkeypatch):
    assert cli.main(['--schedule']) == 0
    with_package = capsys.readouterr().out
    monkeypatch.setitem(sys.modules, 'hsv_reference.profiles', None)   # import now fails
    assert cli.main(['--schedule']) == 0
    captured = capsys.readouterr()
    assert 'built-in copy' in captured.err and len(captured.err.splitlines()) == 1
    assert captured.out == with_package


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
    from hsv_plant.cli import main
    assert main(['--altitude-m', '33528', '--speed-mps', '9000']) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hsv-trim: warning: Mach 29.447 outside [12, 17]: outside the winged-cone "
                   "fits' validity box"]
    assert main(['--altitude-m', '80000', '--speed-mps', '4590']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('hsv-trim: error: trim: no trim at altitude 80000')
