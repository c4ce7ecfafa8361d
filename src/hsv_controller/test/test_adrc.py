"""ADRC law (36) (hsv_controller.adrc), gain tables (hsv_controller.gains) and the controller core.

Verifies: the shipped paper table is Table 1; interpolation at, between and outside the feature
points (and a one-point table); table validation and mapping errors; the bit-exact YAML round
trip; both forms of (36) against hand numbers, signs and the exact cancellation of f̂; the
configuration; compile_adrc; ControllerCore runs the chosen law's kernels (measured or
estimated feedback) and reports its named internals.
"""
import math

import numpy as np
import pytest

from hsv_controller import kernels as K
from hsv_controller.adrc import ADRC_FIELDS, AdrcConfig, adrc_command, compile_adrc, load_adrc_gains
from hsv_controller.backstepping import (
    BACKSTEPPING_FIELDS,
    BacksteppingConfig,
    backstepping_command,
    backstepping_init,
    backstepping_update,
)
from hsv_controller.core import (
    ControllerCore,
    ControllerOutput,
    controller_config,
    controller_config_class,
    describe_law,
)
from hsv_controller.gains import (
    GainTable,
    gain_table_from_mapping,
    load_gain_table,
    save_gain_table,
    shipped_table_path,
)
from hsv_msgs_py.config import ConfigError, from_mapping

# Arithmetic of a few float operations: only rounding separates code from hand computation.
ROUNDING_TOL = 1e-12
# Gains just either side of a feature point (±1e-9 s) differ by slope · 2e-9 < 1e-6.
CONTINUITY_TOL = 1e-6
B0 = 2.8166          # a4 at the winged-cone design point [1/s²] (docs/model.md, "Check values")

TABLE1 = {  # the paper's Table 1, typed in again here so the shipped file is checked against it
    0.0: (71.35, 103.16), 35.0: (96.30, 19.25), 45.0: (60.58, 9.03), 55.0: (73.46, 10.21),
    75.0: (62.73, 11.69), 100.0: (67.80, 15.91), 150.0: (15.04, 19.12),
}


def test_shipped_paper_table_is_table_1():
    table = load_gain_table('paper')
    assert table.times_s == tuple(TABLE1)
    assert table.kp == tuple(v[0] for v in TABLE1.values())
    assert table.kd == tuple(v[1] for v in TABLE1.values())
    assert 'Table 1' in shipped_table_path('paper').read_text()


def test_interpolation_at_and_between_feature_points():
    table = load_gain_table('paper')
    for t, (kp, kd) in TABLE1.items():
        assert table.at(t) == (kp, kd)                       # exact at the feature points
    # 40 s is halfway between 35 and 45 s: the mean of the two rows
    kp, kd = table.at(40.0)
    assert kp == pytest.approx(0.5 * (96.30 + 60.58), abs=ROUNDING_TOL)
    assert kd == pytest.approx(0.5 * (19.25 + 9.03), abs=ROUNDING_TOL)
    # 110 s is 1/5 of the way from 100 to 150 s
    kp, kd = table.at(110.0)
    assert kp == pytest.approx(67.80 + 0.2 * (15.04 - 67.80), abs=ROUNDING_TOL)
    assert kd == pytest.approx(15.91 + 0.2 * (19.12 - 15.91), abs=ROUNDING_TOL)
    # constant outside the table
    assert table.at(-5.0) == (71.35, 103.16)
    assert table.at(1e4) == (15.04, 19.12)
    # continuity just either side of a feature point
    for t in (35.0, 45.0, 100.0):
        lo, hi = table.at(t - 1e-9), table.at(t + 1e-9)
        assert lo[0] == pytest.approx(hi[0], abs=CONTINUITY_TOL)
        assert lo[1] == pytest.approx(hi[1], abs=CONTINUITY_TOL)


def test_single_point_table_is_constant():
    table = GainTable((10.0,), (4.0,), (2.0,))
    assert table.at(0.0) == table.at(10.0) == table.at(99.0) == (4.0, 2.0)


@pytest.mark.parametrize('kwargs, match', [
    (dict(times_s=(0.0, 1.0), kp=(1.0,), kd=(1.0, 2.0)), 'lengths differ'),
    (dict(times_s=(0.0, 1.0, 1.0), kp=(1.0, 1.0, 1.0), kd=(1.0, 1.0, 1.0)), 'increase'),
    (dict(times_s=(2.0, 1.0), kp=(1.0, 1.0), kd=(1.0, 1.0)), 'increase'),
    (dict(times_s=(0.0, 1.0), kp=(1.0, -2.0), kd=(1.0, 1.0)), r'kp\[1\].*positive'),
    (dict(times_s=(0.0, 1.0), kp=(1.0, 2.0), kd=(0.0, 1.0)), r'kd\[0\].*positive'),
    (dict(times_s=(0.0, math.nan), kp=(1.0, 2.0), kd=(1.0, 1.0)), 'finite'),
    (dict(times_s=(), kp=(), kd=()), 'empty'),
])
def test_table_validation_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        GainTable(**kwargs)


