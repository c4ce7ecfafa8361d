"""Small-perturbation coefficients a1..a7 of the paper's eqs. (3)-(6), analytic.

    Δφ̈ − a1 Δφ̇ − a2 Δα − a3 Δα̇ − a4 Δδ = M_gz/J_z          (4)
    Δθ̇ − a5 Δθ − a6 Δα = a7 Δδ                               (5)
    a1 = M_z^ω/J_z, a2 = M_z^α/J_z, a3 = M_z^α̇/J_z, a4 = M_z^δ/J_z,
    a5 = g sin θ / V, a6 = Y^α/(mV), a7 = Y^δ/(mV)

For the winged-cone fits a3 = 0 (the moment fit has no α̇ term) and a7 = 0 (the lift fit has no
fin term). With the spherical-Earth option a5 is the same partial ∂θ̇/∂θ|α, which becomes
(g − V²/r) sin θ / V. a4 = q̄ S c̄ c_e / J_z (:func:`fin_effectiveness_radps2`) is the ESO's
input gain b0 (eq. 15). A test checks every coefficient against central finite differences of
:func:`~hsv_plant.dynamics.state_derivative`.
"""
from __future__ import annotations

import dataclasses
import math

from hsv_plant import kernels as K
from hsv_plant.atmosphere import density_kgpm3
from hsv_plant.dynamics import PlantConfig, compile_plant, dynamic_pressure_pa
from hsv_plant.vehicle import WingedCone, aero_partials

__all__ = ['LinearCoefficients', 'linear_coefficients', 'fin_effectiveness_radps2']


@dataclasses.dataclass(frozen=True)
class LinearCoefficients:
    """a1..a7 of eqs. (4)-(5) at one flight condition."""

    a1: float   # M_z^ω / J_z            [1/s]   (pitch damping, negative)
    a2: float   # M_z^α / J_z            [1/s²]  (positive: statically unstable)
    a3: float   # M_z^α̇ / J_z            [1/s]   (0: no α̇ term in the fits)
    a4: float   # M_z^δ / J_z            [1/s²]  (fin effectiveness, the ESO's b0)
    a5: float   # g sin θ / V            [1/s]
    a6: float   # Y^α / (m V)            [1/s]
    a7: float   # Y^δ / (m V)            [1/s]   (0: no fin term in the lift fit)

    def as_tuple(self) -> tuple[float, ...]:
        return (self.a1, self.a2, self.a3, self.a4, self.a5, self.a6, self.a7)


def fin_effectiveness_radps2(qbar_pa: float, vehicle: WingedCone = WingedCone(),
                             inertia_kgm2: float | None = None) -> float:
    """a4 = q̄ S c̄ c_e / J_z (nominal J_z unless ``inertia_kgm2`` is given)."""
    inertia = vehicle.inertia_kgm2 if inertia_kgm2 is None else inertia_kgm2
    return (qbar_pa * vehicle.area_m2 * vehicle.chord_m
            * vehicle.fin_moment_slope_per_rad / inertia)


def linear_coefficients(altitude_m: float, speed_mps: float, flight_path_rad: float,
                        alpha_rad: float, omega_radps: float = 0.0,
                        vehicle: WingedCone = WingedCone(), earth: str = 'flat',
                        mass_scale: float = 1.0, inertia_scale: float = 1.0
                        ) -> LinearCoefficients:
    """a1..a7 at (h, V, θ, α, ω); m and J_z scaled as in the plant (nominal by default)."""
    p = compile_plant(PlantConfig(mass_scale=mass_scale, inertia_scale=inertia_scale,
                                  earth=earth), 1.0, vehicle)
    qbar = dynamic_pressure_pa(density_kgpm3(altitude_m), speed_mps)
    q_s = qbar * vehicle.area_m2
    q_s_c = q_s * vehicle.chord_m
    dcl_dalpha, dcm_dalpha, dcm_domega, dcm_dfin = aero_partials(alpha_rad, omega_radps,
                                                                 speed_mps, vehicle)
    _g, g_net = K.gravity_mps2(p, float(altitude_m), float(speed_mps))
    inertia = p.inertia_kgm2
    return LinearCoefficients(
        a1=q_s_c * dcm_domega / inertia,
        a2=q_s_c * dcm_dalpha / inertia,
        a3=0.0,
        a4=fin_effectiveness_radps2(qbar, vehicle, inertia),
        a5=g_net * math.sin(flight_path_rad) / speed_mps,
        a6=q_s * dcl_dalpha / (p.mass_kg * speed_mps),
        a7=0.0)
