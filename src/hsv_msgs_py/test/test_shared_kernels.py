"""The kernels several packages share (hsv_msgs_py.kernels) and the b0 parameters (hsv_msgs_py.b0).

Verifies: every compiled kernel of hsv_msgs_py.kernels equals its plain-Python ``.py_func`` bit
for bit (representative and edge inputs), seconds (topics.seconds compiled) included;
interp_clamped has numpy.interp's semantics (constant outside, exact at the knots, one knot =
constant) and values; b0_radps2 in schedule and live mode; the kernel decorator refuses
fastmath; B0Config validation and compile_b0 (that its defaults are the plant's values is
checked in hsv_plant's tests: hsv_msgs_py cannot depend on hsv_plant).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hsv_msgs_py import kernels as K
from hsv_msgs_py import topics as T
from hsv_msgs_py.b0 import B0Config, compile_b0
from hsv_msgs_py.config import ConfigError, flatten, from_flat
from hsv_msgs_py.kernels import B0_LIVE, B0_SCHEDULE, B0Table, as_float_array
from hsv_testing.kernels import assert_compiled_equals_py_func
from hsv_testing.kernels import kernels_of as _kernels

# No fastmath: a compiled kernel performs the same IEEE operations in the same order as its
# .py_func, so the two agree bit for bit (hsv_msgs_py.kernels docstring); the brief's bound is
# 1e-12, exact equality holds and is what is asserted.
KERNEL_TOL = 0.0
# interp_clamped computes ys[lo] + w (ys[hi] − ys[lo]) with w = (x − xs[lo]) / Δx, numpy.interp
# slope · (x − xs[lo]) + ys[lo]: a different order of the same few operations, a few ulps apart.
NUMPY_INTERP_REL_TOL = 1e-14
# A gain per pascal of q̄ of the order of the winged cone's S c̄ c_e / J_z [1/(s² Pa)]: any
# positive number will do, the contract carries no vehicle number of its own.
GAIN_PER_PA = 2.5e-05


# -- compiled vs plain Python ----------------------------------------------------------------


def _schedule(times, values) -> B0Table:
    return B0Table(B0_SCHEDULE, as_float_array(times), as_float_array(values), 0.0)


TIMES = as_float_array([0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0])
VALUES = as_float_array([2.816581, 2.440023, 2.070318, 1.736571, 1.456945, 2.091249, 3.310077])
ONE_KNOT = (as_float_array([10.0]), as_float_array([4.0]))
PROBES = [-1e9, -5.0, 0.0, 1e-12, 17.3, 35.0, 40.0, 44.999999, 45.0, 87.5, 149.9, 150.0, 150.1,
          1e9, math.inf, -math.inf]

CASES = {
    'interp_clamped': (
        [(f'table at t = {t!r}', (t, TIMES, VALUES)) for t in PROBES]
        + [(f'one knot at t = {t!r}', (t, *ONE_KNOT)) for t in (-3.0, 10.0, 99.0)]
        + [('NaN time', (math.nan, TIMES, VALUES))]),
    'b0_radps2': (
        [(f'schedule at t = {t!r}', (_schedule(TIMES, VALUES), t, 5.0e4)) for t in PROBES]
        + [(f'live at q = {q!r}', (B0Table(B0_LIVE, as_float_array([0.0]), as_float_array([0.0]),
                                           GAIN_PER_PA), 12.0, q))
           for q in (0.0, 112_160.4, 5.0e4, -1.0, math.nan)]),
}


def test_every_kernel_has_cases():
    assert _kernels(K) == set(CASES)


@pytest.mark.parametrize('name', sorted(CASES))
def test_compiled_kernel_equals_py_func(name):
    inputs = CASES[name]
    worst = assert_compiled_equals_py_func(K, name, inputs, KERNEL_TOL)
    print(f'\n{name}: largest compiled vs py_func difference {worst!r} ({len(inputs)} inputs)')


def test_decorator_refuses_fastmath():
    with pytest.raises(ValueError, match='fastmath'):
        K.njit(fastmath=True)


def test_seconds_kernel_is_the_contracts_conversion_compiled():
    """K.seconds is topics.seconds compiled (one definition): the same float for every stamp of
    a 150 s run at 100 Hz and 200 Hz and for stamps near 2^53 ns, compiled or not."""
    assert K.seconds.py_func is T.seconds
    for period_ns in (10_000_000, 5_000_000):
        stamps = [k * period_ns for k in range(15_001)]
        assert [K.seconds(t) for t in stamps] == [T.seconds(t) for t in stamps]
    big = [2 ** 53 - 1, 2 ** 52 + 12_345, 10 ** 15 + 7]
    assert [K.seconds(t) for t in big] == [t / 1e9 for t in big]


# -- interp_clamped --------------------------------------------------------------------------

def test_interp_clamped_is_numpy_interp():
    rng = np.random.default_rng(20_250_101)
    knots = np.cumsum(rng.uniform(0.1, 3.0, 40))
    values = rng.normal(size=40)
    xs, ys = as_float_array(knots), as_float_array(values)
    probes = np.concatenate([rng.uniform(knots[0] - 5, knots[-1] + 5, 2000), knots])
    worst = 0.0
    for x in probes:
        got, want = K.interp_clamped(float(x), xs, ys), float(np.interp(x, knots, values))
        worst = max(worst, abs(got - want) / max(1.0, abs(want)))
    print(f'\ninterp_clamped vs numpy.interp: largest difference {worst:.2e}')
    assert worst <= NUMPY_INTERP_REL_TOL
    for x, y in zip(knots, values):               # exact at the knots
        assert K.interp_clamped(float(x), xs, ys) == y
    assert K.interp_clamped(-1e6, xs, ys) == values[0]
    assert K.interp_clamped(1e6, xs, ys) == values[-1]


def test_interp_clamped_constant_outside_and_with_one_knot():
    assert K.interp_clamped(-5.0, TIMES, VALUES) == VALUES[0]
    assert K.interp_clamped(500.0, TIMES, VALUES) == VALUES[-1]
    assert K.interp_clamped(40.0, TIMES, VALUES) == pytest.approx(
        0.5 * (VALUES[1] + VALUES[2]), rel=NUMPY_INTERP_REL_TOL)
    for t in (-3.0, 10.0, 99.0):
        assert K.interp_clamped(t, *ONE_KNOT) == 4.0


# -- b0 ----------------------------------------------------------------------------------------

def test_b0_schedule_interpolates_in_time_and_ignores_qbar():
    table = _schedule(TIMES, VALUES)
    assert K.b0_radps2(table, 40.0, 1.0) == K.b0_radps2(table, 40.0, 9e9) \
        == K.interp_clamped(40.0, TIMES, VALUES)
    assert K.b0_radps2(table, -3.0, 0.0) == VALUES[0]
    assert K.b0_radps2(table, 170.0, 0.0) == VALUES[-1]


def test_b0_live_is_gain_times_qbar_and_ignores_time():
    table = compile_b0(B0Config(source='live', a4_radps2=(2.8,), live_gain_per_pa=GAIN_PER_PA))
    assert table.mode == B0_LIVE
    for t in (0.0, 77.0, 1e4):
        assert K.b0_radps2(table, t, 112_160.4) == GAIN_PER_PA * 112_160.4


def test_compile_b0_and_flat_round_trip():
    cfg = B0Config(feature_times_s=(0.0, 35.0, 150.0), a4_radps2=(2.8, 2.4, 3.3),
                   live_gain_per_pa=GAIN_PER_PA)
    table = compile_b0(cfg)
    assert table.mode == B0_SCHEDULE and table.gain_per_pa == GAIN_PER_PA
    for arr, want in ((table.times_s, cfg.feature_times_s), (table.a4_radps2, cfg.a4_radps2)):
        assert arr.dtype == np.float64 and arr.flags.c_contiguous and arr.flags.writeable
        assert tuple(arr) == want
    assert from_flat(B0Config, flatten(cfg)) == cfg      # what a node declares as parameters


@pytest.mark.parametrize('kwargs, needle', [
    ({'feature_times_s': (0.0, 10.0), 'a4_radps2': (2.8,)}, 'equal'),
    ({'feature_times_s': (), 'a4_radps2': ()}, 'non-empty'),
    ({'a4_radps2': (0.0,)}, r'a4_radps2\[0\]'),
    ({'feature_times_s': (0.0, 5.0, 5.0), 'a4_radps2': (1.0, 1.0, 1.0)}, 'strictly increasing'),
    ({'source': 'magic'}, 'source'),
    ({'live_gain_per_pa': 0.0}, 'live_gain_per_pa'),
])
def test_b0_config_rejects_bad_values_in_one_line(kwargs, needle):
    with pytest.raises(ConfigError, match=needle) as info:
        B0Config(**{'a4_radps2': (2.8,), 'live_gain_per_pa': GAIN_PER_PA, **kwargs})
    assert '\n' not in str(info.value)


def test_b0_config_carries_no_vehicle_numbers():
    """a4 and the live gain are facts of the vehicle and its design: required, never
    defaulted; a mapping without them (a node's parameters) names the one that is missing."""
    with pytest.raises(TypeError, match='a4_radps2'):
        B0Config()
    for given, missing in (({}, 'a4_radps2'), ({'a4_radps2': [2.8]}, 'live_gain_per_pa')):
        with pytest.raises(ConfigError) as info:
            from_flat(B0Config, given)
        assert str(info.value).startswith(f'{missing} is required: it has no default')
    assert from_flat(B0Config, {'a4_radps2': [2.8], 'live_gain_per_pa': GAIN_PER_PA}) \
        == B0Config(a4_radps2=(2.8,), live_gain_per_pa=GAIN_PER_PA)


def test_as_float_array_is_a_writable_contiguous_copy():
    src = np.arange(6, dtype=np.int32).reshape(2, 3)[:, ::2]
    out = as_float_array(src)
    assert out.dtype == np.float64 and out.flags.c_contiguous and out.flags.writeable
    assert out.tolist() == [0.0, 2.0, 3.0, 5.0]
    out[0] = 99.0
    assert src[0, 0] == 0
