"""The gains the generic tuner (hsv-tune) produced, as shipped: ADRC's constant-gain option and
its 'retuned' table (a tuner result read as a gain table), the old tables kept, and the
sliding-mode defaults equal to their tuning result. The eq. 36 kernels are unchanged: a
constant table runs through the same kernel as any table."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from hsv_controller.adrc import LAW as ADRC
from hsv_controller.adrc import AdrcConfig, adrc_command, describe, load_adrc_gains
from hsv_controller.core import ControllerCore, controller_config
from hsv_controller.gains import (
    GAINS_DIR,
    GainTable,
    constant_table,
    gain_table_from_mapping,
    load_gain_table,
    shipped_table_path,
)
from hsv_controller.sliding_mode import SlidingModeConfig
from hsv_msgs_py.config import ConfigError

B0 = 2.8166          # a4 at the winged-cone design point [1/s²] (docs/model.md, "Check values")
SAMPLES = [(t, 0.01 * np.sin(t), 0.003, 0.009 * np.cos(t), 0.001, 0.05 * np.sin(2 * t))
           for t in np.linspace(0.0, 150.0, 31)]   # t, φ_r, φ̇_r, x1, x2, f̂


def _result(name: str) -> dict:
    return yaml.safe_load((GAINS_DIR / name).read_text())


@pytest.mark.parametrize('name', ['retuned_adrc.yaml', 'tuned_sliding_mode.yaml'])
def test_the_shipped_tunings_flew_the_noisy_wide_draws_and_their_command_writes_them(name):
    # docs/tuning.md: tuned on 'wide' (0.01 deg pitch noise), since on the noise-free 'paper'
    # draws the optima sit on the bandwidth bound and drive the fin with any sensor noise
    res = _result(name)
    assert res['draws']['dispersion'] == 'wide' and '--dispersion wide' in res['command']
    assert res['draws']['scenario'] == 'disturbed'
    assert res['command'].endswith(f'--out src/hsv_controller/hsv_controller/gains/{name}')
    assert res['optimizer']['runs'] == res['optimizer']['candidates'] * res['draws']['draws']
    for part in ('start', 'tuned'):
        assert res['objective'][part]['failed_runs'] == 0
    assert res['objective']['tuned']['objective'] < res['objective']['start']['objective']
    for key, value in res['tuned'].items():
        lo, hi = res['bounds'][key]
        assert lo <= value <= hi


def test_constant_gains_are_a_one_point_table_through_the_same_kernel():
    cfg = AdrcConfig(gains='constant', kp_ps2=30.0, kd_ps=7.0)
    assert load_adrc_gains(cfg) == GainTable((0.0,), (30.0,), (7.0,))
    two_rows = GainTable((0.0, 150.0), (30.0, 30.0), (7.0, 7.0))
    for s in SAMPLES:        # our kernel both ways: bit for bit
        assert adrc_command('standard', load_adrc_gains(cfg), *s, B0) == \
            adrc_command('standard', two_rows, *s, B0)
    params, _ = ADRC.arrays(cfg, 0.01)
    assert list(params) == [0.0, 0.0, 1.0, 0.0, 30.0, 7.0]   # form, estimated, n, t, kp, kd
    assert describe(cfg) == ('adrc (eq. 36 standard form, gains constant kp 30, kd 7, '
                             'feedback measured)')
    # the scalars are read only with gains: constant
    assert load_adrc_gains(AdrcConfig(kp_ps2=30.0)) == load_gain_table('paper')


def test_constant_gain_defaults_and_ranges():
    d = AdrcConfig()
    assert (d.gains, d.kp_ps2, d.kd_ps) == ('paper', 25.0, 10.0)   # paper stays the default
    for bad, said in [({'kp_ps2': 0.0}, 'kp_ps2 = 0.0 is out of range: allowed (0, 10000]'),
                      ({'kd_ps': 250.0}, 'kd_ps = 250.0 is out of range: allowed (0, 200]'),
                      ({'gains': 'table2'}, "allowed 'paper', 'tuned', 'retuned', 'constant' "
                       'or a path ending in .yaml/.yml')]:
        with pytest.raises(ConfigError) as err:
            AdrcConfig(**bad)
        assert said in str(err.value) and '\n' not in str(err.value)


def test_retuned_is_the_tuner_result_and_flies_as_its_constant_gains():
    res = _result('retuned_adrc.yaml')
    kp, kd = res['tuned']['controller.adrc.kp_ps2'], res['tuned']['controller.adrc.kd_ps']
    assert res['command'].startswith('hsv-tune --law adrc --params kp_ps2,kd_ps ')
    assert res['config']['controller.adrc.gains'] == 'constant'
    assert res['objective']['tuned']['objective'] < res['objective']['start']['objective']
    table = load_gain_table('retuned')
    assert (table.times_s, table.kp, table.kd) == ((0.0,), (kp,), (kd,))
    assert table.meta['command'] == res['command']
    # 'retuned' runs exactly as 'constant' with the file's numbers (the same kernel call)
    cores = [ControllerCore(controller_config('adrc', 100.0, AdrcConfig(gains=g, **kw)))
             for g, kw in (('retuned', {}), ('constant', {'kp_ps2': kp, 'kd_ps': kd}))]
    for s in SAMPLES:
        t, phi_r, phi_r_dot, x1, x2, f_hat = s
        outs = [c.on_sample(int(round(t * 1e9)), phi_r, phi_r_dot, 0.0, x1, x2, x1, x2, f_hat,
                            B0) for c in cores]
        assert outs[0] == outs[1]


def test_the_old_tables_are_kept():
    assert load_gain_table('paper').kp[0] == 71.35            # Table 1
    assert len(load_gain_table('tuned').times_s) == 7          # hsv-tune-adrc, per point
    assert shipped_table_path('retuned').name == 'retuned_adrc.yaml'


@pytest.mark.parametrize('mapping,said', [
    ({'tuned': {'controller.adrc.kp_ps2': 10.0}}, 'a tuner result without controller.adrc.kd_ps'),
    ({'tuned': {'controller.adrc.kp_ps2': 10.0, 'controller.adrc.kd_ps': -1.0}},
     'gain table kd[0] = -1.0 must be positive'),
    ({'tuned': [1, 2]}, 'tuned must be a mapping'),
])
def test_a_bad_tuner_result_is_a_one_line_error(mapping, said):
    with pytest.raises(ConfigError) as err:
        gain_table_from_mapping(mapping, 'gain table x.yaml')
    assert said in str(err.value) and str(err.value).startswith('gain table x.yaml: ')


def test_a_tuner_result_with_kd_held_by_set_reads_it_from_config():
    t = gain_table_from_mapping({'tuned': {'controller.adrc.kp_ps2': 40.0},
                                 'config': {'controller.adrc.kp_ps2': 40.0,
                                            'controller.adrc.kd_ps': 12.0}})
    assert t == constant_table(40.0, 12.0)


def test_sliding_mode_defaults_are_its_tuning_result():
    res = _result('tuned_sliding_mode.yaml')
    assert res['command'].startswith('hsv-tune --law sliding_mode --params '
                                     'lambda_ps,k_radps2,phi_radps ')
    defaults = {f'controller.sliding_mode.{f.name}': getattr(SlidingModeConfig(), f.name)
                for f in dataclasses.fields(SlidingModeConfig)}
    assert {k: defaults[k] for k in res['tuned']} == res['tuned']      # bit for bit (repr)
    assert res['config'] == defaults
    assert res['objective']['tuned']['failed_runs'] == 0
