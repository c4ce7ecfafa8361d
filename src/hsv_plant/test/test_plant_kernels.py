"""The plant's compiled kernels (hsv_plant.kernels) against their plain-Python ``.py_func``.

Verifies: every kernel of the module has cases here, and each compiled kernel returns exactly
what its ``.py_func`` returns (NamedTuples field by field) on representative and edge inputs:
fin saturation beyond ±limit, flat and spherical Earth, the disturbance moment, the actuator
lag (with and without its rate limit) and the pure rate limit (ramp inside a sample, ramp over
the whole sample, hold), measurement noise passed in, altitudes outside
the atmosphere table, non-finite inputs and V <= 0 (their status codes) and the fit-box bits
(inside, each bit, NaN). (The trim Newton kernel and the nominal trajectory are hsv_design's.)
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hsv_plant import atmosphere_kernels as AK
from hsv_plant import kernels as K
from hsv_plant.dynamics import PlantConfig, compile_plant
from hsv_plant.kernels import PlantState
from hsv_plant.simulator import initial_plant_state
from hsv_plant.vehicle import FIT_BOX, WingedCone
from hsv_testing.kernels import (
    assert_compiled_equals_py_func,
    case_registry,
    result_difference,
)
from hsv_testing.kernels import kernels_of as _kernels

# No fastmath: a compiled kernel performs the same IEEE operations in the same order as its
# .py_func, so the two agree bit for bit (hsv_msgs_py.kernels docstring); the brief's bound is
# 1e-12, exact equality holds and is what is asserted.
KERNEL_TOL = 0.0

T_S = 0.01
VEHICLE = WingedCone()
CHORD, C_E = VEHICLE.chord_m, VEHICLE.fin_moment_slope_per_rad
LIMIT = math.radians(30.0)


# -- compiled vs plain Python ----------------------------------------------------------------


# -- inputs ------------------------------------------------------------------------------------

def params(**config):
    return compile_plant(PlantConfig(**config), T_S)


P_FLAT = params()
P_SPHERICAL = params(earth='spherical', mass_scale=1.2, inertia_scale=0.8)
P_DISTURBED = params(disturbance_amplitude_nm=1.5e6, disturbance_frequency_radps=0.5,
                     disturbance_phase_rad=0.3, inertia_scale=0.8)
P_SUBSTEPS = params(substeps=4, earth='spherical')
P_NARROW = params(fin_limit_deg=10.0)
P_LAG = params(actuator_time_constant_s=0.05, substeps=2)
P_LAG_RATE = params(actuator_time_constant_s=0.05, actuator_rate_limit_degps=10.0)
P_RATE = params(actuator_rate_limit_degps=20.0)
P_RATE_SUB = params(actuator_rate_limit_degps=20.0, substeps=4)
RATE = math.radians(20.0)

# Near the design point's trim (α = 3.3°, level), the fin trimming the moment there.
S0 = initial_plant_state(PlantConfig(), (4590.0, 0.0, 0.0, math.radians(3.3), 33_528.0))
FIN0 = S0.fin_held_rad
X = (4590.0, math.radians(1.5), 0.02, math.radians(5.0), 33_528.0)   # (V, θ, ω, φ, h)
FIN = math.radians(-0.7)


def state(x=X, fin_act=FIN0, fin_cmd=FIN0, fin_held=FIN0, fin_rate=0.0, k=3):
    return PlantState(k, *x, fin_act, fin_cmd, fin_held, fin_rate)


def _advance(p, s, fin, n):
    for _ in range(n):
        s, status = K.plant_step(p, s, fin)
        assert status == K.STATUS_OK
    return s


S_LAG = _advance(P_LAG, S0, FIN0 + math.radians(2.0), 3)          # actuator mid-response
S_RAMP = _advance(P_RATE, S0, FIN0 + math.radians(3.0), 4)         # ramping, rate at the limit
H_TOP = AK.ATM_H_HI_M
NAN, INF = math.nan, math.inf


def status_is(expected):
    def check(result):
        assert result[-1] == expected, f'status {result[-1]} instead of {expected}'
    return check


def ok(result):
    assert result[-1] == K.STATUS_OK, f'status {result[-1]}'


def sd(t, x, fin_act, fin_in, p):
    return (t, *x, fin_act, fin_in, p)


CASES, cases = case_registry()


@cases('aero_coefficients')
def _():
    return [(f'α {a}, δ {d}, ω {w}, V {v}', (a, d, w, v, CHORD, C_E), None)
            for a, d, w, v in ((0.0315, -0.007, 0.0, 4590.288), (0.05, 0.0, 0.02, 4590.288),
                               (-0.06, 0.5, -0.3, 3000.0), (0.2, -0.5, 1.0, 100.0),
                               (0.0, 0.0, 0.0, 1e-3))]


@cases('aero_partials')
def _():
    return [(f'α {a}, ω {w}, V {v}', (a, w, v, CHORD, C_E), None)
            for a, w, v in ((0.0, 0.0, 4500.0), (0.06, 0.03, 4500.0), (-0.04, -0.05, 3800.0),
                            (0.3, 2.0, 50.0))]


@cases('moment_trim_fin_rad')
def _():
    return [(f'α {a}, ω {w}', (a, w, 4500.0, CHORD, C_E), None)
            for a, w in ((0.03, 0.0), (0.08, 0.02), (-0.02, -0.01), (0.5, 1.0))]


ALTITUDES = ([AK.ATM_H_LO_M, H_TOP, 0.0, 33_528.0, 40_000.0, 1e-9]
             + [float(h) for h in AK._ATM_STARTS] + [float(h) + 1e-7 for h in AK._ATM_STARTS[1:]]
             + list(np.random.default_rng(3).uniform(AK.ATM_H_LO_M, H_TOP, 200)))


@cases('_atmosphere_cell')
def _():
    return [(f'h {h!r}', (float(h),), None) for h in ALTITUDES]


@cases('altitude_in_table')
def _():
    return [(f'h {h!r}', (h,), None)
            for h in (AK.ATM_H_LO_M, H_TOP, 33_528.0, H_TOP + 1e-9, AK.ATM_H_LO_M - 1.0, 2e5,
                      NAN, INF, -INF)]


@cases('density_kgpm3')
def _():
    return [(f'h {h!r}', (float(h),), None) for h in ALTITUDES]


@cases('density_and_speed_of_sound')
def _():
    return [(f'h {h!r}', (float(h),), None) for h in ALTITUDES]


@cases('saturate_fin')
def _():
    return [(f'δ {d!r}', (d, LIMIT), None)
            for d in (0.0, 0.1, -0.1, LIMIT, -LIMIT, 1.0, -1.0, 1e300, INF, -INF, NAN)]


@cases('disturbance_moment_nm')
def _():
    return [(f't {t}, {name}', (t, p), None) for t in (0.0, 2.0, 37.3, 149.99)
            for name, p in (('none', P_FLAT), ('sine', P_DISTURBED))]


@cases('gravity_mps2')
def _():
    return [(f'{name}, h {h}, V {v}', (p, h, v), None) for h, v in ((33_528.0, 4590.0),
                                                                    (0.0, 7900.0), (-5000.0, 1.0))
            for name, p in (('flat', P_FLAT), ('spherical', P_SPHERICAL))]


@cases('state_derivative')
def _():
    lag_x = X
    return [
        ('flat', sd(2.0, X, 0.0, FIN, P_FLAT), ok),
        ('spherical, mass and inertia scaled', sd(2.0, X, 0.0, FIN, P_SPHERICAL), ok),
        ('disturbance moment', sd(2.0, X, 0.0, FIN, P_DISTURBED), ok),
        ('fin above +limit', sd(2.0, X, 0.0, 1.0, P_FLAT), ok),
        ('fin below -limit', sd(2.0, X, 0.0, -1.0, P_FLAT), ok),
        ('fin beyond a 10 deg limit', sd(2.0, X, 0.0, -0.5, P_NARROW), ok),
        ('lag: actuator tracking', sd(2.0, lag_x, 0.001, 0.01, P_LAG), ok),
        ('lag: actuator output beyond the limit', sd(2.0, lag_x, 0.9, 0.0, P_LAG), ok),
        ('lag: command beyond the limit', sd(2.0, lag_x, 0.0, -2.0, P_LAG), ok),
        ('lag: rate limit up', sd(2.0, lag_x, 0.0, 0.05, P_LAG_RATE), ok),
        ('lag: rate limit down', sd(2.0, lag_x, 0.0, -0.05, P_LAG_RATE), ok),
        ('rate model (fin is the input)', sd(2.0, X, 0.3, 0.01, P_RATE), ok),
        ('fin NaN', sd(2.0, X, 0.0, NAN, P_FLAT), status_is(K.STATUS_FIN_NOT_FINITE)),
        ('fin inf', sd(2.0, X, 0.0, INF, P_FLAT), status_is(K.STATUS_FIN_NOT_FINITE)),
        ('θ inf', sd(2.0, (X[0], INF, *X[2:]), 0.0, FIN, P_FLAT),
         status_is(K.STATUS_STATE_NOT_FINITE)),
        ('h NaN', sd(2.0, X[:4] + (NAN,), 0.0, FIN, P_FLAT),
         status_is(K.STATUS_STATE_NOT_FINITE)),
        ('state and fin NaN', sd(2.0, (NAN, *X[1:]), 0.0, NAN, P_FLAT),
         status_is(K.STATUS_STATE_NOT_FINITE | K.STATUS_FIN_NOT_FINITE)),
        ('lag: actuator output NaN', sd(2.0, X, NAN, 0.0, P_LAG),
         status_is(K.STATUS_STATE_NOT_FINITE)),
        ('V = 0', sd(2.0, (0.0, *X[1:]), 0.0, FIN, P_FLAT),
         status_is(K.STATUS_SPEED_NOT_POSITIVE)),
        ('V < 0 and fin NaN', sd(2.0, (-10.0, *X[1:]), 0.0, NAN, P_FLAT),
         status_is(K.STATUS_SPEED_NOT_POSITIVE | K.STATUS_FIN_NOT_FINITE)),
        ('h above the table', sd(2.0, X[:4] + (H_TOP + 1.0,), 0.0, FIN, P_FLAT),
         status_is(K.STATUS_ALTITUDE_RANGE)),
        ('h below the table', sd(2.0, X[:4] + (-6000.0,), 0.0, FIN, P_FLAT),
         status_is(K.STATUS_ALTITUDE_RANGE)),
    ]


@cases('_rk4')
def _():
    v, th, w, ph, h = X
    nf = (K._NO_FORCES, False)
    fr = (_forces(P_DISTURBED, 1.0, X), True)
    return [
        ('ideal, held fin', (2.0, v, th, w, ph, h, 0.0, T_S, FIN, FIN, FIN, P_FLAT, *nf), ok),
        ('ramping fin', (2.0, v, th, w, ph, h, 0.0, T_S, FIN, FIN + 1e-3, FIN + 2e-3, P_RATE,
                         *nf), ok),
        ('spherical, disturbance', (1.0, v, th, w, ph, h, 0.0, T_S, 1.0, 1.0, 1.0,
                                    P_DISTURBED, *nf), ok),
        ('disturbance, first stage given', (1.0, v, th, w, ph, h, 0.0, T_S, 1.0, 1.0, 1.0,
                                            P_DISTURBED, *fr), ok),
        ('lag', (2.0, v, th, w, ph, h, 0.002, T_S, 0.01, 0.01, 0.01, P_LAG, *nf), ok),
        ('fin NaN mid-step', (2.0, v, th, w, ph, h, 0.0, T_S, FIN, NAN, FIN, P_FLAT, *nf),
         status_is(K.STATUS_FIN_NOT_FINITE)),
        ('fin NaN, first stage given', (1.0, v, th, w, ph, h, 0.0, T_S, NAN, FIN, FIN,
                                        P_DISTURBED, *fr), status_is(K.STATUS_FIN_NOT_FINITE)),
        ('leaves the table inside the step', (2.0, v, 0.5, w, ph, H_TOP - 5.0, 0.0, T_S, FIN,
                                              FIN, FIN, P_FLAT, *nf),
         status_is(K.STATUS_ALTITUDE_RANGE)),
    ]


def _forces(p, t, x):
    """The :class:`Forces` of (t, x) as the plant's sample computes them."""
    v, th, _w, _ph, h = x
    return K.forces_at(v, th, h, AK.density_kgpm3(h), K.disturbance_moment_nm(t, p), p)


