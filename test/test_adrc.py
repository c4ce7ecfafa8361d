"""ADRC law (36) in both forms, gain-table interpolation, validation and YAML round trip."""
import math

import pytest

from hsv_msgs_py.config import ConfigError, from_mapping
from hsv_controller.adrc import AdrcConfig, adrc_command, adrc_law, load_adrc_gains
from hsv_controller.gains import (GainTable, gain_table_from_mapping, load_gain_table,
                                  save_gain_table, shipped_table_path)

# Arithmetic of a few float operations: only rounding separates code from hand computation.
ROUNDING_TOL = 1e-12
B0 = 2.8166          # a4 at the winged-cone design point [1/s²] (hsv-model.md)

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
        assert lo[0] == pytest.approx(hi[0], abs=1e-6) and lo[1] == pytest.approx(hi[1],
                                                                                    abs=1e-6)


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
    assert (out.kp, out.kd) == pytest.approx((78.44, 14.14), abs=ROUNDING_TOL)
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
    assert adrc_law('standard', 2.0, 3.0, 1.0, 1.0, 0.0, 5.0) == pytest.approx(1.0)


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
