"""hsv_plant.simulator and hsv_plant.core: the fixed-step RK4 plant over the plant kernels.

Verifies: RK4 against scipy's DOP853 on the same derivative over 150 s; a start at the
plant's equilibrium is one (the equilibrium solved here with scipy's root on the plant's own
derivative, independently of hsv_design's trim); the fin limit; disturbance, mass and inertia
in the sampled outputs; reproducible noise, the same stream as before the rewrite
(predraw_noise = NoiseStream = PCG64 standard normals, pitch then rate); the actuator lag
against 1 − exp(−t/τ) and the rate limit against DOP853; fit-box warnings; the initial state as
data (InitialState or a raw state); one-line errors for bad inputs; PlantCore is the simulator
with the node's timing.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import root

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import ConfigError
from hsv_plant import atmosphere_kernels as AK
from hsv_plant import kernels as K
from hsv_plant.atmosphere import AtmosphereRangeError
from hsv_plant.core import PlantCore, PlantNodeConfig
from hsv_plant.dynamics import PlantConfig, compile_plant, state_derivative
from hsv_plant.simulator import (
    NOISE_BLOCK,
    InitialState,
    NoiseStream,
    PlantSimulator,
    initial_plant_state,
    predraw_noise,
)
from hsv_plant.vehicle import WingedCone

T_S = 0.01                         # the paper's 100 Hz
PERIOD_NS = T.sample_time_ns(1.0 / T_S)   # the same period as the stamps' integer ns
VEHICLE = WingedCone()
PITCH_ERROR_TOL_RAD = 1e-6         # the brief's bound for RK4 vs DOP853 over 150 s
DOP853_RTOL, DOP853_ATOL = 1e-12, 1e-12
TRIM_START_TOL = 1e-9              # equilibrium residual tolerance (rad/s, rad/s^2)
# RK4 on δ̇ = (u − δ)/τ with h/τ = 0.2: per-step factor 0.8187333 vs e^-0.2 = 0.8187308,
# accumulated error at most ~6e-6 of the step; 1e-5 leaves margin.
LAG_REL_TOL = 1e-5
# The actuator rate δ̇ = (u − δ)/τ at the RK4 state vs the exact exponential: same 1e-5 of
# the step in δ, amplified by 1/τ relative to the rate, well inside 1e-3.
LAG_RATE_REL_TOL = 1e-3
RATE_LIMIT_PITCH_TOL_RAD = 1e-9    # piecewise RK4 across the ramp's end vs DOP853
NOISE_STD_REL_TOL = 0.05           # 2000 samples: std of the std estimate ~1.6 %
NOISE_CORRELATION_LIMIT = 0.1      # 2000 independent pairs: |r| ~ 0.022 (1 sigma)
# Mass × 1.2 scales the trim α by 1.2 (lift ∝ α) up to the trim residual: rounding only.
TRIM_SCALE_REL_TOL = 1e-9
# ω after one sample of a 1° fin step scales with 1/J_z; q̄ differs slightly over the sample.
INERTIA_RATIO_REL_TOL = 2e-3
# At the trimmed start ω̇ is M_gz / J_z plus the trim's moment residual (~1e-19 rad/s²).
TRIM_START_REL_TOL = 1e-9
# M_gz at t = 37 T: sin(ω_d k T + phase) with k T rounded once.
SINE_TIME_REL_TOL = 1e-12
# Actuator rate near the end of the lag response is ~1e-9 rad/s: absolute floor there.
LAG_RATE_ABS_TOL = 1e-9
# The ramping fin: the kernel adds slope·T per sample, the check computes rate·t once.
RAMP_ABS_TOL = 1e-15
# DOP853 reference of the rate-limited run (ramp, then hold): tight to the last digits.
DOP853_RAMP_TOL = 1e-13
# φ = θ + α and α = φ − θ of two radians() values: one rounding each.
INITIAL_ANGLE_ABS_TOL = 1e-15


# The design point (33 528 m, 4590 m/s, level) of the scenarios.
ALTITUDE_M, SPEED_MPS = 33_528.0, 4590.0


@functools.cache
def equilibrium(config: PlantConfig) -> tuple[float, float]:
    """(α, δ) with θ̇ = 0 and ω̇ = 0 at the design point, ω = 0, no M_gz: scipy's hybr on the
    plant's derivative (a start the tests need; the product's trim is hsv_design's)."""
    p = compile_plant(PlantConfig(mass_scale=config.mass_scale,
                                  inertia_scale=config.inertia_scale, earth=config.earth,
                                  fin_limit_deg=90.0), T_S)

    def residual(x):
        d = state_derivative(0.0, (SPEED_MPS, 0.0, 0.0, x[0], ALTITUDE_M), x[1], p)
        return [d[1], d[2]]

    sol = root(residual, [0.05, 0.0], method='hybr', options={'xtol': 1e-15})
    assert max(abs(v) for v in residual(sol.x)) < TRIM_START_TOL, sol.message
    return float(sol.x[0]), float(sol.x[1])


