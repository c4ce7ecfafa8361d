"""The generic tuner (hsv_studies.tune, hsv-tune): on a tiny budget the same seed gives the same
result; a bad --law, --params or --bounds is one line, exit 2, nothing written; the objective
responds to worse gains (corners of the box, a law that breaks) and the shipped tuned values
beat them, and on the noisy 'wide' draws they beat the noise-free optimum; an ADRC result is a
gain table; a user's module.path:NAME law is tuned too."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml

from hsv_controller.gains import load_gain_table
from hsv_controller.sliding_mode import SlidingModeConfig
from hsv_studies import tune
from hsv_studies import tune_objective as O

# Short runs (2 s, 201 samples) and two draws: seconds, not minutes.
TINY = ['--set', 'duration_s=2.0', '--draws', '2', '--maxiter', '2', '--popsize', '2', '--quiet']
SM = ['--law', 'sliding_mode', '--params', 'lambda_ps,k_radps2,phi_radps',
      '--bounds', '0.5:20,0.01:10,0.001:1']
# The tuned values come out of scipy's mutation arithmetic (floating point outside our
# kernels): equal runs agree to rounding, on one machine bit for bit.
SCIPY_REL_TOL = 1e-12


def _tune(tmp_path, name, *args):
    out = tmp_path / name
    assert tune.main([*args, '--out', str(out)]) == 0
    return yaml.safe_load(out.read_text())


def test_same_seed_same_result_and_the_file_says_how(tmp_path, capsys):
    a = _tune(tmp_path, 'a.yaml', *SM, *TINY, '--seed', '3')
    b = _tune(tmp_path, 'b.yaml', *SM, *TINY, '--seed', '3')
    keys = ['controller.sliding_mode.lambda_ps', 'controller.sliding_mode.k_radps2',
            'controller.sliding_mode.phi_radps']
    assert list(a['tuned']) == keys
    np.testing.assert_allclose([a['tuned'][k] for k in keys], [b['tuned'][k] for k in keys],
                               rtol=SCIPY_REL_TOL)
    for part in ('start', 'tuned'):
        np.testing.assert_allclose(a['objective'][part]['objective'],
                                   b['objective'][part]['objective'], rtol=SCIPY_REL_TOL)
    # the optimum is the population's best, never worse than the start here
    assert a['objective']['tuned']['objective'] < a['objective']['start']['objective']
    for k, (lo, hi) in zip(keys, [(0.5, 20.0), (0.01, 10.0), (0.001, 1.0)]):
        assert a['bounds'][k] == [lo, hi] and lo <= a['tuned'][k] <= hi
        assert a['config'][k] == a['tuned'][k]
    assert a['config']['controller.sliding_mode.feedback'] == 'measured'
    assert a['command'].startswith('hsv-tune --law sliding_mode --params ')
    assert a['draws'] == {'scenario': 'disturbed', 'dispersion': 'paper', 'seed': 3,
                          'draws': 2, 'rule': a['draws']['rule']}
    opt = a['optimizer']
    assert (opt['rng'], opt['maxiter'], opt['popsize'], opt['updating'], opt['workers'],
            opt['polish']) == (3, 2, 2, 'deferred', 1, False)
    # 6 members (2 per parameter), the initial generation and 2 more, each on 2 draws
    assert (opt['candidates'], opt['runs']) == (18, 36)
    assert 'wrote' in capsys.readouterr().out


def _problem(*args):
    return tune._problem(tune._parser().parse_args([*args, '--out', 'unused.yaml']))


def test_the_objective_responds_to_worse_gains_and_the_shipped_values_beat_the_corners():
    problem = _problem(*SM, '--set', 'duration_s=10.0', '--draws', '2')
    d = SlidingModeConfig()
    shipped = [d.lambda_ps, d.k_radps2, d.phi_radps]
    slow = [2.0, 0.5, 0.2]               # a slow surface and a wide layer
    sluggish = [0.5, 0.01, 1.0]          # the slowest corner: the loop loses the reference
    chatter = [20.0, 10.0, 0.001]        # a layer far too thin for 100 Hz: bang-bang fin
    # the optimum of the noise-free 'paper' draws, on the bandwidth bound (docs/tuning.md)
    paper_optimum = [20.0, 0.515, 0.00549]
    e = O.evaluate(problem, np.array([shipped, slow, sluggish, chatter, paper_optimum]).T)
    j_shipped, j_slow, j_sluggish, j_chatter, j_paper_optimum = e['objective']
    assert j_shipped < min(j_slow, j_sluggish, j_chatter)
    assert e['rms_err_deg'][1] > 5 * e['rms_err_deg'][0]            # the error term sees it
    assert list(e['failed']) == [0, 0, 2, 0, 0]
    assert j_sluggish == O.BREAKDOWN_DEG     # flew to the end, but beyond 5 deg: failed
    assert e['sat_duty'][3] > 0.1 and e['fin_rate_degps'][3] > 100   # the fin terms see it
    assert e['sat_duty'][0] == 0.0
    # one candidate alone scores what it scores in a population
    assert O.summary(problem, shipped)['objective'] == j_shipped
    # The shipped values were tuned on 'wide' (0.01 deg pitch noise): without noise the
    # bandwidth-bound optimum tracks closer and wins; with it, it drives the fin with the noise
    # and the fin-rate term makes it lose to the shipped values.
    assert j_paper_optimum < j_shipped
    noisy = _problem(*SM, '--set', 'duration_s=10.0', '--draws', '2', '--dispersion', 'wide')
    w = O.evaluate(noisy, np.array([shipped, paper_optimum]).T)
    assert w['objective'][0] < w['objective'][1]
    assert w['fin_rate_degps'][1] > 10 * w['fin_rate_degps'][0]
    assert w['rms_err_deg'][1] < w['rms_err_deg'][0]     # the noise chaser tracks closer


NAN_LAW = textwrap.dedent('''
    """A test law: ADRC's standard form at kp 25, kd 10 for gain <= 5, NaN for gain > 5."""
    import dataclasses
    import math
    from hsv_controller.law import ControlLaw
    from hsv_msgs_py.config import param

    @dataclasses.dataclass(frozen=True)
    class Cfg:
        gain: float = param(1.0, doc='above 5 the law returns NaN', lo=0.0, hi=10.0)
        mode: str = param('a', doc='a choice (not tunable)', choices=('a', 'b'))

    def step(p, s, u, out):
        out[0] = p[0]
        if p[0] > 5.0:
            return math.nan
        e, e_dot = u.phi_r_rad - u.pitch_rad, u.phi_r_dot_radps - u.rate_radps
        return (25.0 * e + 10.0 * e_dot - u.f_hat_radps2) / u.b0_radps2

    LAW = ControlLaw(name='tune_nan_law', config=Cfg, step=step, internals=(('gain', '-'),))