@cases('state_status')
def _():
    def as_tuple(check):
        return lambda status: check((status,))
    return [(label, args[1:], as_tuple(check))
            for label, args, check in CASES['state_derivative']()]


@cases('forces_at')
def _():
    return [(f'{name}, h {x[4]}', (x[0], x[1], x[4], AK.density_kgpm3(x[4]), m, p), None)
            for name, p, m in (('flat', P_FLAT, 0.0), ('spherical', P_SPHERICAL, 0.0),
                               ('disturbed', P_DISTURBED, 1.2e6))
            for x in (X, (3000.0, -0.2, 0.0, 0.0, 20_000.0))]


@cases('derivative_with')
def _():
    out = []
    for label, (t, v, th, w, ph, h, fa, fi, p), _check in CASES['state_derivative']():
        if K.state_status(v, th, w, ph, h, fa, fi, p) == K.STATUS_OK:
            out.append((label, (_forces(p, t, (v, th, w, ph, h)), v, th, w, ph, fa, fi, p), ok))
    return out


@cases('_stage')
def _():
    return [(label, (*args[1:-1], K.disturbance_moment_nm(args[0], args[-1]), args[-1]), check)
            for label, args, check in CASES['state_derivative']()]


def _step_is(expected_status, unchanged_from=None):
    def check(result):
        new, status = result
        assert status == expected_status, f'status {status} instead of {expected_status}'
        if unchanged_from is not None:
            assert result_difference(new, unchanged_from) == 0.0     # NaN fields too
    return check


