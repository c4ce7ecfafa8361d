"""Winged-cone generic hypersonic vehicle: constants and pitch-plane aerodynamic fits.

Data: NASA TM-102610 (Shaughnessy et al. 1990) in the curve-fit form of Wang & Stengel (JGCD
2000) and Xu, Mirmirani & Ioannou (JGCD 2004, the paper's reference [12]); see
``shared/reference/hsv-model.md``. The fits give the coefficients of the paper's eq. (2):

    X = q̄ S C_D (drag),   Y = q̄ S C_L (lift),   M_z = q̄ S c̄ C_M,   q̄ = ½ ρ V²

Angles in rad, rates in rad/s, speeds in m/s. Positive fin gives a nose-up moment.
The linear static moment term is +0.036617 (public copies printing −0.036617 are a typo).
The fits are local to Mach 15 / 33.5 km: :func:`validity_violations` names the bounds of the
box (α ∈ [−3, 8] deg, Mach 12–17, h 28–42 km) a condition is outside of.
"""
from __future__ import annotations

import dataclasses
import math

__all__ = ['WingedCone', 'aero_coefficients', 'aero_partials', 'validity_violations',
           'SLUG_KG', 'FT_M', 'FIT_ALPHA_RANGE_RAD', 'FIT_MACH_RANGE', 'FIT_ALTITUDE_RANGE_M']

SLUG_KG = 14.5939029        # kg per slug
FT_M = 0.3048               # m per ft

# Box in which the curve fits are trusted (the note's "keep scenarios inside").
FIT_ALPHA_RANGE_RAD = (math.radians(-3.0), math.radians(8.0))
FIT_MACH_RANGE = (12.0, 17.0)
FIT_ALTITUDE_RANGE_M = (28_000.0, 42_000.0)


@dataclasses.dataclass(frozen=True, slots=True)
class WingedCone:
    """Winged-cone constants in SI (originals in English units converted once, here)."""

    mass_kg: float = 9375.0 * SLUG_KG                        # 136 817.84 kg (9375 slug)
    inertia_kgm2: float = 7.0e6 * SLUG_KG * FT_M ** 2         # J_z = I_yy, 7.0e6 slug ft^2
    area_m2: float = 3603.0 * FT_M ** 2                       # S, 3603 ft^2
    chord_m: float = 80.0 * FT_M                              # c̄, 80 ft
    fin_moment_slope_per_rad: float = 0.0292                  # c_e
    g_mps2: float = 9.80665                                   # flat Earth, paper's eq. (1)
    earth_radius_m: float = 20_903_500.0 * FT_M               # R_E (spherical option)
    mu_m3ps2: float = 3.986004e14                             # μ (spherical option)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'WingedCone.{f.name} = {value!r} must be a positive number')


def aero_coefficients(alpha_rad: float, fin_rad: float, omega_radps: float, speed_mps: float,
                      vehicle: WingedCone) -> tuple[float, float, float]:
    """(C_L, C_D, C_M) of the winged-cone fits, the coefficients of the paper's eq. (2).

    ``fin_rad`` is the applied (already limited) fin deflection δ.
    """
    a = alpha_rad
    c_lift = 0.6203 * a
    c_drag = (0.6450 * a + 0.0043378) * a + 0.003772
    c_moment = ((-0.035 * a + 0.036617) * a + 5.3261e-6                     # static
                + vehicle.chord_m / (2.0 * speed_mps) * omega_radps
                * ((-6.796 * a + 0.3015) * a - 0.2289)                      # pitch damping
                + vehicle.fin_moment_slope_per_rad * (fin_rad - a))        # fin
    return c_lift, c_drag, c_moment


def aero_partials(alpha_rad: float, omega_radps: float, speed_mps: float,
                  vehicle: WingedCone) -> tuple[float, float, float, float]:
    """Analytic partials of the fits above: (∂C_L/∂α, ∂C_M/∂α, ∂C_M/∂ω, ∂C_M/∂δ).

    Kept beside :func:`aero_coefficients` so a change of the fits changes both; a test checks
    them against finite differences of :func:`aero_coefficients`.
    """
    a = alpha_rad
    damping_factor = vehicle.chord_m / (2.0 * speed_mps)
    c_e = vehicle.fin_moment_slope_per_rad
    dcl_dalpha = 0.6203
    dcm_dalpha = (-0.070 * a + 0.036617
                  + damping_factor * omega_radps * (-13.592 * a + 0.3015)
                  - c_e)
    dcm_domega = damping_factor * ((-6.796 * a + 0.3015) * a - 0.2289)
    return dcl_dalpha, dcm_dalpha, dcm_domega, c_e


def validity_violations(alpha_rad: float, mach: float, altitude_m: float) -> tuple[str, ...]:
    """Names of the fit-box bounds the condition violates, e.g. ``('Mach 11.8 < 12',)``."""
    out = []
    lo, hi = FIT_ALPHA_RANGE_RAD
    if not lo <= alpha_rad <= hi:
        out.append(f'alpha {math.degrees(alpha_rad):.3f} deg outside '
                   f'[{math.degrees(lo):g}, {math.degrees(hi):g}] deg')
    lo, hi = FIT_MACH_RANGE
    if not lo <= mach <= hi:
        out.append(f'Mach {mach:.3f} outside [{lo:g}, {hi:g}]')
    lo, hi = FIT_ALTITUDE_RANGE_M
    if not lo <= altitude_m <= hi:
        out.append(f'altitude {altitude_m:.1f} m outside [{lo:g}, {hi:g}] m')
    return tuple(out)
