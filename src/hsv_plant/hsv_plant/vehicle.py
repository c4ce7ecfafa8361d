"""Winged-cone generic hypersonic vehicle: constants and pitch-plane aerodynamic fits.

Data: NASA TM-102610 (Shaughnessy et al. 1990) in the curve-fit form of Wang & Stengel (JGCD
2000) and Xu, Mirmirani & Ioannou (JGCD 2004, the paper's reference [12]); see docs/model.md.
The fits give the coefficients of the paper's eq. (2) (the equations are the kernels
:func:`hsv_plant.kernels.aero_coefficients` and :func:`~hsv_plant.kernels.aero_partials`):

    X = q̄ S C_D (drag),   Y = q̄ S C_L (lift),   M_z = q̄ S c̄ C_M,   q̄ = ½ ρ V²

Angles in rad, rates in rad/s, speeds in m/s. Positive fin gives a nose-up moment.
The linear static moment term is +0.036617 (public copies printing −0.036617 are a typo).
The fits are local to Mach 15 / 33.5 km: :func:`validity_violations` names the bounds of the
box (α ∈ [−3, 8] deg, Mach 12–17, h 28–42 km) a condition is outside of.
"""
from __future__ import annotations

import dataclasses
import math

from hsv_plant import kernels as K

__all__ = ['WingedCone', 'aero_coefficients', 'aero_partials', 'validity_violations',
           'validity_text', 'SLUG_KG', 'FT_M', 'FIT_ALPHA_RANGE_RAD', 'FIT_MACH_RANGE',
           'FIT_ALTITUDE_RANGE_M', 'FIT_BOX', 'BOX_NAMES']

SLUG_KG = 14.5939029        # kg per slug
FT_M = 0.3048               # m per ft

# Box in which the curve fits are trusted (docs/model.md, "Fit-validity box").
FIT_ALPHA_RANGE_RAD = (math.radians(-3.0), math.radians(8.0))
FIT_MACH_RANGE = (12.0, 17.0)
FIT_ALTITUDE_RANGE_M = (28_000.0, 42_000.0)
FIT_BOX = FIT_ALPHA_RANGE_RAD + FIT_MACH_RANGE + FIT_ALTITUDE_RANGE_M   # kernels.validity_mask
BOX_NAMES = ((K.BOX_ALPHA, 'alpha'), (K.BOX_MACH, 'Mach'), (K.BOX_ALTITUDE, 'altitude'))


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
                      vehicle: WingedCone = WingedCone()) -> tuple[float, float, float]:
    """(C_L, C_D, C_M) of the winged-cone fits (eq. 2); ``fin_rad`` is the applied fin."""
    return K.aero_coefficients(float(alpha_rad), float(fin_rad), float(omega_radps),
                               float(speed_mps), vehicle.chord_m,
                               vehicle.fin_moment_slope_per_rad)


def aero_partials(alpha_rad: float, omega_radps: float, speed_mps: float,
                  vehicle: WingedCone = WingedCone()) -> tuple[float, float, float, float]:
    """Analytic partials (∂C_L/∂α, ∂C_M/∂α, ∂C_M/∂ω, ∂C_M/∂δ) of the fits (a test checks them
    against finite differences of :func:`aero_coefficients`)."""
    return K.aero_partials(float(alpha_rad), float(omega_radps), float(speed_mps),
                           vehicle.chord_m, vehicle.fin_moment_slope_per_rad)


def validity_text(name: str, alpha_rad: float, mach: float, altitude_m: float) -> str:
    """How one quantity ('alpha', 'Mach' or 'altitude') leaves the box, e.g. 'Mach 11.8
    outside [12, 17]'."""
    if name == 'alpha':
        lo, hi = FIT_ALPHA_RANGE_RAD
        return (f'alpha {math.degrees(alpha_rad):.3f} deg outside '
                f'[{math.degrees(lo):g}, {math.degrees(hi):g}] deg')
    if name == 'Mach':
        return f'Mach {mach:.3f} outside [{FIT_MACH_RANGE[0]:g}, {FIT_MACH_RANGE[1]:g}]'
    return (f'altitude {altitude_m:.1f} m outside [{FIT_ALTITUDE_RANGE_M[0]:g}, '
            f'{FIT_ALTITUDE_RANGE_M[1]:g}] m')


def validity_violations(alpha_rad: float, mach: float, altitude_m: float) -> tuple[str, ...]:
    """Texts of the fit-box bounds the condition violates (the kernel's bitmask)."""
    mask = K.validity_mask(float(alpha_rad), float(mach), float(altitude_m), FIT_BOX)
    return tuple(validity_text(name, alpha_rad, mach, altitude_m)
                 for bit, name in BOX_NAMES if mask & bit)