@cases('plant_step')
def _():
    s = state()
    s_top = state(x=(4590.0, 0.5, 0.0, 0.55, H_TOP - 5.0))
    s_slow = state(x=(0.0, *X[1:]))
    s_nan = state(x=(X[0], NAN, *X[2:]))
    arrive = RATE * 0.004                   # the ramp arrives 4 ms into the sample
    return [
        ('ideal, trim fin', (P_FLAT, S0, FIN0), _step_is(K.STATUS_OK)),
        ('ideal, command above +limit', (P_FLAT, S0, 1.0), _step_is(K.STATUS_OK)),
        ('ideal, command below -limit', (P_FLAT, s, -1.0), _step_is(K.STATUS_OK)),
        ('narrow limit', (P_NARROW, s, 0.5), _step_is(K.STATUS_OK)),
        ('spherical, 4 substeps', (P_SUBSTEPS, s, FIN), _step_is(K.STATUS_OK)),
        ('spherical, scaled', (P_SPHERICAL, s, FIN), _step_is(K.STATUS_OK)),
        ('disturbance moment', (P_DISTURBED, s, FIN), _step_is(K.STATUS_OK)),
        ('lag, 2 substeps', (P_LAG, S0, FIN0 + 0.01), _step_is(K.STATUS_OK)),
        ('lag, mid-response', (P_LAG, S_LAG, FIN0 - 0.02), _step_is(K.STATUS_OK)),
        ('lag with rate limit', (P_LAG_RATE, S0, FIN0 + math.radians(5.0)),
         _step_is(K.STATUS_OK)),
        ('lag, command beyond the limit', (P_LAG, S0, 2.0), _step_is(K.STATUS_OK)),
        ('rate: arrives inside the sample (ramp + hold)', (P_RATE, S0, FIN0 + arrive),
         _step_is(K.STATUS_OK)),
        ('rate: arrives inside, 4 substeps', (P_RATE_SUB, S0, FIN0 - arrive),
         _step_is(K.STATUS_OK)),
        ('rate: ramps over the whole sample', (P_RATE, S0, FIN0 + math.radians(3.0)),
         _step_is(K.STATUS_OK)),
        ('rate: still ramping', (P_RATE, S_RAMP, FIN0 + math.radians(3.0)),
         _step_is(K.STATUS_OK)),
        ('rate: reverses', (P_RATE, S_RAMP, FIN0 - math.radians(3.0)), _step_is(K.STATUS_OK)),
        ('rate: arrives exactly at the end', (P_RATE, S0, FIN0 + RATE * T_S),
         _step_is(K.STATUS_OK)),
        ('rate: no change (hold only)', (P_RATE, S0, FIN0), _step_is(K.STATUS_OK)),
        ('rate: command beyond the limit', (P_RATE, S0, -3.0), _step_is(K.STATUS_OK)),
        ('fin NaN', (P_FLAT, s, NAN), _step_is(K.STATUS_FIN_NOT_FINITE, s)),
        ('fin -inf', (P_RATE, s, -INF), _step_is(K.STATUS_FIN_NOT_FINITE, s)),
        ('leaves the table', (P_FLAT, s_top, FIN), _step_is(K.STATUS_ALTITUDE_RANGE, s_top)),
        ('rate: leaves the table', (P_RATE, s_top, FIN + 0.01),
         _step_is(K.STATUS_ALTITUDE_RANGE, s_top)),
        ('V = 0', (P_FLAT, s_slow, FIN), _step_is(K.STATUS_SPEED_NOT_POSITIVE, s_slow)),
        ('state NaN', (P_LAG, s_nan, FIN), _step_is(K.STATUS_STATE_NOT_FINITE, s_nan)),
    ]