def equilibrium_start(config: PlantConfig | None = None) -> InitialState:
    """The plant's state at its own equilibrium (θ = 0, so φ = α)."""
    alpha, fin = equilibrium(config or PlantConfig())
    return InitialState(speed_mps=SPEED_MPS, flight_path_rad=0.0, pitch_rad=alpha,
                        altitude_m=ALTITUDE_M, fin_rad=fin)


START = equilibrium_start()


class Trimmed(PlantSimulator):
    """The simulator started at the plant's own equilibrium; ``trim_fin_rad`` its fin."""

    def __init__(self, config: PlantConfig | None = None, **kwargs) -> None:
        initial = equilibrium_start(config)
        self.trim_alpha_rad, self.trim_fin_rad = initial.pitch_rad, initial.fin_rad
        super().__init__(config or PlantConfig(), T_S, initial, **kwargs)


trimmed = Trimmed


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
    fin = sim.trim_fin_rad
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
        quiet.step(quiet.trim_fin_rad)
    assert quiet.warnings == []


# -- trimmed start, limits, scales ---------------------------------------------------------

def test_trimmed_start_is_an_equilibrium_of_pitch_and_flight_path():
    sim = trimmed()
    s = sim.sample()
    d = state_derivative(0.0, sim.state, s.fin_applied_rad, sim.params)
    assert abs(d[1]) < TRIM_START_TOL and abs(s.pitch_accel_radps2) < TRIM_START_TOL
    assert s.fin_applied_rad == sim.trim_fin_rad == s.fin_command_rad
    assert s.pitch_rad == sim.trim_alpha_rad == s.alpha_rad      # θ = 0
    assert (s.k, s.t_s, s.pitch_rate_radps, s.fin_rate_radps) == (0, 0.0, 0.0, 0.0)
    assert s.pitch_measured_rad == s.pitch_rad                   # noise off by default
    assert sim.sample() is s                                     # cached until the next step
    assert isinstance(s, K.PlantSample) and sim.plant_state.k == 0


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
    assert narrow.fin_limit_rad == math.radians(10.0)


def test_mass_and_inertia_scales_reach_the_plant():
    heavy = trimmed(PlantConfig(mass_scale=1.2, inertia_scale=0.8))
    assert heavy.params.mass_kg == 1.2 * VEHICLE.mass_kg
    assert heavy.params.inertia_kgm2 == 0.8 * VEHICLE.inertia_kgm2
    # Its own equilibrium: alpha scales with the mass (lift ∝ alpha).
    assert heavy.sample().alpha_rad == pytest.approx(1.2 * START.pitch_rad,
                                                     rel=TRIM_SCALE_REL_TOL)
    # A fin step of 1 deg: ω̇ right after scales with 1/J_z of the plant.
    nominal = trimmed()
    for sim in (heavy, nominal):
        sim.step(sim.trim_fin_rad + math.radians(1.0))
    ratio = heavy.sample().pitch_rate_radps / nominal.sample().pitch_rate_radps
    assert ratio == pytest.approx(1 / 0.8, rel=INERTIA_RATIO_REL_TOL)


