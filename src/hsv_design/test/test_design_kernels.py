"""The design's compiled kernels (hsv_design.kernels) against their plain-Python ``.py_func``.

Verifies: every kernel of the module has cases here, and each compiled kernel returns exactly
what its ``.py_func`` returns on representative and edge inputs: the trim Newton kernel
(converged, not converged, bad inputs) and the nominal trajectory (its right-hand side at trim,
in a transition and above the atmosphere; flat and spherical Earth, an odd step, a dive that
leaves the table). Also: trim() (the Newton kernel) equals scipy.optimize.root (hybr) on the
same residuals for flat and spherical Earth, several mass/inertia scales and flight conditions,
in a handful of iterations; the status bit of no trim is distinct from the plant's.
"""
from __future__ import annotations

import math

import pytest
from scipy.optimize import root

from hsv_design import kernels as DK
from hsv_design.trim import TRIM_RESIDUAL_TOLERANCE, trim, trim_guess, trim_params
from hsv_msgs_py.kernels import as_float_array
from hsv_plant import kernels as PK
from hsv_plant.dynamics import PlantConfig, compile_plant, state_derivative
from hsv_reference.profiles import reentry_profile
from hsv_testing.kernels import assert_compiled_equals_py_func, case_registry
from hsv_testing.kernels import kernels_of as _kernels

# No fastmath: a compiled kernel performs the same IEEE operations in the same order as its
# .py_func, so the two agree bit for bit (hsv_msgs_py.kernels docstring).
KERNEL_TOL = 0.0
# trim() vs scipy's hybr (xtol 1e-15) on the same residuals: both converge to the root to
# ~1e-16 relative; the brief's bound.
SCIPY_TRIM_TOL_RAD = 1e-10
# Newton on these fits (C_L linear in α, C_M affine in δ) converges in two or three steps from
# the lift-balance guess (one when that guess is already exact, flat Earth): "a handful".
TRIM_MAX_NEWTON_STEPS = 5
# scipy.optimize.root (hybr) statuses that may end a search at xtol 1e-15: 1 converged, 3 xtol
# too small, 5 not making progress (the last two once the iterate sits on the root to rounding).
SCIPY_ACCEPTED_STATUS = (1, 3, 5)
T_S = 0.01
NAN = math.nan


def params(**config):
    return compile_plant(PlantConfig(**config), T_S)


def ok(result):
    assert result[-1] == PK.STATUS_OK, f'status {result[-1]}'


def _trim_is(expected_status, max_steps=None):
    def check(result):
        assert result[-1] == expected_status, f'status {result[-1]} instead of {expected_status}'
        if max_steps is not None:
            assert result[5] <= max_steps
    return check


CASES, cases = case_registry()


@cases('trim_newton')
def _():
    flat, sph, heavy = trim_params(), trim_params('spherical'), trim_params('flat', 1.2, 0.8)
    g_flat = trim_guess(flat, 33_528.0, 4590.0, 0.0)
    g_sph = trim_guess(sph, 33_528.0, 4590.0, 0.0)
    g_heavy = trim_guess(heavy, 36_000.0, 4400.0, math.radians(-1.0))
    tol = TRIM_RESIDUAL_TOLERANCE
    return [
        ('flat, lift-balance guess', (flat, 33_528.0, 4590.0, 0.0, *g_flat, tol, 50),
         _trim_is(PK.STATUS_OK, TRIM_MAX_NEWTON_STEPS)),
        ('spherical', (sph, 33_528.0, 4590.0, 0.0, *g_sph, tol, 50),
         _trim_is(PK.STATUS_OK, TRIM_MAX_NEWTON_STEPS)),
        ('heavy, descending', (heavy, 36_000.0, 4400.0, math.radians(-1.0), *g_heavy, tol, 50),
         _trim_is(PK.STATUS_OK, TRIM_MAX_NEWTON_STEPS)),
        ('zero guess', (sph, 33_528.0, 4590.0, 0.0, 0.0, 0.0, tol, 50),
         _trim_is(PK.STATUS_OK, TRIM_MAX_NEWTON_STEPS)),
        ('zero guess, one step only', (flat, 33_528.0, 4590.0, 0.0, 0.0, 0.0, tol, 1),
         _trim_is(DK.STATUS_NO_TRIM)),
        ('altitude above the table', (flat, 9e4, 4590.0, 0.0, *g_flat, tol, 50),
         _trim_is(PK.STATUS_ALTITUDE_RANGE)),
        ('altitude NaN', (flat, NAN, 4590.0, 0.0, *g_flat, tol, 50),
         _trim_is(PK.STATUS_ALTITUDE_RANGE)),
        ('V < 0', (flat, 33_528.0, -4590.0, 0.0, *g_flat, tol, 50),
         _trim_is(PK.STATUS_SPEED_NOT_POSITIVE)),
        ('V NaN', (flat, 33_528.0, NAN, 0.0, *g_flat, tol, 50),
         _trim_is(PK.STATUS_STATE_NOT_FINITE)),
    ]