def _sample_is(expected_status, nan_outputs=False):
    def check(result):
        out, status = result
        assert status == expected_status, f'status {status} instead of {expected_status}'
        assert math.isnan(out.pitch_accel_radps2) == nan_outputs
    return check


@cases('plant_sample')
def _():
    s = state()
    return [
        ('near the trim', (P_FLAT, S0, 0.0, 0.0), _sample_is(K.STATUS_OK)),
        ('noise passed in', (P_FLAT, s, 1.3e-3, -2.1e-3), _sample_is(K.STATUS_OK)),
        ('late sample', (P_FLAT, state(k=900), 0.0, 0.0), _sample_is(K.STATUS_OK)),
        ('disturbance, spherical', (P_DISTURBED, s, 0.0, 0.0), _sample_is(K.STATUS_OK)),
        ('lag actuator', (P_LAG, S_LAG, 1e-4, 1e-4), _sample_is(K.STATUS_OK)),
        ('lag actuator beyond the limit', (P_LAG, state(fin_act=0.9), 0.0, 0.0),
         _sample_is(K.STATUS_OK)),
        ('rate actuator, ramping', (P_RATE, S_RAMP, 0.0, 0.0), _sample_is(K.STATUS_OK)),
        ('state NaN', (P_FLAT, state(x=(X[0], NAN, *X[2:])), 0.0, 0.0),
         _sample_is(K.STATUS_STATE_NOT_FINITE, True)),
        ('V < 0', (P_RATE, state(x=(-1.0, *X[1:])), 0.0, 0.0),
         _sample_is(K.STATUS_SPEED_NOT_POSITIVE, True)),
        ('h above the table', (P_LAG, state(x=X[:4] + (9e4,)), 0.0, 0.0),
         _sample_is(K.STATUS_ALTITUDE_RANGE, True)),
    ]


