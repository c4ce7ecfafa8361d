"""Trim of the pitch-plane model: with ω = 0, solve θ̇ = 0 and ω̇ = 0 of eq. (1) for (α, δ).

V̇ is not trimmed (thrust is 0: the glide decelerates at about 1.6 m/s² at the design point) and
M_gz is left out. The residuals are the plant's own derivative kernel, solved by the 2×2 Newton
kernel :func:`hsv_design.kernels.trim_newton`, so trim and simulation share one set of
equations, and a batch of dispersed mass and inertia values trims without scipy (a test checks
it against ``scipy.optimize.root``). A run that starts trimmed gets its plant state from here
(:mod:`hsv_design.initial`): the plant node takes it as data.
"""
from __future__ import annotations

import dataclasses
import math

from hsv_design import kernels as DK
from hsv_plant import kernels as K
from hsv_plant.atmosphere import check_altitude, density_and_speed_of_sound
from hsv_plant.dynamics import PlantConfig, compile_plant, dynamic_pressure_pa
from hsv_plant.vehicle import WingedCone

__all__ = ['TrimPoint', 'trim', 'trim_guess', 'moment_trim_fin_rad', 'TRIM_RESIDUAL_TOLERANCE',
           'TRIM_FIN_LIMIT_DEG', 'trim_params']

TRIM_RESIDUAL_TOLERANCE = 1e-9   # |θ̇| [rad/s] and |ω̇| [rad/s²] accepted as trimmed
TRIM_FIN_LIMIT_DEG = 90.0        # trim searches the whole fin range, not the plant's limit
TRIM_MAX_ITERATIONS = 50


@dataclasses.dataclass(frozen=True)
class TrimPoint:
    """A trimmed flight condition (ω = 0, θ̇ = 0, ω̇ = 0)."""

    altitude_m: float
    speed_mps: float
    flight_path_rad: float
    alpha_rad: float
    fin_rad: float
    pitch_rad: float                    # φ = θ + α
    dynamic_pressure_pa: float
    mach: float
    speed_dot_mps2: float               # untrimmed deceleration of the glide
    theta_dot_residual_radps: float
    omega_dot_residual_radps2: float
    earth: str
    mass_scale: float
    inertia_scale: float

    @property
    def alpha_deg(self) -> float:
        return math.degrees(self.alpha_rad)

    @property
    def fin_deg(self) -> float:
        return math.degrees(self.fin_rad)

    @property
    def pitch_deg(self) -> float:
        return math.degrees(self.pitch_rad)

    @property
    def flight_path_deg(self) -> float:
        return math.degrees(self.flight_path_rad)


def moment_trim_fin_rad(alpha_rad: float, omega_radps: float, speed_mps: float,
                        vehicle: WingedCone = WingedCone()) -> float:
    """Fin δ with C_M(α, ω, δ) = 0 (ω̇ = 0 without M_gz). Exact: C_M is affine in δ."""
    return K.moment_trim_fin_rad(float(alpha_rad), float(omega_radps), float(speed_mps),
                                 vehicle.chord_m, vehicle.fin_moment_slope_per_rad)


def _check_finite(**values: float) -> None:
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ValueError(f'trim: {name} = {value!r} is not a finite number')


def trim_params(earth: str = 'flat', mass_scale: float = 1.0, inertia_scale: float = 1.0,
                vehicle: WingedCone = WingedCone()) -> K.PlantParams:
    """The plant parameters trim is solved with: no disturbance, fin limit ±90°."""
    return compile_plant(PlantConfig(mass_scale=mass_scale, inertia_scale=inertia_scale,
                                     earth=earth, fin_limit_deg=TRIM_FIN_LIMIT_DEG),
                         1.0, vehicle)


def trim_guess(params: K.PlantParams, altitude_m: float, speed_mps: float,
               flight_path_rad: float, vehicle: WingedCone = WingedCone()
               ) -> tuple[float, float]:
    """Newton's start: lift balances weight (flat-Earth g), then the moment trim at that α."""
    rho, _sound = density_and_speed_of_sound(altitude_m)
    q_s = dynamic_pressure_pa(rho, speed_mps) * vehicle.area_m2
    dcl = K.aero_partials(0.0, 0.0, speed_mps, vehicle.chord_m,
                          vehicle.fin_moment_slope_per_rad)[0]
    alpha0 = params.mass_kg * vehicle.g_mps2 * math.cos(flight_path_rad) / (q_s * dcl)
    return alpha0, moment_trim_fin_rad(alpha0, 0.0, speed_mps, vehicle)


def trim(altitude_m: float, speed_mps: float, flight_path_rad: float,
         vehicle: WingedCone = WingedCone(), earth: str = 'flat', mass_scale: float = 1.0,
         inertia_scale: float = 1.0) -> TrimPoint:
    """Trim (α, δ) at a flight condition (the Newton kernel).

    Raises ValueError (one line) for bad inputs, AtmosphereRangeError for an altitude outside
    the atmosphere, and ValueError when no trim with residuals below
    :data:`TRIM_RESIDUAL_TOLERANCE` exists within ±90 deg of fin.
    """
    _check_finite(altitude_m=altitude_m, speed_mps=speed_mps, flight_path_rad=flight_path_rad)
    if speed_mps <= 0.0:
        raise ValueError(f'trim: speed_mps = {speed_mps!r} must be positive')
    check_altitude(altitude_m)
    params = trim_params(earth, mass_scale, inertia_scale, vehicle)
    theta = float(flight_path_rad)
    alpha0, fin0 = trim_guess(params, altitude_m, speed_mps, theta, vehicle)
    alpha, fin, r_theta, r_omega, v_dot, _it, status = DK.trim_newton(
        params, float(altitude_m), float(speed_mps), theta, alpha0, fin0,
        TRIM_RESIDUAL_TOLERANCE, TRIM_MAX_ITERATIONS)
    if status != K.STATUS_OK or abs(fin) >= math.radians(TRIM_FIN_LIMIT_DEG):
        raise ValueError(f'trim: no trim at altitude {altitude_m:g} m, speed {speed_mps:g} m/s, '
                         f'flight path {math.degrees(theta):g} deg (residuals {r_theta:.3g} '
                         f'rad/s, {r_omega:.3g} rad/s^2, fin {math.degrees(fin):.3g} deg)')
    rho, sound = density_and_speed_of_sound(altitude_m)
    return TrimPoint(altitude_m=float(altitude_m), speed_mps=float(speed_mps),
                     flight_path_rad=theta, alpha_rad=alpha, fin_rad=fin,
                     pitch_rad=theta + alpha,
                     dynamic_pressure_pa=dynamic_pressure_pa(rho, speed_mps),
                     mach=speed_mps / sound, speed_dot_mps2=v_dot,
                     theta_dot_residual_radps=r_theta, omega_dot_residual_radps2=r_omega,
                     earth=earth, mass_scale=float(mass_scale),
                     inertia_scale=float(inertia_scale))
