"""The design point's check values (hsv_design.schedule): a4 at the default design point and
S c̄ c_e / J_z of the nominal vehicle are what the design computes, and what the default
design hands the observer as data (the contract's B0Config has no vehicle numbers of its own).
"""
from __future__ import annotations

import pytest

from hsv_design.linearize import fin_effectiveness_radps2, linear_coefficients
from hsv_design.schedule import (
    DESIGN_POINT_A4_RADPS2,
    NOMINAL_A4_PER_PA,
    DesignConfig,
    DesignSchedule,
)
from hsv_design.trim import trim
from hsv_msgs_py import kernels as K
from hsv_msgs_py.b0 import compile_b0
from hsv_plant.vehicle import WingedCone
from hsv_reference.profiles import ReferenceConfig, make_profile

A4_DECIMALS = 6             # DESIGN_POINT_A4_RADPS2 is a4 at the design point to 6 decimals
A4_PER_PA_REL_TOL = 1e-12   # NOMINAL_A4_PER_PA is S c̄ c_e / J_z as a 17-digit literal


def test_design_point_values_are_what_the_design_computes():
    tp = trim(33_528.0, 4590.0, 0.0)
    a4 = linear_coefficients(33_528.0, 4590.0, 0.0, tp.alpha_rad).a4
    assert round(a4, A4_DECIMALS) == DESIGN_POINT_A4_RADPS2
    v = WingedCone()
    per_pa = v.area_m2 * v.chord_m * v.fin_moment_slope_per_rad / v.inertia_kgm2
    assert pytest.approx(per_pa, rel=A4_PER_PA_REL_TOL) == NOMINAL_A4_PER_PA
    assert pytest.approx(fin_effectiveness_radps2(1.0),
                         rel=A4_PER_PA_REL_TOL) == NOMINAL_A4_PER_PA


def test_the_default_design_gives_the_observer_these_values_as_data():
    design = DesignConfig()
    profile = make_profile(ReferenceConfig(), DesignSchedule.nominal_trim(design).pitch_rad)
    cfg = DesignSchedule(design, profile.params).b0_config()
    assert cfg.source == 'schedule' and cfg.feature_times_s[0] == 0.0
    assert round(cfg.a4_radps2[0], A4_DECIMALS) == DESIGN_POINT_A4_RADPS2
    assert pytest.approx(cfg.live_gain_per_pa, rel=A4_PER_PA_REL_TOL) == NOMINAL_A4_PER_PA
    table = compile_b0(cfg)
    assert round(K.b0_radps2(table, 0.0, 0.0), A4_DECIMALS) == DESIGN_POINT_A4_RADPS2
