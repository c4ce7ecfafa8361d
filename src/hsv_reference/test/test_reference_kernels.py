"""The reference's compiled kernel (hsv_reference.kernels) against its plain-Python ``.py_func``.

Verifies: every kernel of the module has cases here, and each compiled kernel returns exactly
what its ``.py_func`` returns for all three kinds of profile: reentry (T_r = 10 s and 1 s,
with and without sine_ramp, before, inside and after every blend, at the breakpoints, at and
after the sine's start), waypoints (before the first, one waypoint, during and after moves,
exactly at a waypoint, moves that touch) and csv (before, at and between knots, after); the
cosine blend at and beyond its ends; and that reference_sample picks the kind's shape.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hsv_reference import kernels as K
from hsv_reference.profiles import csv_profile, reentry_profile, waypoint_profile
from hsv_testing.kernels import assert_compiled_equals_py_func
from hsv_testing.kernels import kernels_of as _kernels

# No fastmath: a compiled kernel performs the same IEEE operations in the same order as its
# .py_func, so the two agree bit for bit (hsv_msgs_py.kernels docstring); the brief's bound is
# 1e-12, exact equality holds and is what is asserted.
KERNEL_TOL = 0.0
PHI0_RAD = math.radians(3.301)
NAN, INF = math.nan, math.inf


# -- compiled vs plain Python ----------------------------------------------------------------


# -- inputs ------------------------------------------------------------------------------------

def _reentry_times(transition_s):
    ends = [b for t0 in (20.0, 60.0, 100.0) for b in (t0, t0 + transition_s)] + [120.0]
    near = [b + d for b in ends for d in (-1e-9, 0.0, 1e-9)]
    inside = [t0 + f * transition_s for t0 in (20.0, 60.0, 100.0, 120.0)
              for f in (0.01, 0.25, 0.5, 0.99)]
    return ([-5.0, 0.0, 10.0, 40.0, 80.0, 115.0, 123.75, 135.0, 150.0, 1e4] + near + inside
            + list(np.random.default_rng(1).uniform(-5.0, 160.0, 50)))


def _profiles(tmp_path):
    times = np.array([0.0, 0.7, 1.5, 3.0, 3.2, 5.0, 9.0])
    pitch_deg = 3.0 + np.sin(times)
    path = tmp_path / 'ref.csv'
    path.write_text('time_s,pitch_deg\n' + ''.join(f'{float(t)!r},{float(p)!r}\n'
                                                   for t, p in zip(times, pitch_deg)))
    csv_times = ([-1.0, 0.0, 9.0, 12.0] + [float(t) + d for t in times for d in (-1e-9, 0.0, 1e-9)]
                 + list(np.linspace(0.0, 9.0, 37)))
    wp = [(0.0, PHI0_RAD), (20.0, PHI0_RAD + 0.05), (60.0, PHI0_RAD - 0.03), (100.0, PHI0_RAD)]
    touching = [(5.0, 0.01), (12.0, -0.02), (19.5, 0.04), (27.0, 0.04), (40.0, 0.0)]
    wp_times = [-10.0, 0.0, 5.0, 20.0, 20.0 + 1e-9, 25.0, 30.0, 59.999, 60.0, 65.0, 100.0,
                105.0, 110.0, 200.0]
    return {
        'reentry, T_r 10 s': (reentry_profile(PHI0_RAD, 10.0), _reentry_times(10.0)),
        'reentry, T_r 1 s': (reentry_profile(PHI0_RAD, 1.0), _reentry_times(1.0)),
        'reentry, T_r 10 s, sine ramp': (reentry_profile(PHI0_RAD, 10.0, True),
                                         _reentry_times(10.0)),
        'reentry, T_r 1 s, sine ramp': (reentry_profile(PHI0_RAD, 1.0, True),
                                        _reentry_times(1.0)),
        'waypoints': (waypoint_profile(wp, 10.0), wp_times),
        'waypoints, touching moves': (waypoint_profile(touching, 7.5),
                                      list(np.linspace(0.0, 50.0, 201)) + [19.5, 27.0, 34.5]),
        'one waypoint': (waypoint_profile([(5.0, 0.03)], 10.0), [-1.0, 5.0, 50.0]),
        'csv': (csv_profile(path), csv_times),
    }


def _kind_cases(kind):
    def build(tmp_path):
        return [(f'{name}, t = {t!r}', (prof.params, float(t)), None)
                for name, (prof, times) in _profiles(tmp_path).items()
                if kind is None or prof.params.kind == kind for t in times]
    return build


def _blend_cases(tmp_path):
    return [(f'x = {x!r}, T = {big_t!r}', (x, big_t), None)
            for big_t in (10.0, 1.0, 7.5) for x in (-1.0, 0.0, 1e-12, 0.3, 0.5 * big_t,
                                                    big_t - 1e-9, big_t, big_t + 1.0, INF)]


CASES = {
    'cosine_blend': _blend_cases,
    '_reentry': _kind_cases(K.REF_REENTRY),
    '_waypoints': _kind_cases(K.REF_WAYPOINTS),
    '_spline': _kind_cases(K.REF_CSV),
    'reference_sample': _kind_cases(None),
}


def test_every_kernel_has_cases():
    assert _kernels(K) == set(CASES)


@pytest.mark.parametrize('name', sorted(CASES))
def test_compiled_kernel_equals_py_func(name, tmp_path):
    inputs = CASES[name](tmp_path)
    worst = assert_compiled_equals_py_func(K, name, inputs, KERNEL_TOL)
    print(f'\n{name}: largest compiled vs py_func difference {worst!r} ({len(inputs)} inputs)')


def test_reference_sample_dispatches_on_the_kind(tmp_path):
    shapes = {K.REF_REENTRY: K._reentry, K.REF_WAYPOINTS: K._waypoints, K.REF_CSV: K._spline}
    kinds = set()
    for prof, times in _profiles(tmp_path).values():
        kinds.add(prof.params.kind)
        for t in times:
            assert K.reference_sample(prof.params, float(t)) == shapes[prof.params.kind](
                prof.params, float(t))
    assert kinds == set(shapes)


def test_cosine_blend_ends():
    assert K.cosine_blend(0.0, 10.0) == (0.0, 0.0, 0.0)
    assert K.cosine_blend(-INF, 10.0) == (0.0, 0.0, 0.0)
    assert K.cosine_blend(10.0, 10.0) == K.cosine_blend(INF, 10.0) == (1.0, 0.0, 0.0)


