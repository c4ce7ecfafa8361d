"""The control laws' compiled kernels (hsv_controller.kernels) against their ``.py_func``.

Verifies: every kernel of the module has cases here, and each compiled kernel returns exactly
what its plain-Python ``.py_func`` returns (NamedTuples field by field) on representative and
edge inputs: backstepping's 'printed' and 'proof' laws on both signs of χ̇1 − f̂ and e2 = 0; the
exact and Euler updates with and without projection, an escape of γ̂ inside a sample
(denominator <= 0 → inf, then the projection's clip), η̂ reaching eta_hat_max inside a sample
and starting at it; ADRC standard and printed forms at times before, inside, at and after the
gain table and with a one-point table. (The tuner's kernels are hsv_design's.)
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hsv_controller import kernels as K
from hsv_controller.adrc import compile_adrc
from hsv_controller.backstepping import BacksteppingConfig, compile_backstepping
from hsv_controller.gains import GainTable, load_gain_table
from hsv_controller.kernels import BacksteppingState
from hsv_testing.kernels import assert_compiled_equals_py_func, case_registry
from hsv_testing.kernels import kernels_of as _kernels

# No fastmath: a compiled kernel performs the same IEEE operations in the same order as its
# .py_func, so the two agree bit for bit (hsv_msgs_py.kernels docstring); the brief's bound is
# 1e-12, exact equality holds and is what is asserted.
KERNEL_TOL = 0.0
T_S = 0.01
B0 = 2.8166
NAN, INF = math.nan, math.inf


# -- compiled vs plain Python ----------------------------------------------------------------


# -- inputs ------------------------------------------------------------------------------------

def bs_params(**kw):
    return compile_backstepping(BacksteppingConfig(**kw), T_S)


P_PRINTED = bs_params()
P_PROOF = bs_params(law='proof')
P_FREE = bs_params(projection=False)
P_FREE_EULER = bs_params(projection=False, integrator='euler')
P_BOX_EULER = bs_params(integrator='euler')
P_ESCAPE = bs_params(projection=False, gamma_hat0=5.0, lambda2=1e3)
P_ESCAPE_BOX = bs_params(projection=True, gamma_hat0=5.0, lambda2=1e3, gamma_hat_max=10.0)
P_ETA_BOUND = bs_params(projection=True, eta_hat_max=0.1005, gamma_hat_max=1e6)


def _bs_args():
    """(φr, φ̇r, φ̈r, x1, x2, f̂, b0): a few fixed, the rest seeded random."""
    rng = np.random.default_rng(2024)
    out = [(0.05, 0.01, 0.003, 0.03, 0.05, 0.2, B0),       # χ̇1 − f̂ < 0
           (0.05, 0.01, 0.003, 0.03, 0.05, -2.0, B0),      # χ̇1 − f̂ > 0
           (0.0, 0.0, 0.0, 0.0, 0.0, 0.3, B0),             # e2 = 0
           (0.2, 0.0, 0.0, 0.0, 0.0, 0.0, B0),             # the escape scenario: e2 = 2
           (0.04, 0.0, 0.0, 0.01, -0.1, 1.0, 1.45)]
    for _ in range(6):
        phi_r, x1 = rng.uniform(0.0, 0.1, 2)
        out.append((float(phi_r), float(rng.normal(0, 0.01)), float(rng.normal(0, 0.01)),
                    float(x1), float(rng.normal(0, 0.05)), float(rng.normal(0, 0.3)),
                    float(rng.uniform(1.4, 3.4))))
    return out


STATES = [BacksteppingState(0.1, 0.1), BacksteppingState(0.3, 0.5), BacksteppingState(4.99, 9.9),
          BacksteppingState(0.1, 5.0)]

CASES, cases = case_registry()


@cases('backstepping_command')
def _():
    return [(f'{law}, state {i}, args {j}', (p, s, *args), None)
            for law, p in (('printed', P_PRINTED), ('proof', P_PROOF))
            for i, s in enumerate(STATES) for j, args in enumerate(_bs_args())]


def _is_inf(result):
    assert math.isinf(result.gamma_hat)


def _clipped_to(value):
    def check(result):
        assert result.gamma_hat == value
    return check


def _eta_at(value):
    def check(result):
        assert result.eta_hat == value
    return check


@cases('backstepping_update')
def _():
    out = []
    for name, p in (('exact, projection', P_PRINTED), ('exact, free', P_FREE),
                    ('euler, free', P_FREE_EULER), ('euler, projection', P_BOX_EULER)):
        for i, s in enumerate(STATES):
            for j, args in enumerate(_bs_args()):
                cmd = K.backstepping_command(p, s, *args)
                out.append((f'{name}, state {i}, args {j}', (p, s, cmd), None))
    s = BacksteppingState(0.1, 5.0)
    cmd = K.backstepping_command(P_ESCAPE, s, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, B0)
    out += [('escape inside the sample: inf', (P_ESCAPE, s, cmd), _is_inf),
             ('escape inside the sample, projection: clipped', (P_ESCAPE_BOX, s, cmd),
              _clipped_to(10.0))]
    s = BacksteppingState(0.1, 0.1)
    cmd = K.backstepping_command(P_ETA_BOUND, s, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, B0)
    out += [('eta reaches its bound inside the sample', (P_ETA_BOUND, s, cmd), _eta_at(0.1005)),
            ('eta starts at its bound', (P_ETA_BOUND, BacksteppingState(0.1005, 0.1), cmd),
             _eta_at(0.1005)),
            ('eta starts above its bound', (P_ETA_BOUND, BacksteppingState(0.2, 0.1), cmd),
             _eta_at(0.1005)),
            ('gamma below the box', (P_PRINTED, BacksteppingState(0.1, 1e-4), cmd),
             _clipped_to(0.01))]
    return out


PAPER = compile_adrc('standard', load_gain_table('paper'))
PAPER_PRINTED = compile_adrc('printed', load_gain_table('paper'))
ONE_POINT = compile_adrc('standard', GainTable((10.0,), (4.0,), (2.0,)))
TIMES = [-5.0, 0.0, 1e-9, 20.0, 35.0, 40.0, 99.99, 100.0, 110.0, 150.0, 150.01, 1e4]


@cases('adrc_gains')
def _():
    return [(f'{name}, t = {t}', (p, t), None) for t in TIMES
            for name, p in (('paper', PAPER), ('one point', ONE_POINT))]


@cases('adrc_law')
def _():
    return [(f'form {form}, {args}', (form, *args), None)
            for form in (K.ADRC_STANDARD, K.ADRC_PRINTED)
            for args in ((78.44, 14.14, 0.02, -0.04, 0.2, B0), (2.0, 3.0, 1.0, 1.0, 0.0, 5.0),
                         (15.04, 19.12, -0.3, 0.1, -1.5, 1.45), (1.0, 1.0, 0.0, 0.0, 0.0, 1e-3))]


@cases('adrc_command')
def _():
    return [(f'{name}, t = {t}', (p, t, 0.05, 0.01, 0.03, 0.05, 0.2, B0), None)
            for t in TIMES
            for name, p in (('standard', PAPER), ('printed', PAPER_PRINTED),
                            ('one point', ONE_POINT))]


# -- the law interface's step kernels (arrays updated in place are compared too) -------------

def _inputs():
    """LawInputs: level flight, a disturbed sample, a far-off one, and seeded random ones."""
    from hsv_controller.law import LawInputs
    rng = np.random.default_rng(19)
    fixed = [(0.0, 0.05, 0.01, 0.003, 0.03, 0.05, 0.031, 0.049, 0.2, B0, T_S),
             (35.0, 0.05, 0.0, 0.0, 0.05, 0.0, 0.05, 0.0, -2.0, B0, T_S),
             (150.0, 0.3, -0.2, 0.1, -0.2, 0.4, -0.19, 0.41, 5.0, 1.45, T_S)]
    rand = [(float(t), *(float(v) for v in rng.normal(0.0, 0.1, 8)), B0, T_S)
            for t in rng.uniform(0.0, 150.0, 5)]
    return [LawInputs(*v) for v in fixed + rand]


def _step_cases(law_name, configs):
    from hsv_controller.registry import get_law
    law = get_law(law_name)
    out = []
    for label, cfg in configs:
        p, st = law.arrays(cfg, T_S)
        for u in _inputs():
            out.append((f'{label}, t = {u.t_s}', (p, st.copy(), u, np.zeros(len(law.fields))),
                        None))
    return out


@cases('backstepping_step')
def _():
    return _step_cases('backstepping', [
        ('printed', BacksteppingConfig()), ('proof', BacksteppingConfig(law='proof')),
        ('estimated euler', BacksteppingConfig(feedback='estimated', integrator='euler')),
        ('escape', BacksteppingConfig(projection=False, gamma_hat0=5.0, lambda2=1e3))])


@cases('adrc_step')
def _():
    from hsv_controller.adrc import AdrcConfig
    return _step_cases('adrc', [('paper', AdrcConfig()),
                                ('printed tuned', AdrcConfig(form='printed', gains='tuned')),
                                ('estimated', AdrcConfig(feedback='estimated'))])


@cases('sliding_mode_step')
def _():
    from hsv_controller.sliding_mode import SlidingModeConfig
    return _step_cases('sliding_mode', [('default', SlidingModeConfig()),
                                        ('thin layer', SlidingModeConfig(phi_radps=1e-4)),
                                        ('estimated', SlidingModeConfig(feedback='estimated'))])


@cases('sliding_mode_command')
def _():
    return [(f's/Phi {x}', (3.0, 1.5, 0.02, x * 0.01, 0.0, 0.3, -0.2, B0), None)
            for x in (-10.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 10.0)]


@cases('sat')
def _():
    return [(str(x), (x,), None) for x in (-INF, -3.0, -1.0, -0.25, 0.0, 0.25, 1.0, 3.0, INF)]


@cases('hand_overs_done')
def _():
    steps = np.array([10, 20], dtype=np.int64)
    return [(f'k = {k}', (steps, k), None) for k in (0, 9, 10, 19, 20, 30)] + [
        ('no hand-over', (np.zeros(0, dtype=np.int64), 5), None)]


@cases('feedback_states')
def _():
    return [(f'estimated {e}', (e, u), None) for e in (0.0, 1.0) for u in _inputs()[:2]]


def test_the_step_kernels_are_the_equation_kernels():
    """Each law's step writes the internals its equation kernel computes and returns δz."""
    from hsv_controller.adrc import AdrcConfig
    from hsv_controller.registry import get_law
    from hsv_controller.sliding_mode import SlidingModeConfig
    u = _inputs()[0]
    law = get_law('sliding_mode')
    cfg = SlidingModeConfig()
    p, st = law.arrays(cfg, T_S)
    out = np.zeros(len(law.fields))
    fin = law.step(p, st, u, out)
    e, e_dot = u.phi_r_rad - u.pitch_rad, u.phi_r_dot_radps - u.rate_radps
    want, surface = K.sliding_mode_command(cfg.lambda_ps, cfg.k_radps2, cfg.phi_radps, e, e_dot,
                                           u.phi_r_ddot_radps2, u.f_hat_radps2, u.b0_radps2)
    assert fin == want and tuple(out) == (e, e_dot, surface, K.sat(surface / cfg.phi_radps),
                                          u.b0_radps2, want)
    law = get_law('adrc')
    p, st = law.arrays(AdrcConfig(), T_S)
    fin = law.step(p, st, u, np.zeros(6))
    assert fin == K.adrc_command(PAPER, u.t_s, u.phi_r_rad, u.phi_r_dot_radps, u.pitch_rad,
                                 u.rate_radps, u.f_hat_radps2, u.b0_radps2).fin_cmd_rad
    law = get_law('backstepping')
    p, st = law.arrays(BacksteppingConfig(), T_S)
    fin = law.step(p, st, u, np.zeros(10))
    s0 = BacksteppingState(0.1, 0.1)
    o = K.backstepping_command(P_PRINTED, s0, u.phi_r_rad, u.phi_r_dot_radps,
                               u.phi_r_ddot_radps2, u.pitch_rad, u.rate_radps, u.f_hat_radps2,
                               u.b0_radps2)
    assert fin == o.fin_cmd_rad
    assert tuple(st) == tuple(K.backstepping_update(P_PRINTED, s0, o))   # updated in place


