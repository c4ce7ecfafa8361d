"""The tuner's compiled kernels (hsv_design.tuning_kernels) against their plain-Python
``.py_func``.

Verifies: every kernel of the module has cases here, and each compiled kernel returns exactly
what its ``.py_func`` returns: the tuner's loop step (first and later samples, saturation both
ways), its step metrics (normal, saturated, diverged) and a population's costs (and an empty
population), at the design point's model and at a late point with a3, a7 != 0; a population's
costs are its members' costs.
"""
from __future__ import annotations

import numpy as np
import pytest

from hsv_design import tuning_kernels as K
from hsv_design.tuning import DIVERGED_COST, DIVERGED_RATIO, PitchModel, prepare
from hsv_eso.kernels import EsoState
from hsv_testing.kernels import assert_compiled_equals_py_func, case_registry
from hsv_testing.kernels import kernels_of as _kernels

# No fastmath: a compiled kernel performs the same IEEE operations in the same order as its
# .py_func, so the two agree bit for bit (hsv_msgs_py.kernels docstring).
KERNEL_TOL = 0.0

CASES, cases = case_registry()


DESIGN = PitchModel(a1=-0.05997641447900182, a2=0.32641693176965914, a4=2.81658113319858,
                    a5=0.0, a6=0.037083460081406686)
LATE = PitchModel(a1=-0.0748, a2=0.376, a4=3.31, a5=-2.14e-6, a6=0.0461, a3=0.1, a7=0.02)
PREPARED = {'design': prepare(DESIGN), 'late, a3 a7': prepare(LATE)}


def _loop_args(p, kp, kd, ref, x, eso, u_prev, first):
    return (p.phi, p.gam, p.eso_gains, p.b0, kp, kd, ref, *x, eso, u_prev, first, p.limit_rad)


@cases('tuning_loop_step')
def _():
    out = []
    eso0 = EsoState(0.0, 0.0, 0.0, 0.0, 0.0, 0)
    eso1 = EsoState(1e-3, 2e-3, -0.05, 0.01, 9e-4, 7)
    for name, p in PREPARED.items():
        out += [(f'{name}, first sample', _loop_args(p, 60.0, 13.0, p.step_rad, (0.0, 0.0, 0.0),
                                                     eso0, 0.0, True), None),
                (f'{name}, later sample', _loop_args(p, 60.0, 13.0, p.step_rad,
                                                     (1e-3, 2e-3, 1e-4), eso1, 0.01, False),
                 None),
                (f'{name}, saturated (+)', _loop_args(p, 400.0, 13.0, 1.0, (0.0, 0.0, 0.0),
                                                      eso1, 0.5, False), None),
                (f'{name}, saturated (-)', _loop_args(p, 400.0, 150.0, -1.0, (0.1, 0.2, 0.0),
                                                      eso1, -0.5, False), None)]
    return out


def _diverged(result):
    assert result[3] is True


@cases('tuning_step_metrics')
def _():
    out = []
    for name, p in PREPARED.items():
        for kp, kd, check in ((60.0, 13.0, None), (84.497, 13.24, None), (0.0, 0.0, None),
                              (400.0, 150.0, None), (30.0, 210.0, None),
                              (-50.0, 1.0, _diverged)):
            out.append((f'{name}, kp {kp}, kd {kd}',
                        (p.phi, p.gam, p.eso_gains, p.b0, p.limit_rad, p.step_rad, p.t_s,
                         p.n_steps, DIVERGED_RATIO, kp, kd), check))
    return out


@cases('tuning_costs')
def _():
    rng = np.random.default_rng(8)
    kp = np.concatenate([rng.uniform(1.0, 400.0, 30), [-50.0, 0.0, 30.0]])
    kd = np.concatenate([rng.uniform(1.0, 150.0, 30), [1.0, 0.0, 210.0]])
    out = []
    for name, p in PREPARED.items():
        cfg = p.cfg
        out.append((f'{name}, population of {kp.size}',
                    (p.phi, p.gam, p.eso_gains, p.b0, p.limit_rad, p.step_rad, p.t_s, p.n_steps,
                     DIVERGED_RATIO, DIVERGED_COST, 0.01 * cfg.overshoot_allow_pct,
                     cfg.overshoot_weight_s2, cfg.saturation_weight_s, kp, kd), None))
        out.append((f'{name}, empty population',
                    (p.phi, p.gam, p.eso_gains, p.b0, p.limit_rad, p.step_rad, p.t_s, p.n_steps,
                     DIVERGED_RATIO, DIVERGED_COST, 0.05, 10.0, 1.0, np.zeros(0), np.zeros(0)),
                    None))
    return out


def test_every_kernel_has_cases():
    assert _kernels(K) == set(CASES)


@pytest.mark.parametrize('name', sorted(CASES))
def test_compiled_kernel_equals_py_func(name):
    inputs = CASES[name]()
    worst = assert_compiled_equals_py_func(K, name, inputs, KERNEL_TOL)
    print(f'\n{name}: largest compiled vs py_func difference {worst!r} ({len(inputs)} inputs)')


def test_costs_of_a_population_are_the_costs_of_its_members():
    p = PREPARED['design']
    cfg = p.cfg
    kp = np.array([60.0, -50.0, 0.0])
    kd = np.array([13.0, 1.0, 0.0])
    costs = K.tuning_costs(p.phi, p.gam, p.eso_gains, p.b0, p.limit_rad, p.step_rad, p.t_s,
                           p.n_steps, DIVERGED_RATIO, DIVERGED_COST,
                           0.01 * cfg.overshoot_allow_pct, cfg.overshoot_weight_s2,
                           cfg.saturation_weight_s, kp, kd)
    for i in range(3):
        itae, os_, sat, div, at = K.tuning_step_metrics(
            p.phi, p.gam, p.eso_gains, p.b0, p.limit_rad, p.step_rad, p.t_s, p.n_steps,
            DIVERGED_RATIO, kp[i], kd[i])
        want = (DIVERGED_COST * (2.0 - at / p.n_steps) if div else
                itae + cfg.overshoot_weight_s2 * max(0.0, os_ - 0.01 * cfg.overshoot_allow_pct)
                + cfg.saturation_weight_s * sat)
        assert costs[i] == want


