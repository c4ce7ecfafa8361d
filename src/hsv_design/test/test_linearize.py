"""hsv_design.linearize: the small-perturbation coefficients a1..a7 of eqs. (3)-(6).

Verifies: a1..a7 against central finite differences of the plant's nonlinear derivative (flat
and spherical Earth, with and without pitch rate, scaled mass and inertia), and a4 against
q̄ S c̄ c_e / J_z by hand and the note's check value at the design point; a1 < 0 < a2 there.
"""
from __future__ import annotations

import math

import pytest

from hsv_design.linearize import fin_effectiveness_radps2, linear_coefficients
from hsv_design.trim import trim
from hsv_plant.dynamics import PlantConfig, compile_plant, state_derivative
from hsv_plant.vehicle import WingedCone
from hsv_testing.printed import assert_printed

VEHICLE = WingedCone()
FD_REL_TOL = 1e-6                 # central differences, truncation ~h^2, roundoff ~eps/h
FD_ABS_TOL = 1e-10
# a4 = q̄ S c̄ c_e / J_z computed by hand vs the module: rounding only.
A4_REL_TOL = 1e-14


@pytest.mark.parametrize('earth', ['flat', 'spherical'])
@pytest.mark.parametrize('omega', [0.0, 0.03])
def test_linear_coefficients_match_central_differences(earth, omega):
    speed, theta, h, alpha, fin = 4500.0, math.radians(2.0), 34_000.0, math.radians(4.0), -0.01
    params = compile_plant(PlantConfig(earth=earth, mass_scale=1.1, inertia_scale=0.9))
    coeffs = linear_coefficients(h, speed, theta, alpha, omega, earth=earth, mass_scale=1.1,
                                 inertia_scale=0.9)

    def f(d_theta=0.0, d_alpha=0.0, d_omega=0.0, d_fin=0.0):
        th = theta + d_theta
        return state_derivative(0.0, (speed, th, omega + d_omega, th + alpha + d_alpha, h),
                                fin + d_fin, params)

    def central(index, key, step):
        return (f(**{key: step})[index] - f(**{key: -step})[index]) / (2 * step)

    expected = {'a1': central(2, 'd_omega', 1e-4), 'a2': central(2, 'd_alpha', 1e-6),
                'a4': central(2, 'd_fin', 1e-6), 'a5': central(1, 'd_theta', 1e-6),
                'a6': central(1, 'd_alpha', 1e-6), 'a7': central(1, 'd_fin', 1e-6)}
    for name, value in expected.items():
        assert getattr(coeffs, name) == pytest.approx(value, rel=FD_REL_TOL, abs=FD_ABS_TOL), name
    assert coeffs.a3 == 0.0 and coeffs.a7 == 0.0
    assert coeffs.a5 != 0.0                   # θ = 2 deg: the gravity term is exercised


def test_a4_is_qbar_s_cbar_ce_over_jz_and_matches_the_note():
    tp = trim(33_528.0, 4590.0, 0.0)
    coeffs = linear_coefficients(tp.altitude_m, tp.speed_mps, 0.0, tp.alpha_rad)
    analytic = (tp.dynamic_pressure_pa * VEHICLE.area_m2 * VEHICLE.chord_m
                * VEHICLE.fin_moment_slope_per_rad / VEHICLE.inertia_kgm2)
    assert coeffs.a4 == pytest.approx(analytic, rel=A4_REL_TOL)
    assert fin_effectiveness_radps2(tp.dynamic_pressure_pa) == pytest.approx(analytic,
                                                                             rel=A4_REL_TOL)
    assert_printed(coeffs.a4, '2.8166')
    assert coeffs.a1 < 0.0 < coeffs.a2            # damped, statically unstable at the trim
    assert_printed(coeffs.a2, '0.326')            # README: a2 = +0.326 1/s²
