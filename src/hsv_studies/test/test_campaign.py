"""Dispersion campaigns: validation, seeding, executor independence, resume, re-runs, stats."""
import math

import numpy as np
import pytest
import yaml

from hsv_bringup.scenario import Scenario
from hsv_msgs_py.config import ConfigError
from hsv_studies import campaign, stats, table
from hsv_studies.campaign_results import compare_row, rerun_offline
from hsv_studies.chunks import Plan, run_chunk
from hsv_studies.dispersion import dispersion_of, load_dispersion

SHORT = ['duration_s=4.0']        # 401 samples: the feature times still shape the schedule


def _main(*args):
    return campaign.main([*args, '--quiet', '--no-figures'])


@pytest.fixture(scope='module')
def small(tmp_path_factory):
    """12 draws of the paper set, chunks of 5, all cores."""
    out = tmp_path_factory.mktemp('camp') / 'a'
    assert _main('--runs', '12', '--set', SHORT[0], '--chunk-runs', '5', '--out', str(out)) == 0
    return out


# -- dispersions --------------------------------------------------------------------------
@pytest.mark.parametrize('params,message', [
    ({'plant.mass': {'uniform': {'lo': 1, 'hi': 2}}}, 'unknown key plant.mass: allowed keys '),
    ({'plant.mass_scale': {'uniform': {'lo': -1, 'hi': 2}}},
     'plant.mass_scale = -1.0 is out of range: allowed (0, 10]'),
    ({'plant.mass_scale': {'normal': {'mean': 1, 'std': 0.1}}},
     'normal needs lo and hi inside the allowed range (0, 10]'),
    ({'plant.mass_scale': {'gauss': 1}}, 'is not a distribution: allowed a mapping with one of'),
    ({'duration_s': {'fixed': 3.0}}, 'duration_s cannot be dispersed'),
    ({'eso.form': {'uniform': {'lo': 1, 'hi': 2}}}, 'uniform needs a real-valued key'),
    ({'eso.form': {'choice': ['euler', 'rk4']}}, "eso.form = 'rk4' is not allowed"),
    ({'plant.mass_scale': {'uniform': {'lo': 1.2, 'hi': 0.8}}}, 'needs lo < hi'),
    ({'plant.noise_seed': {'integer': {'lo': 0.5, 'hi': 3}}}, 'must be whole numbers'),
    ({'plant.mass_scale': {'normal': {'mean': 1, 'std': 0.001, 'lo': 2, 'hi': 3}}},
     'has less than 0.001 of its probability'),
])
def test_bad_dispersions_are_one_line_errors(params, message):
    with pytest.raises(ConfigError) as err:
        dispersion_of({'parameters': params}, Scenario)
    assert message in str(err.value) and '\n' not in str(err.value)


def test_bad_dispersion_stops_the_command_before_any_run(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('parameters: {plant.mass_scale: {uniform: {lo: 0.8, hi: 20.0}}}\n')
    code = campaign.main(['--runs', '5', '--dispersion', str(bad), '--out', str(tmp_path / 'c')])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0] == (f'hsv-campaign: error: dispersion {bad}: plant.mass_scale = 20.0 is out of '
                      'range: allowed (0, 10]')
    assert not (tmp_path / 'c').exists()


def test_shipped_dispersions_are_valid_and_draw_in_range():
    for name in ('paper', 'wide'):
        d = load_dispersion(name, Scenario)
        for k in range(200):
            v = d.draw(7, k)
            for dist in d.parameters:
                if dist.bounds:
                    assert dist.bounds[0] <= v[dist.key] <= dist.bounds[1], (dist.key, v)


def test_a_draw_depends_on_seed_and_run_only():
    d = load_dispersion('wide', Scenario)
    children = np.random.SeedSequence(11).spawn(50)
    for k in (0, 17, 49):
        rng = np.random.default_rng(children[k])           # SeedSequence.spawn's k-th child
        expected = {p.key: p.draw(rng) for p in d.parameters}
        assert d.draw(11, k) == expected
    assert d.draw(11, 3) != d.draw(12, 3)


