"""The observer's compiled kernels (hsv_eso.kernels) against their plain-Python ``.py_func``.

Verifies: every kernel of the module has cases here, and each compiled kernel returns exactly
what its ``.py_func`` returns (NamedTuples field by field) for both discrete forms (zoh_current,
euler), both initial estimates, small and large ωo T (including Euler's unstable ωo T = 2.2),
random states and inputs, b0 = 0, and non-finite measurement, input or b0 (status
STATUS_INPUT_NOT_FINITE, state unchanged); a compiled run of many steps equals the plain one.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hsv_eso import kernels as K
from hsv_eso.eso import EsoConfig, EsoState, eso_gains
from hsv_testing.kernels import assert_compiled_equals_py_func, result_difference
from hsv_testing.kernels import kernels_of as _kernels

# No fastmath: a compiled kernel performs the same IEEE operations in the same order as its
# .py_func, so the two agree bit for bit (hsv_msgs_py.kernels docstring); the brief's bound is
# 1e-12, exact equality holds and is what is asserted.
KERNEL_TOL = 0.0
NAN, INF = math.nan, math.inf


# -- compiled vs plain Python ----------------------------------------------------------------


# -- inputs ------------------------------------------------------------------------------------

GAINS = {f'{form}, wo T = {wo * t:g}': eso_gains(EsoConfig(bandwidth_radps=wo, form=form), t)
         for form in ('zoh_current', 'euler')
         for wo, t in ((5.0, 0.01), (20.0, 0.05), (220.0, 0.01), (0.01, 0.01))}


def _random_state(rng):
    x = rng.normal(size=3) * (0.1, 0.5, 2.0)
    return EsoState(float(x[0]), float(x[1]), float(x[2]), float(rng.uniform(-0.5, 0.5)),
                    float(rng.normal(0.0, 0.1)), int(rng.integers(0, 10_000)))


def ok(result):
    assert result[1] == K.STATUS_OK


def rejected(state):
    def check(result):
        new, status = result
        assert status == K.STATUS_INPUT_NOT_FINITE and new == state
    return check


def _step_cases():
    rng = np.random.default_rng(17)
    out = []
    for label, g in GAINS.items():
        for i in range(5):
            s = _random_state(rng)
            y, u, b0 = float(rng.normal(0, 0.1)), float(rng.uniform(-0.6, 0.6)), 2.8166
            out.append((f'{label}, random {i}', (g, s, y, u, b0), ok))
        s = _random_state(rng)
        out += [
            (f'{label}, b0 = 0', (g, s, 0.05, 0.3, 0.0), ok),
            (f'{label}, large values', (g, EsoState(1e3, -1e4, 1e6, 0.5, -1e3, 1), 1e3, 0.5,
                                        3.0), ok),
            (f'{label}, first update', (g, K.eso_init(K.INIT_ZERO, 0.0, 0.0, 0.0, 0.05, 0.0),
                                        0.051, 0.0, 2.8), ok),
            (f'{label}, y NaN', (g, s, NAN, 0.1, 2.8), rejected(s)),
            (f'{label}, u inf', (g, s, 0.05, INF, 2.8), rejected(s)),
            (f'{label}, b0 -inf', (g, s, 0.05, 0.1, -INF), rejected(s)),
            (f'{label}, b0 NaN, u 0', (g, s, 0.05, 0.0, NAN), rejected(s)),
        ]
    return out


def _init_cases():
    out = []
    for mode in (K.INIT_ZERO, K.INIT_MEASUREMENT):
        for args in ((0.0, 0.0, 0.0, 0.06, 0.0), (0.01, 0.02, 0.03, 0.06, 0.5),
                     (-1.0, 2.0, -3.0, -0.2, -0.01), (0.0, 0.0, 0.0, NAN, INF)):
            out.append((f'mode {mode}, {args}', (mode, *args), None))
    return out


CASES = {'eso_step': _step_cases, 'eso_init': _init_cases}


def test_every_kernel_has_cases():
    assert _kernels(K) == set(CASES)


@pytest.mark.parametrize('name', sorted(CASES))
def test_compiled_kernel_equals_py_func(name):
    inputs = CASES[name]()
    worst = assert_compiled_equals_py_func(K, name, inputs, KERNEL_TOL)
    print(f'\n{name}: largest compiled vs py_func difference {worst!r} ({len(inputs)} inputs)')


def test_init_modes():
    assert K.eso_init(K.INIT_ZERO, 0.01, 0.02, 0.03, 0.06, 0.5) == EsoState(
        0.01, 0.02, 0.03, 0.0, 0.06, 0)
    assert K.eso_init(K.INIT_MEASUREMENT, 0.01, 0.02, 0.03, 0.06, 0.5) == EsoState(
        0.06, 0.5, 0.0, 0.0, 0.06, 0)


@pytest.mark.parametrize('label', sorted(GAINS))
def test_compiled_run_equals_plain_run(label):
    """300 chained steps: a difference would accumulate (Euler at ωo T = 2.2 amplifies it by
    1.2 per step, still finite after 300)."""
    g = GAINS[label]
    rng = np.random.default_rng(99)
    ys = rng.normal(0.05, 0.01, 300)
    us = rng.uniform(-0.5, 0.5, 300)
    fast = slow = K.eso_init(K.INIT_ZERO, 0.0, 0.0, 0.0, float(ys[0]), 0.0)
    for y, u in zip(ys[1:], us[1:]):
        fast, st1 = K.eso_step(g, fast, float(y), float(u), 2.8)
        slow, st2 = K.eso_step.py_func(g, slow, float(y), float(u), 2.8)
        assert st1 == st2 == K.STATUS_OK
    assert result_difference(fast, slow) <= KERNEL_TOL
    assert fast.k == 299 and all(math.isfinite(v) for v in fast[:3])