def _reentry(phi0: float = 0.0576, transition_s: float = 10.0):
    return reentry_profile(phi0, transition_s).params


@cases('_nominal_rhs')
def _():
    p = params()
    ref = _reentry()
    return [('at trim', (p, ref, 0.0, 4590.0, 0.0, 33_528.0), ok),
            ('in a transition', (p, ref, 25.0, 4580.0, 0.001, 33_600.0), ok),
            ('above the table', (p, ref, 5.0, 4590.0, 0.0, 9e4),
             lambda r: r[-1] == PK.STATUS_ALTITUDE_RANGE)]


@cases('nominal_trajectory')
def _():
    p, sph = params(), params(earth='spherical')
    ref = _reentry()
    times = as_float_array([0.0, 35.0, 45.0, 150.0])
    return [('flat, 0.01 s steps', (p, ref, 4590.0, 0.0, 33_528.0, times, 0.01),
             lambda r: r[1] == PK.STATUS_OK and r[0][0, 2] == 33_528.0),
            ('spherical, odd step', (sph, ref, 4590.0, 0.0, 33_528.0, times, 0.0137),
             lambda r: r[1] == PK.STATUS_OK),
            ('a dive leaves the table', (p, _reentry(-0.8), 4590.0, -0.8, 33_528.0,
                                         as_float_array([0.0, 100.0]), 0.01),
             lambda r: r[1] == PK.STATUS_ALTITUDE_RANGE and 0.0 < r[2] < 100.0)]


def test_every_kernel_has_cases():
    assert _kernels(DK) == set(CASES)


@pytest.mark.parametrize('name', sorted(CASES))
def test_compiled_kernel_equals_py_func(name):
    inputs = CASES[name]()
    worst = assert_compiled_equals_py_func(DK, name, inputs, KERNEL_TOL)
    print(f'\n{name}: largest compiled vs py_func difference {worst!r} ({len(inputs)} inputs)')


def test_no_trim_is_a_status_bit_of_its_own():
    plant_bits = (PK.STATUS_STATE_NOT_FINITE | PK.STATUS_FIN_NOT_FINITE
                  | PK.STATUS_SPEED_NOT_POSITIVE | PK.STATUS_ALTITUDE_RANGE)
    assert DK.STATUS_NO_TRIM & (DK.STATUS_NO_TRIM - 1) == 0
    assert DK.STATUS_NO_TRIM & plant_bits == 0


# -- trim against scipy ------------------------------------------------------------------------

TRIM_CONDITIONS = [(33_528.0, 4590.0, 0.0), (36_000.0, 4400.0, -1.0), (30_000.0, 4200.0, 1.5),
                   (40_000.0, 4800.0, 0.5)]
SCALES = [(1.0, 1.0), (0.8, 1.2), (1.2, 0.8), (0.9, 1.1), (1.1, 0.9)]


@pytest.mark.parametrize('earth', ['flat', 'spherical'])
@pytest.mark.parametrize('mass_scale, inertia_scale', SCALES)
@pytest.mark.parametrize('altitude_m, speed_mps, flight_path_deg', TRIM_CONDITIONS)
def test_trim_equals_scipy_root(earth, mass_scale, inertia_scale, altitude_m, speed_mps,
                                flight_path_deg):
    theta = math.radians(flight_path_deg)
    tp = trim(altitude_m, speed_mps, theta, earth=earth, mass_scale=mass_scale,
              inertia_scale=inertia_scale)
    p = trim_params(earth, mass_scale, inertia_scale)
    guess = trim_guess(p, altitude_m, speed_mps, theta)

    def residual(x):
        alpha, fin = x
        d = state_derivative(0.0, (speed_mps, theta, 0.0, theta + alpha, altitude_m), fin, p)
        return [d[1], d[2]]

    ref = root(residual, guess, method='hybr', options={'xtol': 1e-15})
    # At xtol 1e-15 hybr often ends with "no further improvement possible" (status 3) or "not
    # making good progress" (status 5) once it sits on the root to rounding: judge it by its
    # residuals, not by that flag.
    assert ref.status in SCIPY_ACCEPTED_STATUS, ref.message
    assert max(abs(v) for v in residual(ref.x)) < TRIM_RESIDUAL_TOLERANCE
    assert abs(tp.alpha_rad - ref.x[0]) <= SCIPY_TRIM_TOL_RAD
    assert abs(tp.fin_rad - ref.x[1]) <= SCIPY_TRIM_TOL_RAD
    *_, iterations, status = DK.trim_newton(p, altitude_m, speed_mps, theta, *guess,
                                            TRIM_RESIDUAL_TOLERANCE, 50)
    assert status == PK.STATUS_OK and 1 <= iterations <= TRIM_MAX_NEWTON_STEPS
    assert abs(tp.theta_dot_residual_radps) < TRIM_RESIDUAL_TOLERANCE
    assert abs(tp.omega_dot_residual_radps2) < TRIM_RESIDUAL_TOLERANCE
