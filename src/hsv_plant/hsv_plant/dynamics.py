"""Nonlinear pitch-plane equations of motion: the paper's eq. (1) with the fits of eq. (2).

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

from hsv_msgs_py.config import param, validate

from hsv_plant.atmosphere import density_kgpm3
from hsv_plant.vehicle import WingedCone, aero_coefficients

__all__ = ['PlantConfig', 'PlantParameters', 'state_derivative', 'saturate_fin',
           'disturbance_moment_nm', 'dynamic_pressure_pa', 'STATE_NAMES', 'IDX_SPEED',
           'IDX_FLIGHT_PATH', 'IDX_PITCH_RATE', 'IDX_PITCH', 'IDX_ALTITUDE', 'IDX_FIN_ACTUATOR']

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


@dataclasses.dataclass(frozen=True, slots=True)
class PlantParameters:
    """Numbers :func:`state_derivative` reads, resolved once from config and vehicle."""

    vehicle: WingedCone
    mass_kg: float                        # plant m = nominal × mass_scale
    inertia_kgm2: float                   # plant J_z = nominal × inertia_scale
    spherical: bool
    fin_limit_rad: float
    actuator_time_constant_s: float
    actuator_rate_limit_radps: float      # math.inf when off
    disturbance_amplitude_nm: float
    disturbance_frequency_radps: float
    disturbance_phase_rad: float
    # Derived once for the hot path (copies of vehicle constants and reciprocals).
    half_area_m2: float = 0.0
    chord_m: float = 0.0
    g_mps2: float = 0.0
    earth_radius_m: float = 0.0
    mu_m3ps2: float = 0.0
    inv_mass_per_kg: float = 0.0
    inv_inertia_per_kgm2: float = 0.0

    def __post_init__(self) -> None:
        veh = self.vehicle
        for name, value in (('half_area_m2', 0.5 * veh.area_m2), ('chord_m', veh.chord_m),
                            ('g_mps2', veh.g_mps2), ('earth_radius_m', veh.earth_radius_m),
                            ('mu_m3ps2', veh.mu_m3ps2), ('inv_mass_per_kg', 1.0 / self.mass_kg),
                            ('inv_inertia_per_kgm2', 1.0 / self.inertia_kgm2)):
            object.__setattr__(self, name, value)

    @classmethod
    def from_config(cls, config: PlantConfig, vehicle: WingedCone = WingedCone()
                    ) -> 'PlantParameters':
        rate = config.actuator_rate_limit_radps
        return cls(vehicle=vehicle,
                   mass_kg=vehicle.mass_kg * config.mass_scale,
                   inertia_kgm2=vehicle.inertia_kgm2 * config.inertia_scale,
                   spherical=config.earth == 'spherical',
                   fin_limit_rad=config.fin_limit_rad,
                   actuator_time_constant_s=config.actuator_time_constant_s,
                   actuator_rate_limit_radps=rate if rate > 0.0 else math.inf,
                   disturbance_amplitude_nm=config.disturbance_amplitude_nm,
                   disturbance_frequency_radps=config.disturbance_frequency_radps,
                   disturbance_phase_rad=config.disturbance_phase_rad)


def saturate_fin(fin_rad: float, limit_rad: float) -> float:
    """σ(δ)δ of the paper's eq. (9): the fin clipped to [−limit, +limit]."""
    if fin_rad > limit_rad:
        return limit_rad
    if fin_rad < -limit_rad:
        return -limit_rad
    return fin_rad


def disturbance_moment_nm(t_s: float, p: PlantParameters) -> float:
    """External pitch moment M_gz(t) = A sin(ω_d t + phase) of the paper's eq. (1)."""
    if p.disturbance_amplitude_nm == 0.0:
        return 0.0
    return p.disturbance_amplitude_nm * math.sin(p.disturbance_frequency_radps * t_s
                                                 + p.disturbance_phase_rad)


def dynamic_pressure_pa(rho_kgpm3: float, speed_mps: float) -> float:
    """q̄ = ½ ρ V²."""
    return 0.5 * rho_kgpm3 * speed_mps * speed_mps


def _reject(state: tuple[float, ...], fin_rad: float) -> None:
    for name, value in zip(STATE_NAMES, state):
        if not math.isfinite(value):
            raise ValueError(f'plant state {name} = {value!r} is not finite')
    if not math.isfinite(fin_rad):
        raise ValueError(f'fin input {fin_rad!r} rad is not finite')
    raise ValueError(f'plant speed_mps = {state[IDX_SPEED]!r} must be positive')


def state_derivative(t_s: float, state: tuple[float, ...], fin_rad: float,
                     p: PlantParameters) -> tuple[float, ...]:
    """d(state)/dt of eq. (1) at time t for the fin input held over the sample.

    ``state`` is the 5-tuple (V, θ, ω, φ, h) with an ideal actuator (``fin_rad`` is then the
    fin, limited here), or the 6-tuple with the actuator output δ_a last (``fin_rad`` is then the
    command, limited here, that drives the first-order lag). Returns a tuple of the same length.
    Raises ValueError for a non-finite state or fin or V <= 0, and
    :class:`~hsv_plant.atmosphere.AtmosphereRangeError` for an altitude outside the atmosphere.
    """
    lim = p.fin_limit_rad
    if len(state) == 5:
        speed, theta, omega, phi, h = state
        fin = fin_cmd = saturate_fin(fin_rad, lim)
        check = speed + theta + omega + phi + h + fin_rad
    else:
        speed, theta, omega, phi, h, fin_act = state
        fin_cmd = saturate_fin(fin_rad, lim)
        fin = saturate_fin(fin_act, lim)
        check = speed + theta + omega + phi + h + fin_act + fin_rad
    if not (math.isfinite(check) and speed > 0.0):     # one test for the whole state
        _reject(state, fin_rad)

    q_s = p.half_area_m2 * density_kgpm3(h) * speed * speed          # q̄ S, q̄ = ½ ρ V²
    c_lift, c_drag, c_moment = aero_coefficients(phi - theta, fin, omega, speed, p.vehicle)
    sin_t = math.sin(theta)
    if p.spherical:
        r = p.earth_radius_m + h
        g = p.mu_m3ps2 / (r * r)
        g_net = g - speed * speed / r
    else:
        g = g_net = p.g_mps2
    moment = q_s * p.chord_m * c_moment                                 # M_z
    if p.disturbance_amplitude_nm != 0.0:
        moment += disturbance_moment_nm(t_s, p)                         # + M_gz
    speed_dot = -q_s * c_drag * p.inv_mass_per_kg - g * sin_t
    theta_dot = (q_s * c_lift * p.inv_mass_per_kg - g_net * math.cos(theta)) / speed
    omega_dot = moment * p.inv_inertia_per_kgm2
    if len(state) == 5:
        return speed_dot, theta_dot, omega_dot, omega, speed * sin_t
    tau = p.actuator_time_constant_s
    if tau <= 0.0:
        raise ValueError('a 6-element plant state needs actuator_time_constant_s > 0')
    fin_dot = (fin_cmd - fin_act) / tau
    rate = p.actuator_rate_limit_radps
    if fin_dot > rate:
        fin_dot = rate
    elif fin_dot < -rate:
        fin_dot = -rate
    return speed_dot, theta_dot, omega_dot, omega, speed * sin_t, fin_dot
