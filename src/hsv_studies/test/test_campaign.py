"""Dispersion campaigns: validation, seeding, executor independence, resume, re-runs, stats."""
import math

import numpy as np
import pytest
import yaml

from hsv_bringup.scenario import Scenario
from hsv_msgs_py.config import ConfigError
from hsv_studies import campaign, campaign_exec, campaign_plan, stats, table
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
    plan = campaign_plan.load_plan(small)
    rows = {(r['run'], r['controller']): r for r in table.read_rows(small / 'runs.csv')}
    for k in (0, 7):
        values = plan.parsed.draw(plan.seed, k)
        for c in plan.controllers:
            run = rerun_offline(plan, values, c, tmp_path / f'{k}-{c}')
            assert compare_row(rows[k, c], run.metrics.as_dict()) == []
            assert (tmp_path / f'{k}-{c}' / 'bag' / 'metadata.yaml').exists()
    assert campaign.main(['--rerun', '3', '--out', str(small)]) == 0
    assert campaign.main(['--rerun', '12', '--out', str(small)]) == 2


def test_interrupted_campaign_resumes_to_the_same_table(small, tmp_path, monkeypatch, capsys):
    out = tmp_path / 'r'
    real = campaign_exec.save_chunk
    calls = []

    def interrupt_after_two(o, res):
        real(o, res)
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
    monkeypatch.setattr(campaign_exec, 'save_chunk', interrupt_after_two)
    args = ['--runs', '12', '--set', SHORT[0], '--chunk-runs', '3', '--out', str(out)]
    capsys.readouterr()
    assert _main(*args) == 130
    assert campaign_plan.done_runs(out) == set(range(6))
    assert not (out / 'runs.csv').exists()
    # The command it prints continues the campaign as it stands: the plan is in campaign.yaml.
    said = capsys.readouterr().err.strip().splitlines()[-1]
    assert said == (f'hsv-campaign: interrupted: 6 of 12 runs kept in {out / "chunks"}; '
                    f'continue with: scripts/campaign.sh --resume --out {out} --no-figures')
    monkeypatch.setattr(campaign_exec, 'save_chunk', real)
    assert _main(*args) == 2                       # not empty: never overwritten
    assert _main(*args[:-2], '--runs', '13', '--out', str(out), '--resume') == 2  # other plan
    assert campaign_plan.done_runs(out) == set(range(6))
    assert _main('--resume', '--out', str(out)) == 0
    assert (out / 'runs.csv').read_bytes() == (small / 'runs.csv').read_bytes()
    assert _main(*args, '--resume') == 0           # the same options, given again: accepted
    assert (out / 'runs.csv').read_bytes() == (small / 'runs.csv').read_bytes()


def test_ctrl_c_inside_a_compiled_kernel_is_an_interrupt(tmp_path, monkeypatch, capsys):
    # A SIGINT that lands while numba's compiled batch calls back into Python comes out of the
    # dispatcher as SystemError("... returned a result with an exception set"), caused by the
    # KeyboardInterrupt (seen with a real Ctrl-C; test/test_campaign_faults.py sends one).
    def interrupted_in_numba(plan, prep, threads=None):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError('CPUDispatcher(<function run_batch>) returned a result with an '
                              'exception set') from exc
    monkeypatch.setattr(campaign_exec, 'run_prepared', interrupted_in_numba)
    out = tmp_path / 'c'
    capsys.readouterr()
    assert _main('--runs', '3', '--set', SHORT[0], '--out', str(out)) == 130
    assert capsys.readouterr().err.strip().splitlines() == [
        f'hsv-campaign: interrupted: 0 of 3 runs kept in {out / "chunks"}; continue with: '
        f'scripts/campaign.sh --resume --out {out} --no-figures']


@pytest.mark.parametrize('given,differs', [
    (['--runs', '13'], '--runs 13 differs from the campaign in {out}, which has --runs 12: '
                       'leave --runs out'),
    (['--seed', '2'], '--seed 2 differs from the campaign in {out}, which has --seed 1'),
    (['--controller', 'adrc'], '--controller adrc differs from the campaign in {out}, which has '
                               '--controller backstepping,adrc'),
    (['--dispersion', 'wide'], "--dispersion wide differs from the campaign in {out}, which has "
                               "the dispersion 'paper'"),
    (['--set', 'plant.mass_scale=1.3'], '--set plant.mass_scale=1.3 differs from the campaign '
                                        'in {out}, which has plant.mass_scale = 1.2'),
    (['--scenario', 'nominal', '--set', SHORT[0]],
     "--scenario nominal (name = 'nominal') differs from the campaign in {out}, which has "
     "name = 'disturbed' (--scenario disturbed)"),
    (['--scenario', 'disturbed'], '--scenario disturbed (duration_s = 150.0) differs from the '
                                  'campaign in {out}, which has duration_s = 4.0'),
])
def test_resume_names_the_one_option_that_differs_from_the_plan(small, given, differs, capsys):
    before = (small / 'runs.csv').read_bytes(), sorted(small.rglob('*'))
    capsys.readouterr()
    assert _main('--resume', '--out', str(small), *given) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith('hsv-campaign: error: --resume: ' + differs.format(out=small)), line
    assert ((small / 'runs.csv').read_bytes(), sorted(small.rglob('*'))) == before