# -- the engine ---------------------------------------------------------------------------
def test_table_is_the_same_whatever_the_chunking_and_threads(small, tmp_path):
    other = tmp_path / 'b'
    assert _main('--runs', '12', '--set', SHORT[0], '--chunk-runs', '12', '--threads', '1',
                 '--out', str(other)) == 0
    assert (small / 'runs.csv').read_bytes() == (other / 'runs.csv').read_bytes()
    rows = table.read_rows(small / 'runs.csv')
    assert [(r['run'], r['controller']) for r in rows] == [
        (k, c) for k in range(12) for c in ('backstepping', 'adrc')]
    # Paired: both laws flew the same draw in every run.
    for k in range(12):
        a, b = (r for r in rows if r['run'] == k)
        assert a['plant.mass_scale'] == b['plant.mass_scale']


def test_a_rerun_equals_its_row_exactly(small, tmp_path):
    plan = campaign.load_plan(small)
    rows = {(r['run'], r['controller']): r for r in table.read_rows(small / 'runs.csv')}
    for k in (0, 7):
        values = plan.parsed.draw(plan.seed, k)
        for c in plan.controllers:
            run = rerun_offline(plan, values, c, tmp_path / f'{k}-{c}')
            assert compare_row(rows[k, c], run.metrics.as_dict()) == []
            assert (tmp_path / f'{k}-{c}' / 'bag' / 'metadata.yaml').exists()
    assert campaign.main(['--rerun', '3', '--out', str(small)]) == 0
    assert campaign.main(['--rerun', '12', '--out', str(small)]) == 2


def test_interrupted_campaign_resumes_to_the_same_table(small, tmp_path, monkeypatch):
    out = tmp_path / 'r'
    real = campaign.save_chunk
    calls = []

    def interrupt_after_two(o, res):
        real(o, res)
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
    monkeypatch.setattr(campaign, 'save_chunk', interrupt_after_two)
    args = ['--runs', '12', '--set', SHORT[0], '--chunk-runs', '3', '--out', str(out)]
    assert _main(*args) == 130
    assert campaign.done_runs(out) == set(range(6))
    assert not (out / 'runs.csv').exists()
    monkeypatch.setattr(campaign, 'save_chunk', real)
    assert _main(*args) == 2                       # not empty: never overwritten
    assert _main(*args[:-2], '--runs', '13', '--out', str(out), '--resume') == 2  # other plan
    assert _main(*args, '--resume') == 0
    assert (out / 'runs.csv').read_bytes() == (small / 'runs.csv').read_bytes()


def test_a_chunk_pickles_and_reports_an_invalid_draw():
    plan = campaign.make_plan('disturbed', SHORT, ['adrc'], 3, 'paper', 5)
    d = plan.to_mapping()
    d['dispersion']['parameters']['initial.speed_mps'] = {'fixed': 100.0}   # no trim there
    bad = Plan.from_mapping(d)
    out = run_chunk(bad.key(), [0, 1])
    assert list(out['status'][0]) == [-1, -1]
    assert out['errors'][0, 0].startswith('trim: no trim at altitude')
    import pickle
    assert pickle.loads(pickle.dumps(out))['runs'].tolist() == [0, 1]


def test_failures_are_flagged_and_counted(tmp_path):
    disp = tmp_path / 'strong.yaml'
    disp.write_text(yaml.safe_dump({'name': 'strong', 'parameters': {
        'plant.disturbance_amplitude_nm': {'choice': [1.5e6, 3.0e7]}}}))
    out = tmp_path / 'f'
    assert _main('--runs', '8', '--set', SHORT[0], '--dispersion', str(disp), '--controller',
                 'adrc', '--out', str(out)) == 0
    rows = table.read_rows(out / 'runs.csv')
    strong = [r for r in rows if r['plant.disturbance_amplitude_nm'] == 3.0e7]
    weak = [r for r in rows if r['plant.disturbance_amplitude_nm'] == 1.5e6]
    assert strong and weak
    assert all(r['failed'] and not r['valid'] and r['outside_fit_box'] for r in strong)
    assert not any(r['failed'] for r in weak)
    s = yaml.safe_load((out / 'summary.json').read_text())
    f = s['controllers']['adrc']['failures']
    assert f['count'] == len(strong)
    assert f['ci95'] == list(stats.clopper_pearson(len(strong), 8))


# -- statistics ---------------------------------------------------------------------------
def test_clopper_pearson_known_values():
    lo, hi = stats.clopper_pearson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 20), rel=1e-9)
    lo, hi = stats.clopper_pearson(20, 20)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 20), rel=1e-9)
    lo, hi = stats.clopper_pearson(5, 10)      # symmetric around 1/2
    assert lo == pytest.approx(1 - hi, rel=1e-9) and 0.18 < lo < 0.19