def test_table_mapping_errors():
    with pytest.raises(ConfigError, match='unknown key ki'):
        gain_table_from_mapping({'times_s': [0], 'kp': [1], 'kd': [1], 'ki': [1]})
    with pytest.raises(ConfigError, match='missing key kd'):
        gain_table_from_mapping({'times_s': [0], 'kp': [1]})
    with pytest.raises(ConfigError, match='cannot read'):
        load_gain_table('/nonexistent/gains.yaml')


def test_yaml_round_trip_is_bit_exact(tmp_path):
    table = GainTable((0.0, 35.5, 150.0), (1.0 / 3.0, 2.0 ** 0.5, 123.456789012345678),
                      (math.pi, 1e-3, 7.0), {'seed': 3, 'note': 'x'})
    path = save_gain_table(table, tmp_path / 't.yaml', header='line one\nline two')
    text = path.read_text()
    assert text.startswith('# line one\n# line two\n')
    back = load_gain_table(path)
    assert back == table and back.meta == {'seed': 3, 'note': 'x'}


@pytest.mark.parametrize('form', ['standard', 'printed'])
def test_adrc_both_forms_hand_numbers(form):
    table = load_gain_table('paper')
    # t = 40 s: kp = 78.44, kd = 14.14; e = 0.05 - 0.03 = 0.02, e_dot = 0.01 - 0.05 = -0.04
    out = adrc_command(form, table, 40.0, 0.05, 0.01, 0.03, 0.05, 0.2, B0)
    assert out.e_rad == pytest.approx(0.02, abs=ROUNDING_TOL)
    assert out.e_dot_radps == pytest.approx(-0.04, abs=ROUNDING_TOL)
    assert (out.kp_ps2, out.kd_ps) == pytest.approx((78.44, 14.14), abs=ROUNDING_TOL)
    raw = 78.44 * 0.02 + 14.14 * (-0.04) - 0.2            # = 0.8032
    assert raw == pytest.approx(0.8032, abs=ROUNDING_TOL)
    expected = raw / B0 if form == 'standard' else raw
    assert out.fin_cmd_rad == pytest.approx(expected, abs=ROUNDING_TOL)
    assert adrc_command(AdrcConfig(form=form), table, 40.0, 0.05, 0.01, 0.03, 0.05, 0.2,
                        B0) == out


def test_adrc_signs():
    table = load_gain_table('paper')
    # reference above pitch, no disturbance -> nose-up; positive disturbance -> nose-down
    assert adrc_command('standard', table, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, B0).fin_cmd_rad > 0
    assert adrc_command('standard', table, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, B0).fin_cmd_rad < 0
    # standard form cancels f_hat exactly: b0 * δz + f_hat = kp e + kd ė
    out = adrc_command('standard', table, 75.0, 0.02, 0.0, 0.0, 0.0, 0.3, B0)
    assert B0 * out.fin_cmd_rad + 0.3 == pytest.approx(62.73 * 0.02, abs=ROUNDING_TOL)
    assert K.adrc_law(K.ADRC_STANDARD, 2.0, 3.0, 1.0, 1.0, 0.0, 5.0) == 1.0
    assert K.adrc_law(K.ADRC_PRINTED, 2.0, 3.0, 1.0, 1.0, 0.0, 5.0) == 5.0


def test_adrc_config():
    cfg = AdrcConfig()
    assert (cfg.form, cfg.gains, cfg.feedback) == ('standard', 'paper', 'measured')
    assert load_adrc_gains(cfg) == load_gain_table('paper')
    assert from_mapping(AdrcConfig, {'form': 'printed', 'gains': '/x/y.yaml'}).form == 'printed'
    with pytest.raises(ConfigError, match='gains'):
        AdrcConfig(gains='table2')
    with pytest.raises(ConfigError, match='form'):
        AdrcConfig(form='nonlinear')
    with pytest.raises(ConfigError, match='form'):
        adrc_command('Standard', load_gain_table('paper'), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, B0)