def test_disturbance_moment_in_the_sample():
    amplitude, phase = 1.5e6, 0.3
    cfg = PlantConfig(disturbance_amplitude_nm=amplitude, disturbance_phase_rad=phase,
                      inertia_scale=0.8)
    sim = trimmed(cfg)
    s0 = sim.sample()
    expected = amplitude * math.sin(phase)
    assert s0.disturbance_moment_nm == expected
    # At the trimmed start only M_gz accelerates the pitch: ω̇ = M_gz / J_z (plant J_z).
    assert s0.pitch_accel_radps2 == pytest.approx(expected / (0.8 * VEHICLE.inertia_kgm2),
                                                  rel=TRIM_START_REL_TOL)
    for _ in range(37):
        sim.step(sim.trim_fin_rad)
    s = sim.sample()
    assert s.disturbance_moment_nm == pytest.approx(amplitude * math.sin(0.5 * 0.37 + phase),
                                                    rel=SINE_TIME_REL_TOL)


def test_every_sample_is_timed_by_its_stamp():
    """t_k of sample k is topics.seconds(k T_ns), the float every node computes from the stamp,
    bit for bit (not k · T, which differs in the last bit at 13 % of the samples: k = 35 is
    the first): the sample's t_s and the time of M_gz."""
    cfg = PlantConfig(disturbance_amplitude_nm=1.5e6, disturbance_phase_rad=0.3)
    sim = trimmed(cfg)
    for k in range(120):
        t = T.seconds(T.stamp_ns(k, PERIOD_NS))
        s = sim.sample()
        assert s.t_s == sim.t_s == t, k
        assert s.disturbance_moment_nm == K.disturbance_moment_nm(t, sim.params), k
        sim.step(sim.trim_fin_rad)


def test_a_sample_time_off_the_nanosecond_grid_is_refused():
    with pytest.raises(ValueError, match='sample_time_s = 0.0033333333333333335 is not a whole '
                                         'number of nanoseconds'):
        PlantSimulator(PlantConfig(), 1.0 / 300.0, START)


def test_the_sample_is_physical_only():
    """The plant reports what is physical; the lumped disturbance the observer is scored
    against is a metric of the run (hsv_bringup.metrics), from ω̇ and the applied fin here."""
    assert set(K.PlantSample._fields) >= set(T.TRUE_STATE_FIELDS)
    assert not {'b0_radps2', 'lumped_disturbance_radps2'} & set(K.PlantSample._fields)
    sim = trimmed(PlantConfig(disturbance_amplitude_nm=1.5e6))
    sim.step(sim.trim_fin_rad + 0.01)
    s = sim.sample()
    assert s.pitch_accel_radps2 == state_derivative(s.t_s, sim.state, s.fin_applied_rad,
                                                    sim.params)[2]


# -- noise ---------------------------------------------------------------------------------

NOISY = PlantConfig(pitch_noise_std_deg=0.05, rate_noise_std_degps=0.1, noise_seed=7)


def noisy_run(seed: int, samples_per_step: int = 1, n: int = 200) -> list[tuple[float, float]]:
    sim = trimmed(PlantConfig(pitch_noise_std_deg=0.05, rate_noise_std_degps=0.1,
                              noise_seed=seed))
    out = []
    for _ in range(n):
        for _ in range(samples_per_step):
            s = sim.sample()
        out.append((s.pitch_measured_rad - s.pitch_rad, s.pitch_rate_measured_radps
                    - s.pitch_rate_radps))
        sim.step(sim.trim_fin_rad)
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
    assert abs(np.corrcoef(errors[:, 0], errors[:, 1])[0, 1]) < NOISE_CORRELATION_LIMIT


@pytest.mark.parametrize('config', [
    NOISY,
    PlantConfig(rate_noise_std_degps=0.2, noise_seed=123),       # pitch std 0: still alternates
    PlantConfig(pitch_noise_std_deg=0.01, noise_seed=0),
])
def test_predrawn_noise_is_the_sample_by_sample_stream_and_pcg64(config):
    n = NOISE_BLOCK + 477                   # crosses a refill of the stream's block
    drawn = predraw_noise(config, n)
    stream = NoiseStream(config)
    assert drawn.shape == (n, 2)
    assert [tuple(row) for row in drawn] == [stream.next() for _ in range(n)]
    z = np.random.Generator(np.random.PCG64(config.noise_seed)).standard_normal(2 * n)
    assert np.array_equal(drawn[:, 0], config.pitch_noise_std_rad * z[0::2])
    assert np.array_equal(drawn[:, 1], config.rate_noise_std_radps * z[1::2])