def test_paired_statistics_on_known_differences():
    a = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    b = a + np.array([0.5, 0.5, 0.5, 0.5, 0.0])        # a lower in 4 draws, one tie
    p = stats.paired(a, b, tie_rel=0.01)
    assert p.n == 5 and p.mean_diff == pytest.approx(-0.4)
    assert p.a_wins == 0.8 and p.b_wins == 0.0 and p.ties == pytest.approx(0.2)
    assert p.ci[0] < -0.4 < p.ci[1]
    rho, _ = stats.spearman(np.arange(10.0), np.arange(10.0) ** 3)
    assert rho == pytest.approx(1.0)
    assert math.isnan(stats.spearman(np.ones(5), np.arange(5.0))[0])


def test_summary_reports_each_controller_and_the_pair(small):
    s = yaml.safe_load((small / 'summary.json').read_text())
    assert set(s['controllers']) == {'backstepping', 'adrc'}
    q = s['controllers']['adrc']['metrics']['max_err_deg']
    rows = table.read_rows(small / 'runs.csv')
    peaks = table.metric_array(rows, 'adrc', 'max_err_deg')
    assert q['max'] == peaks.max() and q['p50'] == float(np.percentile(peaks, 50))
    pair = s['paired']['backstepping - adrc']['rms_err_deg']
    assert pair['n'] == 12
    assert pair['backstepping_wins'] + pair['adrc_wins'] + pair['ties'] == pytest.approx(1.0)
    text = (small / 'summary.md').read_text()
    assert '## Paired comparison: backstepping against adrc' in text


def test_worst_case_search_beats_the_campaign_and_its_rerun_agrees(tmp_path):
    out = tmp_path / 'w'
    assert _main('--runs', '6', '--set', SHORT[0], '--controller', 'adrc', '--worst-case',
                 '--generations', '2', '--out', str(out)) == 0
    s = yaml.safe_load((out / 'summary.json').read_text())
    w = s['worst_case']['adrc']
    assert w['peak_err_deg'] >= w['campaign_peak_err_deg'] > 0
    assert w['evaluations'] == 3 * 8 * 3          # (generations + 1) x popsize x keys
    plan = campaign.load_plan(out)
    for d in plan.parsed.parameters:            # inside the box
        assert d.bounds[0] <= w['values'][d.key] <= d.bounds[1]
    rerun = yaml.safe_load((out / 'worst-case' / 'adrc' / 'metrics.json').read_text())
    assert rerun['metrics']['max_err_deg'] == w['peak_err_deg']
    assert '## Worst case found by differential evolution' in (out / 'summary.md').read_text()


def test_statistics_equal_scipy_stats():
    """The scipy.special-only statistics against scipy.stats (the slow import, test only)."""
    from scipy import stats as S
    rng = np.random.default_rng(3)
    a = rng.normal(1.0, 0.2, 400)
    b = a + rng.normal(0.05, 0.1, 400)
    b[:7] = a[:7]                                  # some zero differences
    p = stats.paired(a, b, tie_rel=0.0)
    ref = S.wilcoxon(a - b, method='approx', correction=False, zero_method='wilcox')
    assert p.wilcoxon_p == pytest.approx(ref.pvalue, rel=1e-9)
    d = (a - b)
    half = S.t.ppf(0.975, 399) * d.std(ddof=1) / np.sqrt(400)
    assert p.ci[1] - p.mean_diff == pytest.approx(half, rel=1e-12)
    x = np.round(rng.normal(size=300), 1)          # ties
    y = x ** 3 + rng.normal(size=300)
    rho, pv = stats.spearman(x, y)
    r = S.spearmanr(x, y)
    assert rho == pytest.approx(r.statistic, rel=1e-12) and pv == pytest.approx(r.pvalue, rel=1e-6)
    for k, n in ((0, 50), (3, 50), (50, 50), (17, 1000)):
        lo, hi = stats.clopper_pearson(k, n)
        assert lo == pytest.approx(0.0 if k == 0 else S.beta.ppf(0.025, k, n - k + 1), rel=1e-10)
        assert hi == pytest.approx(1.0 if k == n else S.beta.ppf(0.975, k + 1, n - k), rel=1e-10)
