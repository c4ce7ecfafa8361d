"""hsv_plant.simulator: the fixed-step RK4 plant both the ROS node and the offline runner call.

Verifies: RK4 against scipy's DOP853 on the same derivative over 150 s; the trimmed start;
the fin limit; disturbance, mass and inertia in the sampled outputs; the true lumped
disturbance; reproducible noise; the actuator lag against 1 − exp(−t/τ) and the rate limit
against DOP853; fit-box warnings; one-line errors for bad inputs; the cost of a step.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hsv_msgs_py.config import ConfigError
from hsv_plant.atmosphere import AtmosphereRangeError
from hsv_plant.dynamics import PlantConfig, state_derivative
from hsv_plant.linearize import fin_effectiveness_radps2
from hsv_plant.simulator import InitialCondition, PlantSimulator
from hsv_plant.trim import trim
from hsv_plant.vehicle import WingedCone

T_S = 0.01                         # the paper's 100 Hz
VEHICLE = WingedCone()
PITCH_ERROR_TOL_RAD = 1e-6         # the brief's bound for RK4 vs DOP853 over 150 s
DOP853_RTOL, DOP853_ATOL = 1e-12, 1e-12
TRIM_START_TOL = 1e-9              # trim residual tolerance (rad/s, rad/s^2)
# RK4 on δ̇ = (u − δ)/τ with h/τ = 0.2: per-step factor 0.8187333 vs e^-0.2 = 0.8187308,
# accumulated error at most ~6e-6 of the step; 1e-5 leaves margin.
LAG_REL_TOL = 1e-5
RATE_LIMIT_PITCH_TOL_RAD = 1e-9    # piecewise RK4 across the ramp's end vs DOP853
NOISE_STD_REL_TOL = 0.05           # 2000 samples: std of the std estimate ~1.6 %
STEP_TIME_LIMIT_US = 500.0         # measured ~20 us here; only catches gross regressions


def trimmed(config: PlantConfig | None = None, **kwargs) -> PlantSimulator:
    return PlantSimulator(config or PlantConfig(), T_S, InitialCondition(), **kwargs)


# -- accuracy ------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def open_loop_run():
    """150 s open loop from the trim with the trim fin held.

    The trim is statically unstable (a2 > 0), so the vehicle departs at about 15 s and settles
    on the stable high-alpha branch of C_M (alpha ~ 8-11 deg), climbing to ~48 km at Mach ~13:
    outside the fit box (recorded as warnings) but physically sane (no blow-up, inside the
    atmosphere). It is a hard test for the integrator: a large nonlinear excursion with an
    unstable phase that amplifies every error.
    """
    sim = trimmed()
    fin = sim.trim_point.fin_rad
    x0 = sim.state
    n = 15_000
    pitch = [sim.sample().pitch_rad]
    for _ in range(n):
        sim.step(fin)
        pitch.append(sim.sample().pitch_rad)
    params = sim.params
    ref = solve_ivp(lambda t, y: state_derivative(t, tuple(y), fin, params), (0.0, n * T_S), x0,
                    method='DOP853', rtol=DOP853_RTOL, atol=DOP853_ATOL,
                    t_eval=np.arange(n + 1) * T_S)
    return sim, np.array(pitch), ref


def test_rk4_matches_dop853_over_150_s(open_loop_run):
    sim, pitch, ref = open_loop_run
    assert ref.status == 0
    error = np.abs(pitch - ref.y[3])
    print(f'\nRK4 (100 Hz, 1 substep) vs DOP853 (rtol {DOP853_RTOL:g}): max pitch error '
          f'{error.max():.2e} rad at t = {error.argmax() * T_S:.2f} s; alpha range '
          f'{np.degrees(pitch - ref.y[1]).min():.2f}..{np.degrees(pitch - ref.y[1]).max():.2f} '
          f'deg; final h {sim.state[4]:.0f} m, V {sim.state[0]:.0f} m/s')
    assert error.max() < PITCH_ERROR_TOL_RAD
    assert np.degrees(np.ptp(pitch)) > 5.0          # a real excursion, not a quiet trim
    assert sim.t_s == 150.0 and sim.k == 15_000


def test_fit_box_warnings_once_per_quantity(open_loop_run):
    sim = open_loop_run[0]
    warnings = sim.warnings
    print('\n' + '\n'.join(warnings))
    assert len(warnings) == 2                      # alpha then altitude; Mach stays above 12
    assert 'alpha' in warnings[0] and 'altitude' in warnings[1]
    t_alpha = float(warnings[0].split()[2])
    assert 15.0 < t_alpha < 30.0
    quiet = trimmed()
    for _ in range(200):                           # 2 s: still near the trim
        quiet.step(quiet.trim_point.fin_rad)
    assert quiet.warnings == []


# -- trimmed start, limits, scales ---------------------------------------------------------

def test_trimmed_start_is_an_equilibrium_of_pitch_and_flight_path():
    sim = trimmed()
    s = sim.sample()
    tp = sim.trim_point
    d = state_derivative(0.0, sim.state, s.fin_applied_rad, sim.params)
    assert abs(d[1]) < TRIM_START_TOL and abs(s.pitch_accel_radps2) < TRIM_START_TOL
    assert s.fin_applied_rad == tp.fin_rad == s.fin_command_rad
    assert s.pitch_rad == pytest.approx(tp.alpha_rad)            # θ = 0
    assert (s.k, s.t_s, s.pitch_rate_radps, s.fin_rate_radps) == (0, 0.0, 0.0, 0.0)
    assert s.pitch_measured_rad == s.pitch_rad                   # noise off by default
    assert sim.sample() is s                                     # cached until the next step


def test_command_is_limited_to_the_fin_limit():
    sim = trimmed()
    limit = math.radians(30.0)
    sim.step(1.0)
    s = sim.sample()
    assert s.fin_applied_rad == limit and s.fin_command_rad == 1.0
    d = state_derivative(s.t_s, sim.state, limit, sim.params)
    assert s.pitch_accel_radps2 == d[2]
    sim.step(-1.0)
    assert sim.sample().fin_applied_rad == -limit
    narrow = trimmed(PlantConfig(fin_limit_deg=10.0))
    narrow.step(-0.5)
    assert narrow.sample().fin_applied_rad == -math.radians(10.0)


def test_mass_and_inertia_scales_reach_the_plant():
    heavy = trimmed(PlantConfig(mass_scale=1.2, inertia_scale=0.8))
    nominal_tp = trim(33_528.0, 4590.0, 0.0)
    assert heavy.params.mass_kg == pytest.approx(1.2 * VEHICLE.mass_kg)
    assert heavy.params.inertia_kgm2 == pytest.approx(0.8 * VEHICLE.inertia_kgm2)
    # The plant starts in ITS OWN trim: alpha scales with the mass (lift ∝ alpha).
    assert heavy.sample().alpha_rad == pytest.approx(1.2 * nominal_tp.alpha_rad, rel=1e-9)
    # A fin step of 1 deg: ω̇ right after scales with 1/J_z of the plant.
    nominal = trimmed()
    for sim in (heavy, nominal):
        sim.step(sim.trim_point.fin_rad + math.radians(1.0))
    ratio = heavy.sample().pitch_rate_radps / nominal.sample().pitch_rate_radps
    assert ratio == pytest.approx(1 / 0.8, rel=2e-3)   # q̄ differs slightly over one sample


def test_disturbance_moment_in_the_sample():
    amplitude, phase = 1.5e6, 0.3
    cfg = PlantConfig(disturbance_amplitude_nm=amplitude, disturbance_phase_rad=phase,
                      inertia_scale=0.8)
    sim = trimmed(cfg)
    s0 = sim.sample()
    expected = amplitude * math.sin(phase)
    assert s0.disturbance_moment_nm == pytest.approx(expected, rel=1e-15)
    # At the trimmed start only M_gz accelerates the pitch: ω̇ = M_gz / J_z (plant J_z).
    assert s0.pitch_accel_radps2 == pytest.approx(expected / (0.8 * VEHICLE.inertia_kgm2),
                                                  rel=1e-9)
    for _ in range(37):
        sim.step(sim.trim_point.fin_rad)
    s = sim.sample()
    assert s.disturbance_moment_nm == pytest.approx(amplitude * math.sin(0.5 * 0.37 + phase),
                                                    rel=1e-12)


def test_lumped_disturbance_is_omega_dot_minus_b0_fin():
    calls = []

    def b0_fn(t_s, speed_mps, altitude_m):
        calls.append((t_s, speed_mps, altitude_m))
        return 2.5

    sim = trimmed(PlantConfig(disturbance_amplitude_nm=1.5e6), b0_fn=b0_fn)
    for _ in range(50):
        sim.step(sim.trim_point.fin_rad + 0.01)
    s = sim.sample()
    assert s.b0_radps2 == 2.5
    assert s.lumped_disturbance_radps2 == s.pitch_accel_radps2 - 2.5 * s.fin_applied_rad
    assert calls[-1] == (s.t_s, s.speed_mps, s.altitude_m)
    # With the default b0 (live nominal a4) and a nominal plant, f is exactly ω̇ with zero fin:
    # C_M is affine in the fin with slope c_e, so b0·δ removes the whole fin moment.
    nominal = trimmed(PlantConfig(disturbance_amplitude_nm=1.5e6))
    for _ in range(50):
        nominal.step(nominal.trim_point.fin_rad + 0.01)
    s = nominal.sample()
    assert s.b0_radps2 == pytest.approx(fin_effectiveness_radps2(s.dynamic_pressure_pa))
    no_fin = state_derivative(s.t_s, nominal.state, 0.0, nominal.params)[2]
    assert s.lumped_disturbance_radps2 == pytest.approx(no_fin, rel=1e-10, abs=1e-13)


# -- noise ---------------------------------------------------------------------------------

def noisy_run(seed: int, samples_per_step: int = 1, n: int = 200) -> list[tuple[float, float]]:
    sim = trimmed(PlantConfig(pitch_noise_std_deg=0.05, rate_noise_std_degps=0.1,
                              noise_seed=seed))
    out = []
    for _ in range(n):
        for _ in range(samples_per_step):
            s = sim.sample()
        out.append((s.pitch_measured_rad - s.pitch_rad, s.pitch_rate_measured_radps
                    - s.pitch_rate_radps))
        sim.step(sim.trim_point.fin_rad)
    return out


def test_noise_is_reproducible_per_seed():
    first = noisy_run(7)
    assert noisy_run(7) == first
    assert noisy_run(7, samples_per_step=3) == first          # sampling twice draws nothing
    assert noisy_run(8) != first


def test_noise_has_the_configured_standard_deviation():
    errors = np.array(noisy_run(11, n=2000))
    assert np.std(errors[:, 0]) == pytest.approx(math.radians(0.05), rel=NOISE_STD_REL_TOL)
    assert np.std(errors[:, 1]) == pytest.approx(math.radians(0.1), rel=NOISE_STD_REL_TOL)
    assert abs(np.corrcoef(errors[:, 0], errors[:, 1])[0, 1]) < 0.1


# -- actuator --------------------------------------------------------------------------------

@pytest.mark.parametrize('substeps', [1, 4])
def test_actuator_lag_follows_one_minus_exp(substeps):
    tau = 0.05
    sim = trimmed(PlantConfig(actuator_time_constant_s=tau, substeps=substeps))
    fin0 = sim.trim_point.fin_rad
    step = math.radians(1.0)
    worst = 0.0
    for k in range(1, 51):
        sim.step(fin0 + step)
        s = sim.sample()
        expected = fin0 + step * (1.0 - math.exp(-s.t_s / tau))
        worst = max(worst, abs(s.fin_applied_rad - expected) / step)
        assert s.fin_rate_radps == pytest.approx(step / tau * math.exp(-s.t_s / tau),
                                                 rel=1e-3, abs=1e-9)
    print(f'\nactuator lag (tau {tau} s, {substeps} substep(s)): max error '
          f'{worst:.2e} of the step')
    assert worst < LAG_REL_TOL


def test_actuator_lag_respects_its_rate_limit():
    sim = trimmed(PlantConfig(actuator_time_constant_s=0.05, actuator_rate_limit_degps=10.0))
    for _ in range(20):
        sim.step(sim.trim_point.fin_rad + math.radians(5.0))
        assert abs(sim.sample().fin_rate_radps) <= math.radians(10.0) * (1 + 1e-12)


def test_pure_rate_limit_ramps_and_matches_dop853():
    rate = math.radians(20.0)
    sim = trimmed(PlantConfig(actuator_rate_limit_degps=20.0))
    fin0 = sim.trim_point.fin_rad
    delta = math.radians(1.0)                     # arrives after 0.05 s
    x0 = sim.state
    for k in range(1, 101):
        sim.step(fin0 + delta)
        s = sim.sample()
        assert s.fin_applied_rad == pytest.approx(fin0 + min(delta, rate * s.t_s), abs=1e-15)
        if k <= 4:
            assert s.fin_rate_radps == pytest.approx(rate)
        if k >= 6:
            assert s.fin_rate_radps == 0.0
    t_arrive = delta / rate
    params = sim.params
    ramp = solve_ivp(lambda t, y: state_derivative(t, tuple(y), fin0 + rate * t, params),
                     (0.0, t_arrive), x0, method='DOP853', rtol=1e-13, atol=1e-13)
    hold = solve_ivp(lambda t, y: state_derivative(t, tuple(y), fin0 + delta, params),
                     (t_arrive, 1.0), ramp.y[:, -1], method='DOP853', rtol=1e-13, atol=1e-13)
    error = abs(sim.state[3] - hold.y[3, -1])
    print(f'\nrate-limited fin: pitch error vs DOP853 after 1 s {error:.1e} rad')
    assert error < RATE_LIMIT_PITCH_TOL_RAD


# -- initial conditions and bad inputs -------------------------------------------------------

def test_untrimmed_and_raw_initial_states():
    ic = InitialCondition(trim=False, alpha_deg=4.0, fin_deg=-0.5, flight_path_deg=1.0)
    sim = PlantSimulator(PlantConfig(), T_S, ic)
    s = sim.sample()
    assert s.alpha_rad == pytest.approx(math.radians(4.0))
    assert s.pitch_rad == pytest.approx(math.radians(5.0))
    assert s.fin_applied_rad == pytest.approx(math.radians(-0.5)) and sim.trim_point is None
    raw = PlantSimulator(PlantConfig(), T_S, (4590.0, 0.0, 0.0, 0.06, 33_528.0))
    assert abs(raw.sample().pitch_accel_radps2) < TRIM_START_TOL      # moment-trim fin
    given = PlantSimulator(PlantConfig(), T_S, (4590.0, 0.0, 0.0, 0.06, 33_528.0),
                           initial_fin_rad=0.0)
    assert given.sample().fin_applied_rad == 0.0


def one_line_error(exc_type, func, *args, **kwargs) -> str:
    with pytest.raises(exc_type) as info:
        func(*args, **kwargs)
    text = str(info.value)
    assert '\n' not in text
    return text


def test_bad_inputs_give_one_line_errors_naming_the_value():
    assert 'mass_scale = -1.0' in one_line_error(ConfigError, PlantConfig, mass_scale=-1.0)
    sim = trimmed()
    assert 'nan' in one_line_error(ValueError, sim.step, math.nan)
    assert 'None' in one_line_error(ValueError, sim.step, None)
    assert '200000' in one_line_error(ConfigError, InitialCondition, altitude_m=200_000.0)
    assert '200000' in one_line_error(AtmosphereRangeError, PlantSimulator, PlantConfig(), T_S,
                                      (4590.0, 0.0, 0.0, 0.05, 200_000.0))
    assert 'sample_time_s = 0' in one_line_error(ValueError, PlantSimulator, PlantConfig(), 0.0)
    assert 'actuator_time_constant_s' in one_line_error(
        ValueError, PlantSimulator, PlantConfig(actuator_time_constant_s=0.001), T_S)
    assert 'fin limit' in one_line_error(
        ValueError, PlantSimulator, PlantConfig(fin_limit_deg=0.5), T_S)   # trim fin -0.62 deg


def test_a_failed_step_keeps_the_state():
    sim = trimmed()
    before = sim.state
    with pytest.raises(ValueError):
        sim.step(math.inf)
    assert sim.state == before and sim.k == 0


# -- cost ------------------------------------------------------------------------------------

def test_step_cost():
    sim = trimmed()
    fin = sim.trim_point.fin_rad
    n = 5000
    t0 = time.process_time()
    for _ in range(n):
        sim.step(fin)
    step_us = (time.process_time() - t0) / n * 1e6
    t0 = time.process_time()
    for _ in range(n):
        sim.sample()
        sim.step(fin)
    both_us = (time.process_time() - t0) / n * 1e6
    print(f'\nPlantSimulator: step() {step_us:.1f} us, sample()+step() {both_us:.1f} us '
          f'(CPU time, 1 substep, ideal actuator)')
    assert step_us < STEP_TIME_LIMIT_US