def test_every_kernel_has_cases():
    assert _kernels(K) == set(CASES)


@pytest.mark.parametrize('name', sorted(CASES))
def test_compiled_kernel_equals_py_func(name):
    inputs = CASES[name]()
    worst = assert_compiled_equals_py_func(K, name, inputs, KERNEL_TOL)
    print(f'\n{name}: largest compiled vs py_func difference {worst!r} ({len(inputs)} inputs)')


def test_the_edge_cases_reach_their_branches():
    """The escape case really has 2 γ̂² K >= 1, and η̂ really hits its bound mid-sample."""
    s = BacksteppingState(0.1, 5.0)
    cmd = K.backstepping_command(P_ESCAPE, s, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, B0)
    eta_int = 0.1 * T_S + 0.5 * 1e-1 * 3.0 * cmd.e2_radps ** 2 * T_S ** 2
    big_k = 1e3 * 3.0 * cmd.e2_radps ** 2 * (cmd.vartheta_radps2 * T_S + eta_int)
    assert 1.0 - 2.0 * 25.0 * big_k <= 0.0
    s = BacksteppingState(0.1, 0.1)
    cmd = K.backstepping_command(P_ETA_BOUND, s, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, B0)
    rate = 0.1 * 3.0 * cmd.e2_radps ** 2
    assert 0.1 < 0.1005 < 0.1 + rate * T_S                   # the bound is crossed inside
    free = K.backstepping_update(bs_params(projection=False), s, cmd)
    assert free.eta_hat > 0.1005
