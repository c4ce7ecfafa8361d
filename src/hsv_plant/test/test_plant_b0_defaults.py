"""hsv_msgs_py.b0's defaults are the values the plant computes: a4 at the design point and
S c̄ c_e / J_z of the nominal vehicle (the shared package cannot import the plant; this test
lives with the plant)."""
from __future__ import annotations

import pytest

from hsv_msgs_py import kernels as K
from hsv_msgs_py.b0 import DESIGN_POINT_A4_RADPS2, NOMINAL_A4_PER_PA, B0Config, compile_b0

A4_DECIMALS = 6             # DESIGN_POINT_A4_RADPS2 is a4 at the design point to 6 decimals
A4_PER_PA_REL_TOL = 1e-12


def test_b0_config_defaults_equal_the_plant_values():
    from hsv_plant.linearize import fin_effectiveness_radps2, linear_coefficients
    from hsv_plant.trim import trim
    from hsv_plant.vehicle import WingedCone

    tp = trim(33_528.0, 4590.0, 0.0)
    a4 = linear_coefficients(33_528.0, 4590.0, 0.0, tp.alpha_rad).a4
    assert round(a4, A4_DECIMALS) == DESIGN_POINT_A4_RADPS2
    v = WingedCone()
    per_pa = v.area_m2 * v.chord_m * v.fin_moment_slope_per_rad / v.inertia_kgm2
    assert pytest.approx(per_pa, rel=A4_PER_PA_REL_TOL) == NOMINAL_A4_PER_PA
    assert pytest.approx(fin_effectiveness_radps2(1.0),
                                              rel=A4_PER_PA_REL_TOL) == NOMINAL_A4_PER_PA
    cfg = B0Config()
    assert (cfg.source, cfg.feature_times_s, cfg.a4_radps2, cfg.live_gain_per_pa) == (
        'schedule', (0.0,), (DESIGN_POINT_A4_RADPS2,), NOMINAL_A4_PER_PA)
    # A default B0Config is the constant design-point a4 at every time.
    table = compile_b0(cfg)
    for t in (0.0, 77.0, 1e4):
        assert K.b0_radps2(table, t, 0.0) == DESIGN_POINT_A4_RADPS2