def test_compile_adrc_holds_the_table_as_arrays():
    table = load_gain_table('paper')
    p = compile_adrc('printed', table)
    assert p.form == K.ADRC_PRINTED and compile_adrc('standard', table).form == K.ADRC_STANDARD
    for arr, want in ((p.times_s, table.times_s), (p.kp, table.kp), (p.kd, table.kd)):
        assert arr.dtype == np.float64 and arr.flags.c_contiguous and tuple(arr) == want
    for t in (-5.0, 0.0, 40.0, 110.0, 150.0, 1e4):
        assert K.adrc_gains(p, t) == table.at(t)


# --- the node's core ------------------------------------------------------------------------

def _samples(n=200):
    rng = np.random.default_rng(3)
    for k in range(n):
        t = 0.01 * k
        yield (k * 10_000_000, 0.06 + 0.01 * math.sin(t), 0.01 * math.cos(t),
               -0.01 * math.sin(t), *(float(v) for v in rng.normal(0.0, (0.01, 0.01))),
               0.06 + 0.005 * math.sin(t), 0.0, float(rng.normal(0.0, 0.1)), B0)


@pytest.mark.parametrize('feedback', ['measured', 'estimated'])
def test_core_runs_backstepping_and_reports_its_internals(feedback):
    bcfg = BacksteppingConfig(feedback=feedback)
    core = ControllerCore(controller_config('backstepping', 100.0, bcfg))
    assert core.fields == BACKSTEPPING_FIELDS
    state = backstepping_init(bcfg)
    for t_ns, phi_r, dphi, ddphi, dy, dq, x1h, x2h, fh, b0 in _samples():
        pitch, rate = phi_r + dy, dphi + dq
        x1, x2 = (x1h, x2h) if feedback == 'estimated' else (pitch, rate)
        out = core.on_sample(t_ns, phi_r, dphi, ddphi, pitch, rate, x1h, x2h, fh, b0)
        want = backstepping_command(bcfg, state, phi_r, dphi, ddphi, x1, x2, fh, b0)
        assert isinstance(out, ControllerOutput) and out.fin_cmd_rad == want.fin_cmd_rad
        assert dict(zip(core.fields, out.internals)) == {
            'e1_rad': want.e1_rad, 'e2_radps': want.e2_radps, 'chi1_radps': want.chi1_radps,
            'chi1_dot_radps2': want.chi1_dot_radps2, 'eta_hat_radps2': state.eta_hat,
            'gamma_hat': state.gamma_hat, 'adaptive_rad': want.adaptive_rad,
            'linear_rad': want.linear_rad, 'b0_radps2': b0, 'fin_unsat_rad': want.fin_cmd_rad}
        state = backstepping_update(bcfg, state, want, core.sample_time_s)
    assert state.eta_hat > bcfg.eta_hat0                       # it did adapt
    assert describe_law(core.cfg) == core.describe() == (
        f'backstepping (eq. 25 printed, feedback {feedback}, projection on)')


@pytest.mark.parametrize('form', ['standard', 'printed'])
@pytest.mark.parametrize('feedback', ['measured', 'estimated'])
def test_core_runs_adrc_and_reports_its_internals(form, feedback):
    acfg = AdrcConfig(form=form, feedback=feedback, gains='tuned')
    core = ControllerCore(controller_config('adrc', 100.0, acfg))
    assert core.fields == ADRC_FIELDS
    table = load_gain_table('tuned')
    for t_ns, phi_r, dphi, _ddphi, dy, dq, x1h, x2h, fh, b0 in _samples():
        pitch, rate = phi_r + dy, dphi + dq
        x1, x2 = (x1h, x2h) if feedback == 'estimated' else (pitch, rate)
        out = core.on_sample(t_ns, phi_r, dphi, _ddphi, pitch, rate, x1h, x2h, fh, b0)
        want = adrc_command(form, table, t_ns / 1e9, phi_r, dphi, x1, x2, fh, b0)
        assert out.fin_cmd_rad == want.fin_cmd_rad
        assert out.internals == (want.e_rad, want.e_dot_radps, want.kp_ps2, want.kd_ps, b0,
                                 want.fin_cmd_rad)
    assert core.describe() == f'adrc (eq. 36 {form} form, gains tuned, feedback {feedback})'


def test_controller_config_holds_only_the_chosen_law():
    import dataclasses
    for law in ('backstepping', 'adrc', 'sliding_mode'):
        names = tuple(f.name for f in dataclasses.fields(controller_config_class(law)))
        assert names == ('sample_rate_hz', 'law', law, 'unrecorded_topics')
    with pytest.raises(ConfigError, match="law 'pid' is not registered: allowed backstepping"):
        controller_config_class('pid')
    with pytest.raises(ConfigError, match='law'):
        controller_config_class('adrc')(law='backstepping')      # the type is one law's