def test_options_given_with_resume_that_equal_the_plan_are_accepted(small):
    plan = campaign_plan.load_plan(small)
    args = campaign.build_parser().parse_args(
        ['--resume', '--out', str(small), '--scenario', 'disturbed', '--set', SHORT[0],
         '--set', 'plant.mass_scale=1.2', '--controller', 'backstepping, adrc', '--runs', '12',
         '--dispersion', 'paper', '--seed', '1'])
    campaign_plan.check_resume(plan, args, small)                 # raises if any differs


class _Refusing:
    """A loopback port that refuses connections: bound, never listening (nothing else can take
    it meanwhile)."""

    def __enter__(self):
        import socket
        self.sock = socket.socket()
        self.sock.bind(('127.0.0.1', 0))
        return f'tcp://127.0.0.1:{self.sock.getsockname()[1]}'

    def __exit__(self, *exc):
        self.sock.close()


def test_an_unreachable_scheduler_is_one_line_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(campaign_exec, 'SCHEDULER_TIMEOUT_S', 1.0)   # the test needs no 5 s wait
    out = tmp_path / 'c'
    with _Refusing() as address:
        for _ in range(2):                          # and the same command again: the same error
            capsys.readouterr()
            assert _main('--runs', '3', '--set', SHORT[0], '--scheduler', address,
                         '--out', str(out)) == 2
            (line,) = capsys.readouterr().err.strip().splitlines()
            assert line.startswith(f'hsv-campaign: error: --scheduler {address}: no Dask '
                                   'scheduler answered within 1 s (')
            assert 'check the address and that a scheduler is running there' in line
            assert not out.exists()
        (tmp_path / 'empty').mkdir()                # an empty --out stays empty
        assert _main('--runs', '3', '--set', SHORT[0], '--scheduler', address,
                     '--out', str(tmp_path / 'empty')) == 2
        assert list((tmp_path / 'empty').iterdir()) == []


def test_a_campaign_directory_that_cannot_be_written_is_removed(tmp_path, capsys, monkeypatch):
    import errno

    def full(plan, out):
        (out / campaign_plan.PLAN_FILE).write_text('parti')
        raise OSError(errno.ENOSPC, 'No space left on device')
    monkeypatch.setattr(campaign_plan, 'save_plan', full)
    out = tmp_path / 'new' / 'c'
    capsys.readouterr()
    assert _main('--runs', '3', '--set', SHORT[0], '--out', str(out)) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f'hsv-campaign: error: cannot create --out {out}: No space left on device']
    assert list(tmp_path.iterdir()) == []


def test_a_chunk_pickles_and_reports_an_invalid_draw():
    plan = campaign_plan.make_plan('disturbed', SHORT, ['adrc'], 3, 'paper', 5)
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
    plan = campaign_plan.load_plan(out)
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


# Exact and exact-conditional p-values: we count the sign assignments in int64 and divide once
# by 2^n, scipy sums its float pmf (dyadic values, a few roundings in the sum): 1e-12 is far
# above that rounding and far below any difference of method (the normal approximation is off
# by 0.09 to 0.7 relative in these cases and by a factor 4e5 in the all-one-sided one).
WILCOXON_EXACT_REL_TOL = 1e-12
# The normal approximation: the same formula in another order of operations.
WILCOXON_NORMAL_REL_TOL = 1e-9


def _wilcoxon_cases():
    rng = np.random.default_rng(11)
    return {
        'n=50, every d < 0': (-0.01 - np.abs(rng.normal(size=50)), 'exact'),
        'n=50': (rng.normal(0.3, 1.0, 50), 'exact'),
        'n=51': (rng.normal(0.3, 1.0, 51), 'normal'),
        'n=12, ties': (np.round(rng.normal(0.5, 1.0, 12)), 'exact-conditional'),
        'n=10, zeros': (np.r_[0.0, 0.0, rng.normal(0.8, 1.0, 8)], 'exact-conditional'),
        'n=14, ties': (np.r_[1.0, 1.0, rng.normal(0.2, 1.0, 12)], 'normal'),
        'n=30, ties': (np.round(rng.normal(0.3, 1.0, 30), 1), 'normal'),
    }


@pytest.mark.parametrize('case', sorted(_wilcoxon_cases()))
def test_wilcoxon_p_is_scipys_default_method(case):
    """wilcoxon_p equals scipy.stats.wilcoxon with its defaults (method='auto': exact for n <= 50
    without ties or zeros, all 2^n sign flips for n <= 13 with them, else the normal
    approximation without continuity correction). 50 draws all won by one law: p = 2 / 2^50 =
    1.8e-15 (the normal approximation said 7.6e-10)."""
    from scipy import stats as S
    d, method = _wilcoxon_cases()[case]
    assert stats.wilcoxon_method(d) == method
    tol = WILCOXON_NORMAL_REL_TOL if method == 'normal' else WILCOXON_EXACT_REL_TOL
    assert stats.wilcoxon_p(d) == pytest.approx(S.wilcoxon(d).pvalue, rel=tol)
    if case == 'n=50, every d < 0':
        assert stats.wilcoxon_p(d) == pytest.approx(2.0 ** -49, rel=WILCOXON_EXACT_REL_TOL)
        a = np.abs(d)                       # through paired(): a law that wins all 50 draws
        assert stats.paired(a, a - d, tie_rel=0.0).wilcoxon_p == pytest.approx(
            2.0 ** -49, rel=WILCOXON_EXACT_REL_TOL)