''')


@pytest.fixture
def nan_law(tmp_path, monkeypatch):
    (tmp_path / 'tune_nan_law.py').write_text(NAN_LAW)
    monkeypatch.syspath_prepend(str(tmp_path))
    return 'tune_nan_law:LAW'


def test_a_failed_run_scores_the_breakdown_cost_and_a_module_law_is_tuned(nan_law, tmp_path):
    problem = _problem('--law', nan_law, '--params', 'gain', '--bounds', '0:10',
                       '--set', 'duration_s=2.0', '--draws', '2')
    e = O.evaluate(problem, np.array([[1.0, 8.0]]))
    assert list(e['failed']) == [0, 2]
    assert e['objective'][1] == 2 * O.BREAKDOWN_DEG      # NaN at sample 0: done = 0
    assert e['objective'][0] < O.BREAKDOWN_DEG
    res = _tune(tmp_path, 'nan.yaml', '--law', nan_law, '--params', 'gain', '--bounds', '0:10',
                *TINY)
    assert res['law'] == 'tune_nan_law' and res['objective']['tuned']['failed_runs'] == 0
    assert res['tuned']['controller.tune_nan_law.gain'] <= 5.0


def test_an_adrc_result_is_a_constant_gain_table(tmp_path):
    res = _tune(tmp_path, 'adrc.yaml', '--law', 'adrc', '--params', 'kp_ps2,kd_ps',
                '--bounds', '1:400,1:150', '--set', 'controller.adrc.gains=constant', *TINY)
    table = load_gain_table(tmp_path / 'adrc.yaml')
    assert table.times_s == (0.0,)
    assert table.kp == (res['tuned']['controller.adrc.kp_ps2'],)
    assert table.kd == (res['tuned']['controller.adrc.kd_ps'],)
    assert table.meta['command'] == res['command']


@pytest.mark.parametrize('args,said', [
    (['--law', 'nope', '--params', 'a', '--bounds', '0:1'], "law 'nope' is not registered"),
    (['--law', 'sliding_mode', '--params', 'gain', '--bounds', '0:1'],
     "--params 'gain' is not a parameter of law sliding_mode: allowed lambda_ps, k_radps2, "
     'phi_radps'),
    (['--law', 'sliding_mode', '--params', 'feedback', '--bounds', '0:1'],
     "--params 'feedback' of law sliding_mode is a str, not a real-valued parameter"),
    (['--law', 'sliding_mode', '--params', 'k_radps2,k_radps2', '--bounds', '0:1,0:1'],
     'names a parameter twice'),
    (['--law', 'sliding_mode', '--params', 'lambda_ps,k_radps2', '--bounds', '1:2'],
     "--bounds '1:2' gives 1 bound(s) for 2 parameter(s) lambda_ps,k_radps2"),
    (['--law', 'sliding_mode', '--params', 'lambda_ps', '--bounds', '0:50'],
     "--bounds '0:50': controller.sliding_mode.lambda_ps = 0.0 is out of range: allowed "
     '(0, 100] 1/s'),
    (['--law', 'sliding_mode', '--params', 'lambda_ps', '--bounds', '1:500'],
     'controller.sliding_mode.lambda_ps = 500.0 is out of range'),
    (['--law', 'sliding_mode', '--params', 'lambda_ps', '--bounds', '5:1'],
     "--bounds '5:1' for lambda_ps: allowed lo < hi"),
    (['--law', 'sliding_mode', '--params', 'lambda_ps', '--bounds', 'x:1'],
     "--bounds lo of lambda_ps 'x' is not a number"),
    (['--law', 'sliding_mode', '--params', 'lambda_ps', '--bounds', '1-5'],
     "--bounds '1-5' for lambda_ps is not lo:hi"),
    (['--law', 'adrc', '--params', 'kp_ps2', '--bounds', '1:2e4'],
     'controller.adrc.kp_ps2 = 20000.0 is out of range: allowed (0, 10000] 1/s^2'),
    ([*SM, '--draws', '0'], '--draws 0 is not allowed: allowed a whole number >= 1'),
    ([*SM, '--set', 'plant.mass_scale=-1'], 'plant.mass_scale = -1.0 is out of range'),
    ([*SM, '--dispersion', 'nope'], 'dispersion'),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(args, said, tmp_path, capsys):
    out = tmp_path / 'r.yaml'
    assert tune.main([*args, '--out', str(out), '--quiet']) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('hsv-tune: error: '), cap.err
    assert said in lines[0], lines[0]
    assert cap.out == '' and list(tmp_path.iterdir()) == []


def test_the_command_line_exits_2_on_a_bound_outside_the_declared_range(tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'hsv_studies.tune', '--law', 'sliding_mode',
                           '--params', 'phi_radps', '--bounds', '0.01:200', '--out', 'r.yaml'],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ''
    assert proc.stderr == ("hsv-tune: error: --bounds '0.01:200': controller.sliding_mode."
                           'phi_radps = 200.0 is out of range: allowed (0, 100] rad/s\n')
    assert list(tmp_path.iterdir()) == []