@cases('plant_step_from')
def _():
    """plant_step's cases, the start's forces given when the sample is valid."""
    out = []
    for label, (p, s, fin), check in CASES['plant_step']():
        _sample, status, fr = K.plant_sample_forces(p, s, 0.0, 0.0)
        out.append((label, (p, s, fin, fr, status == K.STATUS_OK), check))
    return out


@cases('plant_sample_forces')
def _():
    def first_two(check):
        return lambda result: check(result[:2])
    return [(label, args, first_two(check)) for label, args, check in CASES['plant_sample']()]


@cases('validity_mask')
def _():
    a_in, m_in, h_in = math.radians(3.0), 15.0, 33_528.0
    a_out, m_out, h_out = math.radians(9.0), 11.0, 43_000.0
    cases_ = [('inside', (a_in, m_in, h_in), 0),
              ('on the corner', (FIT_BOX[1], FIT_BOX[2], FIT_BOX[5]), 0),
              ('alpha', (a_out, m_in, h_in), K.BOX_ALPHA),
              ('alpha below', (math.radians(-4.0), m_in, h_in), K.BOX_ALPHA),
              ('Mach', (a_in, m_out, h_in), K.BOX_MACH),
              ('altitude', (a_in, m_in, h_out), K.BOX_ALTITUDE),
              ('all three', (a_out, 18.0, 20_000.0), K.BOX_ALPHA | K.BOX_MACH | K.BOX_ALTITUDE),
              ('alpha NaN', (NAN, m_in, h_in), K.BOX_ALPHA),
              ('Mach NaN', (a_in, NAN, h_in), K.BOX_MACH),
              ('altitude NaN', (a_in, m_in, NAN), K.BOX_ALTITUDE),
              ('all NaN', (NAN, NAN, NAN), K.BOX_ALPHA | K.BOX_MACH | K.BOX_ALTITUDE)]

    def expect(mask):
        def check(result):
            assert result == mask
        return check
    return [(label, (*args, FIT_BOX), expect(mask)) for label, args, mask in cases_]


