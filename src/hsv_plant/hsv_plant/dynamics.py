"""Nonlinear pitch-plane equations of motion, eq. (1) with the fits of eq. (2): configuration.

The equations are the kernel :func:`hsv_plant.kernels.state_derivative`; this module holds the
validated :class:`PlantConfig`, :func:`compile_plant` (config -> the kernels' PlantParams, once)
and a Python face of the derivative with one-line errors (tests, solve_ivp references).

State (index: symbol, unit), the order used everywhere in this package::

    0  V   speed_mps          3  φ  pitch_rad
    1  θ   flight_path_rad    4  h  altitude_m
    2  ω   pitch_rate_radps  [5  δ_a fin_actuator_rad, only with a first-order actuator]

Equations (thrust 0, the unpowered reentry glide; α = φ − θ)::

    m V̇   = −X − m g sin θ
    m V θ̇ = Y − m g cos θ           spherical: Y − (m g − m V²/r) cos θ, g = μ/r², r = R_E + h
    J_z ω̇ = M_z(α, ω, δ) + M_gz(t),     M_gz = A sin(ω_d t + phase)
    φ̇ = ω,   ḣ = V sin θ
    δ̇_a = clip((σ(δ_c)δ_c − δ_a)/τ, ±rate limit)      (first-order actuator, optional)

With the spherical option g = μ/r² is used in V̇ as well. The fin input is held constant over a
sample (zero-order hold); the command is limited by σ(δ)δ of the paper's eq. (9), i.e. clipped to
±fin limit, and so is the actuator output. m and J_z are the vehicle's nominal values times
``mass_scale`` / ``inertia_scale`` (the plant's ±20 % uncertainty; controllers keep nominal).
"""
from __future__ import annotations

import dataclasses
import math

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import param, validate
from hsv_plant import kernels as K
from hsv_plant.atmosphere import check_altitude
from hsv_plant.kernels import PlantParams, disturbance_moment_nm, saturate_fin
from hsv_plant.vehicle import WingedCone

__all__ = ['PlantConfig', 'PlantParams', 'compile_plant', 'state_derivative', 'saturate_fin',
           'disturbance_moment_nm', 'dynamic_pressure_pa', 'STATE_NAMES', 'IDX_SPEED',
           'IDX_FLIGHT_PATH', 'IDX_PITCH_RATE', 'IDX_PITCH', 'IDX_ALTITUDE', 'IDX_FIN_ACTUATOR',
           'status_message']

STATE_NAMES = ('speed_mps', 'flight_path_rad', 'pitch_rate_radps', 'pitch_rad', 'altitude_m',
               'fin_actuator_rad')
(IDX_SPEED, IDX_FLIGHT_PATH, IDX_PITCH_RATE, IDX_PITCH, IDX_ALTITUDE,
 IDX_FIN_ACTUATOR) = range(len(STATE_NAMES))


@dataclasses.dataclass(frozen=True)
class PlantConfig:
    """The true plant (YAML section ``plant:``)."""

    mass_scale: float = param(1.0, doc='plant mass / nominal mass (uncertainty study)',
                              lo=0.0, hi=10.0, lo_open=True)
    inertia_scale: float = param(1.0, doc='plant pitch inertia J_z / nominal (uncertainty study)',
                                 lo=0.0, hi=10.0, lo_open=True)
    earth: str = param('flat', doc="gravity model: 'flat' (paper's eq. 1) or 'spherical'",
                       choices=('flat', 'spherical'))
    fin_limit_deg: float = param(30.0, unit='deg', doc='fin deflection limit (paper eq. 9)',
                                 lo=0.0, hi=90.0, lo_open=True)
    substeps: int = param(1, doc='fixed-step RK4 steps per sample', lo=1, hi=10_000)
    actuator_time_constant_s: float = param(0.0, unit='s',
                                            doc='first-order fin actuator lag (0 = ideal)', lo=0.0)
    actuator_rate_limit_degps: float = param(0.0, unit='deg/s',
                                             doc='fin actuator rate limit (0 = none)', lo=0.0)
    disturbance_amplitude_nm: float = param(0.0, unit='N m',
                                            doc='A of M_gz = A sin(w t + phase)', lo=0.0)
    disturbance_frequency_radps: float = param(0.5, unit='rad/s', doc='w of M_gz', lo=0.0)
    disturbance_phase_rad: float = param(0.0, unit='rad', doc='phase of M_gz')
    pitch_noise_std_deg: float = param(0.0, unit='deg', doc='pitch measurement noise 1-sigma',
                                       lo=0.0)
    rate_noise_std_degps: float = param(0.0, unit='deg/s',
                                        doc='pitch-rate measurement noise 1-sigma', lo=0.0)
    noise_seed: int = param(0, doc='seed of the measurement-noise generator (PCG64)', lo=0)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def fin_limit_rad(self) -> float:
        return math.radians(self.fin_limit_deg)

    @property
    def actuator_rate_limit_radps(self) -> float:
        return math.radians(self.actuator_rate_limit_degps)

    @property
    def pitch_noise_std_rad(self) -> float:
        return math.radians(self.pitch_noise_std_deg)

    @property
    def rate_noise_std_radps(self) -> float:
        return math.radians(self.rate_noise_std_degps)


