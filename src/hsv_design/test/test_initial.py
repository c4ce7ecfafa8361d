"""hsv_design.initial: the scenario's initial condition and the plant state it gives at t = 0.

Verifies: a trimmed start is the plant's own trim (its mass and inertia), an equilibrium of the
plant it is handed to, and reuses a trim passed in; an untrimmed start takes α and δ as given;
what the plant node receives is data that round-trips through its parameters exactly; bad
values are one-line errors.
"""
from __future__ import annotations

import math

import pytest

from hsv_design.initial import InitialCondition, initial_state
from hsv_design.trim import TRIM_RESIDUAL_TOLERANCE, trim
from hsv_msgs_py.config import ConfigError, flatten, from_flat
from hsv_plant.dynamics import PlantConfig, state_derivative
from hsv_plant.simulator import InitialState, PlantSimulator

T_S = 0.01
# φ = θ + α of two radians() values: one rounding each.
INITIAL_ANGLE_ABS_TOL = 1e-15


def test_a_trimmed_start_is_the_plants_own_trim_and_an_equilibrium():
    cfg = PlantConfig(mass_scale=1.2, inertia_scale=0.8)
    ic = InitialCondition(flight_path_deg=-1.0)
    state, tp = initial_state(cfg, ic)
    assert tp == trim(33_528.0, 4590.0, math.radians(-1.0), mass_scale=1.2, inertia_scale=0.8)
    assert state == InitialState(speed_mps=4590.0, flight_path_rad=math.radians(-1.0),
                                 pitch_rate_radps=0.0, pitch_rad=tp.pitch_rad,
                                 altitude_m=33_528.0, fin_rad=tp.fin_rad)
    sim = PlantSimulator(cfg, T_S, state)
    d = state_derivative(0.0, sim.state, sim.sample().fin_applied_rad, sim.params)
    assert abs(d[1]) < TRIM_RESIDUAL_TOLERANCE and abs(d[2]) < TRIM_RESIDUAL_TOLERANCE
    again, same = initial_state(cfg, ic, trim_point=tp)
    assert again == state and same is tp


def test_an_untrimmed_start_takes_alpha_and_fin_as_given():
    ic = InitialCondition(trim=False, alpha_deg=4.0, fin_deg=-0.5, flight_path_deg=1.0)
    state, tp = initial_state(PlantConfig(), ic)
    assert tp is None
    assert state.pitch_rad == pytest.approx(math.radians(5.0), abs=INITIAL_ANGLE_ABS_TOL)
    assert state.pitch_rad - state.flight_path_rad == pytest.approx(math.radians(4.0),
                                                                    abs=INITIAL_ANGLE_ABS_TOL)
    assert state.fin_rad == math.radians(-0.5) and state.pitch_rate_radps == 0.0


def test_the_plant_receives_the_state_exactly_through_its_parameters():
    state, _ = initial_state(PlantConfig(mass_scale=0.9), InitialCondition())
    assert from_flat(InitialState, flatten(state)) == state


def test_bad_initial_conditions_are_one_line_errors():
    with pytest.raises(ConfigError, match='200000') as info:
        InitialCondition(altitude_m=200_000.0)
    assert '\n' not in str(info.value)
    with pytest.raises(ValueError, match='no trim at altitude 80000'):
        initial_state(PlantConfig(), InitialCondition(altitude_m=80_000.0))