def test_simulator_adds_the_predrawn_noise_to_the_true_state():
    n = 300
    drawn = predraw_noise(NOISY, n + 1)
    sim = trimmed(NOISY)
    for k in range(n + 1):
        s = sim.sample()
        assert s.pitch_measured_rad == s.pitch_rad + drawn[k, 0]
        assert s.pitch_rate_measured_radps == s.pitch_rate_radps + drawn[k, 1]
        sim.step(sim.trim_fin_rad)


def test_no_noise_draws_nothing():
    quiet = PlantConfig(noise_seed=5)
    assert not NoiseStream(quiet).enabled
    assert NoiseStream(quiet).next() == (0.0, 0.0)
    assert np.array_equal(predraw_noise(quiet, 10), np.zeros((10, 2)))


# -- actuator --------------------------------------------------------------------------------

@pytest.mark.parametrize('substeps', [1, 4])
def test_actuator_lag_follows_one_minus_exp(substeps):
    tau = 0.05
    sim = trimmed(PlantConfig(actuator_time_constant_s=tau, substeps=substeps))
    fin0 = sim.trim_fin_rad
    step = math.radians(1.0)
    worst = 0.0
    for _k in range(1, 51):
        sim.step(fin0 + step)
        s = sim.sample()
        expected = fin0 + step * (1.0 - math.exp(-s.t_s / tau))
        worst = max(worst, abs(s.fin_applied_rad - expected) / step)
        assert s.fin_rate_radps == pytest.approx(step / tau * math.exp(-s.t_s / tau),
                                                 rel=LAG_RATE_REL_TOL, abs=LAG_RATE_ABS_TOL)
    print(f'\nactuator lag (tau {tau} s, {substeps} substep(s)): max error '
          f'{worst:.2e} of the step')
    assert worst < LAG_REL_TOL
    assert len(sim.state) == 6 and sim.state[5] == sim.plant_state.fin_actuator_rad


def test_actuator_lag_respects_its_rate_limit():
    sim = trimmed(PlantConfig(actuator_time_constant_s=0.05, actuator_rate_limit_degps=10.0))
    rates = []
    for _ in range(20):
        sim.step(sim.trim_fin_rad + math.radians(5.0))
        rates.append(sim.sample().fin_rate_radps)
        assert abs(rates[-1]) <= math.radians(10.0)           # clipped exactly to the limit
    assert rates[0] == math.radians(10.0)           # the limit is active, not just respected


def test_pure_rate_limit_ramps_and_matches_dop853():
    rate = math.radians(20.0)
    sim = trimmed(PlantConfig(actuator_rate_limit_degps=20.0))
    fin0 = sim.trim_fin_rad
    delta = math.radians(1.0)                     # arrives after 0.05 s
    x0 = sim.state
    for k in range(1, 101):
        sim.step(fin0 + delta)
        s = sim.sample()
        assert s.fin_applied_rad == pytest.approx(fin0 + min(delta, rate * s.t_s), abs=RAMP_ABS_TOL)
        if k <= 4:
            assert s.fin_rate_radps == rate
        if k >= 6:
            assert s.fin_rate_radps == 0.0
    t_arrive = delta / rate
    params = sim.params
    ramp = solve_ivp(lambda t, y: state_derivative(t, tuple(y), fin0 + rate * t, params),
                     (0.0, t_arrive), x0, method='DOP853', rtol=DOP853_RAMP_TOL,
                     atol=DOP853_RAMP_TOL)
    hold = solve_ivp(lambda t, y: state_derivative(t, tuple(y), fin0 + delta, params),
                     (t_arrive, 1.0), ramp.y[:, -1], method='DOP853',
                     rtol=DOP853_RAMP_TOL, atol=DOP853_RAMP_TOL)
    error = abs(sim.state[3] - hold.y[3, -1])
    print(f'\nrate-limited fin: pitch error vs DOP853 after 1 s {error:.1e} rad')
    assert error < RATE_LIMIT_PITCH_TOL_RAD


# -- initial conditions and bad inputs -------------------------------------------------------