# The modules under test: the plant's kernels and the atmosphere lookup they call.
MODULES = {name: module for module in (K, AK) for name in _kernels(module)}


def test_every_kernel_has_cases():
    assert set(MODULES) == set(CASES)


@pytest.mark.parametrize('name', sorted(CASES))
def test_compiled_kernel_equals_py_func(name):
    inputs = CASES[name]()
    worst = assert_compiled_equals_py_func(MODULES[name], name, inputs, KERNEL_TOL)
    print(f'\n{name}: largest compiled vs py_func difference {worst!r} ({len(inputs)} inputs)')


def test_step_from_the_samples_forces_is_plant_step():
    """The loop's path (the sample's :class:`Forces` reused by the step's first RK4 stage)
    gives plant_step's numbers bit for bit, with every actuator model, substeps, both pieces
    of a rate-limited step and a disturbance; and plant_sample is plant_sample_forces' first
    two outputs."""
    compared = 0
    for label, (p, s, fin), _check in CASES['plant_step']():
        sample, status, fr = K.plant_sample_forces(p, s, 1e-4, -2e-4)
        assert result_difference((sample, status), K.plant_sample(p, s, 1e-4, -2e-4)) == 0.0
        if status != K.STATUS_OK:
            continue
        compared += 1
        assert result_difference(K.plant_step_from(p, s, fin, fr, True),
                                 K.plant_step(p, s, fin)) == 0.0, label
    assert compared >= 15


def test_rate_limited_step_integrates_both_pieces():
    """The case inputs above do exercise both pieces: a ramp that arrives inside the sample
    ends on the command at rate 0, one that does not ends on the ramp at the limited rate."""
    arrive = RATE * 0.004
    inside, _ = K.plant_step(P_RATE, S0, FIN0 + arrive)
    assert inside.fin_actuator_rad == FIN0 + arrive and inside.fin_rate_radps == 0.0
    over, _ = K.plant_step(P_RATE, S0, FIN0 + math.radians(3.0))
    assert over.fin_actuator_rad == FIN0 + RATE * T_S           # start + slope · T
    assert over.fin_rate_radps == RATE
    hold, _ = K.plant_step(P_RATE, S0, FIN0)
    ideal, _ = K.plant_step(P_FLAT, S0, FIN0)
    assert hold[:6] == ideal[:6]                   # no ramp: the ideal RK4 step


def test_kernel_statuses_are_distinct_bits():
    bits = [K.STATUS_STATE_NOT_FINITE, K.STATUS_FIN_NOT_FINITE, K.STATUS_SPEED_NOT_POSITIVE,
            K.STATUS_ALTITUDE_RANGE]
    assert K.STATUS_OK == 0 and all(b & (b - 1) == 0 for b in bits)
    assert len(set(bits)) == len(bits)
    assert len({K.BOX_ALPHA, K.BOX_MACH, K.BOX_ALTITUDE}) == 3
