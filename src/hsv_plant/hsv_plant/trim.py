"""Trim of the pitch-plane model: with ω = 0, solve θ̇ = 0 and ω̇ = 0 of eq. (1) for (α, δ).

V̇ is not trimmed (thrust is 0: the glide decelerates at about 1.6 m/s² at the design point) and
M_gz is left out. The residuals are evaluated with the plant's own
:func:`~hsv_plant.dynamics.state_derivative`, so trim and simulation share one set of equations.
"""
from __future__ import annotations

import dataclasses
import math

import scipy.optimize

from hsv_plant.atmosphere import density_and_speed_of_sound
from hsv_plant.dynamics import PlantConfig, PlantParameters, dynamic_pressure_pa, state_derivative
from hsv_plant.vehicle import WingedCone, aero_coefficients, aero_partials

__all__ = ['TrimPoint', 'trim', 'moment_trim_fin_rad', 'TRIM_RESIDUAL_TOLERANCE']

TRIM_RESIDUAL_TOLERANCE = 1e-9   # |θ̇| [rad/s] and |ω̇| [rad/s²] accepted as trimmed
_TRIM_FIN_LIMIT_DEG = 90.0       # trim searches the whole fin range, not the plant's limit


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
    c_moment = aero_coefficients(alpha_rad, 0.0, omega_radps, speed_mps, vehicle)[2]
    return -c_moment / aero_partials(alpha_rad, omega_radps, speed_mps, vehicle)[3]


def _check_finite(**values: float) -> None:
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ValueError(f'trim: {name} = {value!r} is not a finite number')


def trim(altitude_m: float, speed_mps: float, flight_path_rad: float,
         vehicle: WingedCone = WingedCone(), earth: str = 'flat', mass_scale: float = 1.0,
         inertia_scale: float = 1.0) -> TrimPoint:
    """Trim (α, δ) at a flight condition with scipy.optimize.root (hybr, xtol 1e-15).

    Raises ValueError (one line) for bad inputs, AtmosphereRangeError for an altitude outside
    the atmosphere, and ValueError when no trim with residuals below
    :data:`TRIM_RESIDUAL_TOLERANCE` exists within ±90 deg of fin.
    """
    _check_finite(altitude_m=altitude_m, speed_mps=speed_mps, flight_path_rad=flight_path_rad)
    if speed_mps <= 0.0:
        raise ValueError(f'trim: speed_mps = {speed_mps!r} must be positive')
    rho, sound = density_and_speed_of_sound(altitude_m)       # range check first
    config = PlantConfig(mass_scale=mass_scale, inertia_scale=inertia_scale, earth=earth,
                         fin_limit_deg=_TRIM_FIN_LIMIT_DEG)
    params = PlantParameters.from_config(config, vehicle)
    theta = flight_path_rad

    def derivative(x):
        alpha, fin = x
        return state_derivative(0.0, (speed_mps, theta, 0.0, theta + alpha, altitude_m), fin,
                                params)

    def residual(x):
        d = derivative(x)
        return [d[1], d[2]]

    # Initial guess: lift balances weight, then the moment trim at that α.
    q_s = dynamic_pressure_pa(rho, speed_mps) * vehicle.area_m2
    dcl = aero_partials(0.0, 0.0, speed_mps, vehicle)[0]
    alpha0 = params.mass_kg * vehicle.g_mps2 * math.cos(theta) / (q_s * dcl)
    fin0 = moment_trim_fin_rad(alpha0, 0.0, speed_mps, vehicle)
    sol = scipy.optimize.root(residual, [alpha0, fin0], method='hybr',
                              options={'xtol': 1e-15})
    alpha, fin = (float(v) for v in sol.x)
    d = derivative((alpha, fin))
    if (abs(d[1]) > TRIM_RESIDUAL_TOLERANCE or abs(d[2]) > TRIM_RESIDUAL_TOLERANCE
            or abs(fin) >= math.radians(_TRIM_FIN_LIMIT_DEG)):
        raise ValueError(f'trim: no trim at altitude {altitude_m:g} m, speed {speed_mps:g} m/s, '
                         f'flight path {math.degrees(theta):g} deg ({sol.message.strip()}; '
                         f'residuals {d[1]:.3g} rad/s, {d[2]:.3g} rad/s^2)')
    return TrimPoint(altitude_m=float(altitude_m), speed_mps=float(speed_mps),
                     flight_path_rad=float(theta), alpha_rad=alpha, fin_rad=fin,
                     pitch_rad=theta + alpha,
                     dynamic_pressure_pa=dynamic_pressure_pa(rho, speed_mps),
                     mach=speed_mps / sound, speed_dot_mps2=d[0],
                     theta_dot_residual_radps=d[1], omega_dot_residual_radps2=d[2],
                     earth=earth, mass_scale=float(mass_scale),
                     inertia_scale=float(inertia_scale))