def test_given_and_raw_initial_states():
    ic = InitialState(speed_mps=4590.0, flight_path_rad=math.radians(1.0),
                      pitch_rad=math.radians(5.0), altitude_m=33_528.0,
                      fin_rad=math.radians(-0.5))
    sim = PlantSimulator(PlantConfig(), T_S, ic)
    s = sim.sample()
    assert s.alpha_rad == pytest.approx(math.radians(4.0), abs=INITIAL_ANGLE_ABS_TOL)
    assert s.pitch_rad == math.radians(5.0) and s.flight_path_rad == math.radians(1.0)
    assert (s.speed_mps, s.altitude_m, s.pitch_rate_radps) == (4590.0, 33_528.0, 0.0)
    assert s.fin_applied_rad == s.fin_command_rad == math.radians(-0.5)
    raw = PlantSimulator(PlantConfig(), T_S, (4590.0, 0.0, 0.0, 0.06, 33_528.0))
    assert abs(raw.sample().pitch_accel_radps2) < TRIM_START_TOL      # moment-trim fin
    given = PlantSimulator(PlantConfig(), T_S, (4590.0, 0.0, 0.0, 0.06, 33_528.0),
                           initial_fin_rad=0.0)
    assert given.sample().fin_applied_rad == 0.0


def test_the_initial_state_is_data():
    cfg = PlantConfig(mass_scale=1.2)
    ic = equilibrium_start(cfg)
    s = initial_plant_state(cfg, ic)
    assert s == K.PlantState(0, *ic.state, ic.fin_rad, ic.fin_rad, ic.fin_rad, 0.0)
    assert initial_plant_state(cfg, ic.state, initial_fin_rad=ic.fin_rad) == s
    with pytest.raises(ValueError, match='initial_fin_rad'):
        initial_plant_state(cfg, ic, initial_fin_rad=0.0)
    with pytest.raises(ValueError, match='5 values|got 4'):
        initial_plant_state(cfg, (4590.0, 0.0, 0.0, 0.05))
    with pytest.raises(TypeError, match='speed_mps'):
        InitialState()                                 # no defaults: the run gives it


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
    assert '200000' in one_line_error(ConfigError, InitialState, speed_mps=4590.0,
                                      flight_path_rad=0.0, pitch_rad=0.05,
                                      altitude_m=200_000.0, fin_rad=0.0)
    assert '200000' in one_line_error(AtmosphereRangeError, PlantSimulator, PlantConfig(), T_S,
                                      (4590.0, 0.0, 0.0, 0.05, 200_000.0))
    assert 'sample_time_s = 0' in one_line_error(ValueError, PlantSimulator, PlantConfig(), 0.0,
                                                 START)
    assert 'actuator_time_constant_s' in one_line_error(
        ValueError, PlantSimulator, PlantConfig(actuator_time_constant_s=0.001), T_S, START)
    assert 'fin limit' in one_line_error(
        ValueError, PlantSimulator, PlantConfig(fin_limit_deg=0.5), T_S, START)  # fin -0.62°
    assert 'PlantConfig' in one_line_error(TypeError, PlantSimulator, {}, T_S, START)


def test_a_failed_step_keeps_the_state():
    sim = trimmed()
    before = sim.state
    with pytest.raises(ValueError):
        sim.step(math.inf)
    assert sim.state == before and sim.k == 0


def test_leaving_the_atmosphere_is_a_one_line_error_and_keeps_the_state():
    top = AK.ATM_H_HI_M
    sim = PlantSimulator(PlantConfig(), T_S, (4590.0, 0.5, 0.0, 0.55, top - 5.0))
    before = sim.state
    text = one_line_error(ValueError, sim.step, 0.0)
    assert 'US Standard Atmosphere' in text and 't = 0.000 s' in text
    assert sim.state == before and sim.k == 0


# -- the node's core ---------------------------------------------------------------------------

def test_plant_core_is_the_simulator_with_the_node_timing():
    cfg = PlantNodeConfig(duration_s=0.05, plant=PlantConfig(disturbance_amplitude_nm=1.5e6),
                          initial=START)
    core = PlantCore(cfg)
    sim = PlantSimulator(cfg.plant, T_S, cfg.initial)
    assert core.period_ns == 10_000_000 and core.final_step == 5
    fins = [0.0, 0.01, -0.02, 1.0, -1.0]
    for k, fin in enumerate(fins):
        assert not core.done and core.k == k and core.t_ns == k * core.period_ns
        assert core.outputs() == sim.sample()
        core.apply(fin)
        sim.step(fin)
    assert core.done and core.outputs() == sim.sample()
    assert core.new_warnings() == [] and core.new_warnings() == []