def compile_plant(config: PlantConfig, sample_time_s: float = 1.0,
                  vehicle: WingedCone = WingedCone()) -> PlantParams:
    """The kernels' :class:`PlantParams` of ``config`` at sample time T (SI, resolved once).
    T must be a whole number of nanoseconds (the stamps t_k = k T are integer ns), else a
    one-line ValueError."""
    period_ns = round(sample_time_s * T.NS_PER_S)
    if period_ns <= 0 or T.seconds(period_ns) != sample_time_s:
        raise ValueError(f'sample_time_s = {sample_time_s!r} is not a whole number of '
                         'nanoseconds: the plant is timed by its stamps t_k = k T in integer ns '
                         '(e.g. 0.01 or 0.005 s)')
    if config.actuator_time_constant_s > 0.0:
        actuator = K.ACT_LAG
    elif config.actuator_rate_limit_degps > 0.0:
        actuator = K.ACT_RATE
    else:
        actuator = K.ACT_IDEAL
    rate = config.actuator_rate_limit_radps
    mass = vehicle.mass_kg * config.mass_scale
    inertia = vehicle.inertia_kgm2 * config.inertia_scale
    return PlantParams(
        mass_kg=float(mass), inertia_kgm2=float(inertia), inv_mass_per_kg=1.0 / mass,
        inv_inertia_per_kgm2=1.0 / inertia, half_area_m2=0.5 * vehicle.area_m2,
        chord_m=vehicle.chord_m, fin_slope_per_rad=vehicle.fin_moment_slope_per_rad,
        g_mps2=vehicle.g_mps2, earth_radius_m=vehicle.earth_radius_m,
        mu_m3ps2=vehicle.mu_m3ps2, spherical=config.earth == 'spherical',
        fin_limit_rad=float(config.fin_limit_rad), actuator=actuator,
        tau_s=float(config.actuator_time_constant_s),
        rate_limit_radps=float(rate) if rate > 0.0 else math.inf,
        disturbance_amplitude_nm=float(config.disturbance_amplitude_nm),
        disturbance_frequency_radps=float(config.disturbance_frequency_radps),
        disturbance_phase_rad=float(config.disturbance_phase_rad),
        sample_time_s=float(sample_time_s), sample_time_ns=int(period_ns),
        substeps=int(config.substeps))


def dynamic_pressure_pa(rho_kgpm3: float, speed_mps: float) -> float:
    """q̄ = ½ ρ V²."""
    return 0.5 * rho_kgpm3 * speed_mps * speed_mps


def status_message(status: int, what: str) -> str:
    """One line for a non-zero kernel status (``what`` says where, e.g. 'at t = 1.23 s')."""
    reasons = []
    if status & K.STATUS_FIN_NOT_FINITE:
        reasons.append('the fin input is not a finite number')
    if status & K.STATUS_STATE_NOT_FINITE:
        reasons.append('the state is not finite')
    if status & K.STATUS_SPEED_NOT_POSITIVE:
        reasons.append('the speed is not positive')
    if status & K.STATUS_ALTITUDE_RANGE:
        from hsv_plant.atmosphere import ALTITUDE_RANGE_M
        reasons.append('the altitude left the US Standard Atmosphere 1976 table '
                       f'[{ALTITUDE_RANGE_M[0]:g}, {ALTITUDE_RANGE_M[1]:g}] m')
    return f'plant {what}: ' + '; '.join(reasons or [f'status {status}'])


def state_derivative(t_s: float, state: tuple[float, ...], fin_rad: float,
                     p: PlantParams) -> tuple[float, ...]:
    """d(state)/dt of eq. (1) (the kernel) for the fin input held over the sample.

    ``state`` is the 5-tuple (V, θ, ω, φ, h) with an ideal or rate-limited actuator
    (``fin_rad`` is the fin, limited here), or the 6-tuple with the actuator output δ_a last
    for the lag model (``fin_rad`` is the command driving it). Returns a tuple of the same
    length. Raises ValueError (one line) for a non-finite state or fin or V <= 0, and
    :class:`~hsv_plant.atmosphere.AtmosphereRangeError` for an altitude outside the atmosphere.
    """
    lag = p.actuator == K.ACT_LAG
    if len(state) != (6 if lag else 5):
        raise ValueError(f'a plant state has {6 if lag else 5} values with this actuator, '
                         f'got {len(state)}')
    x = [float(v) for v in state]
    for name, value in zip(STATE_NAMES, x):
        if not math.isfinite(value):
            raise ValueError(f'plant state {name} = {value!r} is not finite')
    if not math.isfinite(fin_rad):
        raise ValueError(f'fin input {fin_rad!r} rad is not finite')
    if not x[IDX_SPEED] > 0.0:
        raise ValueError(f'plant speed_mps = {x[IDX_SPEED]!r} must be positive')
    check_altitude(x[IDX_ALTITUDE])
    fin_act = x[IDX_FIN_ACTUATOR] if lag else 0.0
    *d, _status = K.state_derivative(float(t_s), *x[:5], fin_act, float(fin_rad), p)
    return tuple(d[:6 if lag else 5])
