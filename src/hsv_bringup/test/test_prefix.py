"""The design schedule of a scenario and the prefix property of runs (hsv_bringup, ROS-free).

Verifies: the schedule depends only on the nominal vehicle (the 'disturbed' scenario, mass ×1.2
and inertia ×0.8, gets the nominal design's a4 at the feature points, while its plant starts at
its own trim pitch 3.961°); the design schedule does not depend on the run's duration (20 s,
40 s and 150 s give identical b0 parameters); a 40 s run of the compiled loop is exactly the
first 4001 samples of the 150 s run (np.array_equal).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hsv_bringup.loop import trace_columns
from hsv_bringup.offline import run_trace
from hsv_bringup.scenario import load_scenario, node_configs
from hsv_testing.printed import DISTURBED_A4, assert_all_printed

# The plant's own trim pitch with mass ×1.2 (docs/figures/disturbed/metrics.json), printed
# with 3 decimals.
PLANT_PITCH_DEG = 3.961
PLANT_PITCH_ABS_TOL_DEG = 5e-4


def test_disturbed_schedule_is_the_nominal_design():
    cfgs = node_configs(load_scenario('disturbed'), 'adrc')
    a4 = cfgs.eso.b0.a4_radps2
    print('\ndisturbed b0 a4: ' + ', '.join(f'{v:.6f}' for v in a4))
    assert_all_printed(a4, DISTURBED_A4)
    assert cfgs.eso.b0.feature_times_s == (0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0)
    # The plant gets no b0 (the metric's f takes the observer's from its estimate).
    assert not hasattr(cfgs.plant, 'b0')
    # The plant starts at its own trim, not at the nominal one, given to it as its state.
    assert math.degrees(cfgs.initial_pitch_rad) == pytest.approx(PLANT_PITCH_DEG,
                                                                 abs=PLANT_PITCH_ABS_TOL_DEG)
    assert cfgs.trim_point.mass_scale == 1.2 and cfgs.trim_point.inertia_scale == 0.8
    assert cfgs.plant.initial.pitch_rad == cfgs.initial_pitch_rad
    assert cfgs.plant.initial.fin_rad == cfgs.trim_point.fin_rad
    assert cfgs.reference.initial_pitch_rad == cfgs.initial_pitch_rad
    # A nominal plant with the same design gets the same schedule.
    nominal = node_configs(load_scenario('disturbed', ['plant.mass_scale=1.0',
                                                       'plant.inertia_scale=1.0']), 'adrc')
    assert nominal.eso.b0 == cfgs.eso.b0
    assert nominal.initial_pitch_rad != cfgs.initial_pitch_rad


def test_design_schedule_does_not_depend_on_the_duration():
    b0 = [node_configs(load_scenario('disturbed', [f'duration_s={d}']), 'backstepping').eso.b0
          for d in (20, 40, 150)]
    assert b0[0] == b0[1] == b0[2]
    assert len(b0[0].feature_times_s) == 7


def test_a_shorter_run_is_exactly_the_prefix_of_a_longer_one():
    short = run_trace(load_scenario('disturbed', ['duration_s=40']), 'backstepping')
    full = run_trace(load_scenario('disturbed'), 'backstepping')
    assert short.failure is None and full.failure is None
    assert short.trace.shape[0] == 4001 and full.trace.shape[0] == 15_001
    assert np.array_equal(short.t_ns, full.t_ns[:4001])
    assert np.array_equal(short.trace, full.trace[:4001])
    # ... and a real closed-loop run: every sample has a fin command and the pitch moves.
    cols = trace_columns(())
    fin = full.trace[:, cols.index('fin_cmd_rad')]
    pitch = full.trace[:, cols.index('true.pitch_rad')]
    assert np.all(np.isfinite(fin)) and np.ptp(pitch[:4001]) > math.radians(1.0)
