"""The finished campaign streamed from its chunks: runs.csv, the envelope and the summary equal
those of the in-memory assembly of every chunk at once (the reference below, as the command
did it before), whatever the order, overlap and duplicates of the chunks; one chunk is held at
a time; the table's columns give the rows' statistics and worst rows."""
import json
import math
import weakref

import numpy as np
import pytest

from hsv_bringup.metrics import METRIC_KEYS, TIE_REL
from hsv_studies import campaign, campaign_plan, external, stats, summary, table
from hsv_studies import campaign_figures as F
from hsv_studies import campaign_results as R
from hsv_studies.chunks import chunk_metrics

SHORT = 'duration_s=4.0'
RUNS = 12
# envelope_bands against numpy's percentile over the whole array: the same interpolation of the
# same column's values, only the vectorisation over the columns differs.
BANDS_RTOL = 1e-12


def _main(*args):
    return campaign.main([*args, '--quiet', '--no-figures'])


@pytest.fixture(scope='module')
def small(tmp_path_factory):
    """12 draws of the paper set in chunks of 5."""
    out = tmp_path_factory.mktemp('stream') / 'a'
    assert _main('--runs', str(RUNS), '--set', SHORT, '--chunk-runs', '5', '--out', str(out)) == 0
    return out


def assembled(plan, chunks):
    """The reference: every chunk in memory, a dict per run and law, sorted by run (each run
    once, the first copy in name order wins; runs outside the plan left out)."""
    by_run = {}
    env = {c: np.full((plan.runs, plan.windows), np.nan, dtype=np.float32)
           for c in plan.controllers}
    for ch in chunks:
        metrics = chunk_metrics(plan, ch)
        for i, k in enumerate(int(x) for x in ch['runs']):
            if k in by_run or k >= plan.runs:
                continue
            rows = []
            for ci, c in enumerate(plan.controllers):
                st = int(ch['status'][ci, i])
                rows.append(table.row_of(k, c, plan.seed, ch['draws'][i], st, metrics[ci][i],
                                         ch['errors'].get((ci, i))
                                         or R.stop_reason(plan, c, st, ch['acc'][ci, i])))
                env[c][k] = ch['env'][ci, i]
            by_run[k] = rows
    return [r for k in sorted(by_run) for r in by_run[k]], env


def _pick(chunks, runs, swap=None):
    """A chunk of the given runs taken from ``chunks``; ``swap`` {k: j}: run k's results
    replaced by run j's (its draw kept), so a copy of k that wins shows."""
    where = {int(k): (ch, i) for ch in chunks for i, k in enumerate(ch['runs'])}
    res = {'runs': np.array(runs, dtype=np.int64), 'draws': [], 'errors': {}}
    parts = {n: [] for n in ('acc', 'status', 'done', 'env')}
    for k in runs:
        ch, i = where[(swap or {}).get(k, k) % RUNS]
        res['draws'].append(where[k % RUNS][0]['draws'][where[k % RUNS][1]])
        for n in parts:
            parts[n].append(ch[n][:, i])
    for n, p in parts.items():
        res[n] = np.stack(p, axis=1)
    return res


def _copy_plan(src, dst):
    dst.mkdir()
    (dst / campaign_plan.CHUNK_DIR).mkdir()
    (dst / campaign_plan.PLAN_FILE).write_bytes((src / campaign_plan.PLAN_FILE).read_bytes())
    return campaign_plan.load_plan(dst)


def _copy_campaign(src, dst):
    """The plan and every chunk of the campaign in ``src``, in a new ``dst``."""
    plan = _copy_plan(src, dst)
    for p in R.chunk_paths(src):
        (dst / campaign_plan.CHUNK_DIR / p.name).write_bytes(p.read_bytes())
    return plan


def _without_timing(path):
    s = json.loads(path.read_text())
    s.pop('timing')
    return s


def test_the_streamed_table_is_the_assembled_one_for_the_campaign_as_written(small, tmp_path):
    plan = campaign_plan.load_plan(small)
    rows, env = assembled(plan, campaign_plan.load_chunks(small))
    table.write_rows(tmp_path / 'ref.csv', plan.parsed.keys, rows)
    assert (small / 'runs.csv').read_bytes() == (tmp_path / 'ref.csv').read_bytes()
    view, cols, streamed = R.write_table(plan, small)
    assert (small / 'runs.csv').read_bytes() == (tmp_path / 'ref.csv').read_bytes()
    for c in plan.controllers:
        np.testing.assert_array_equal(streamed[c], env[c])     # float32 copied, not computed
    # The summary of the columns is the summary the command wrote (same code, same values).
    s = summary.summarise(view, cols, {})
    assert _nan_equal(json.loads(json.dumps(s)), _without_timing(small / 'summary.json'))


def test_interleaved_duplicated_and_foreign_chunks_stream_as_assembled(small, tmp_path):
    plan = campaign_plan.load_plan(small)
    chunks = campaign_plan.load_chunks(small)
    d = tmp_path / 'mixed'
    _copy_plan(small, d)
    # Chunks of a resumed campaign interleave; a run may be in two chunks (the first in name
    # order wins: run 3 of the third chunk below, run 0 of the first); run 12 is not the plan's.
    for runs, swap in (([0, 1, 2, 8, 9], None), ([3, 4, 5, 6, 7, 10, 11], None),
                       ([3, 12, 0], {3: 4, 0: 5})):
        campaign_plan.save_chunk(d, _pick(chunks, runs, swap))
    names = [p.name for p in R.chunk_paths(d)]
    assert names == ['runs-0000000-0000009.npz', 'runs-0000003-0000000.npz',
                     'runs-0000003-0000011.npz']
    rows, env = assembled(plan, campaign_plan.load_chunks(d))
    table.write_rows(tmp_path / 'ref.csv', plan.parsed.keys, rows)
    view, cols, streamed = R.write_table(plan, d)
    assert (d / 'runs.csv').read_bytes() == (tmp_path / 'ref.csv').read_bytes()
    assert (d / 'runs.csv').read_bytes() != (small / 'runs.csv').read_bytes()   # run 3 swapped
    for c in plan.controllers:
        np.testing.assert_array_equal(streamed[c], env[c])
    s = summary.summarise(view, cols, {})
    for c in plan.controllers:          # the statistics of the reference's rows
        mine = [r for r in rows if r['controller'] == c]
        got = s['controllers'][c]
        assert _nan_equal(got['metrics'], {k: stats.quantiles(np.array([r[k] for r in mine]))
                                           for k in METRIC_KEYS})
        assert got['failures']['count'] == sum(r['failed'] for r in mine)
        assert got['outside_fit_box'] == sum(not r['valid'] for r in mine)
        assert got['worst_run']['run'] == table.worst_row(mine)['run']
        peak = np.array([r['max_err_deg'] for r in mine])
        assert _nan_equal(got['sensitivity'], {k: dict(zip(('rho', 'p'), stats.spearman(
            np.array([r[k] for r in mine], dtype=float), peak))) for k in plan.parsed.keys})
    a, b = plan.controllers
    p = stats.paired(*(np.array([r['rms_err_deg'] for r in rows if r['controller'] == c])
                       for c in (a, b)), TIE_REL)
    assert _nan_equal(s['paired'][f'{a} - {b}']['rms_err_deg']['wilcoxon_p'], p.wilcoxon_p)
    assert s['paired'][f'{a} - {b}']['rms_err_deg']['mean_diff'] == p.mean_diff


def _nan_equal(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_nan_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_nan_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return a == b


def test_each_chunk_is_read_once_and_one_is_held_at_a_time(small, monkeypatch):
    plan = campaign_plan.load_plan(small)
    read = []
    real = R.read_chunk
    monkeypatch.setattr(R, 'read_chunk', lambda p: read.append(p.name) or real(p))
    alive = weakref.WeakSet()

    class Counted(R._ChunkRows):
        def __init__(self, *args):
            super().__init__(*args)
            alive.add(self)
    monkeypatch.setattr(R, '_ChunkRows', Counted)
    held = []
    ks = []
    for k, _, _ in R.runs_in_order(plan, small):
        ks.append(k)
        held.append(len(alive))
    assert ks == list(range(RUNS))
    assert read == [p.name for p in R.chunk_paths(small)] and len(read) == 3
    assert max(held) == 1


def test_external_rows_join_each_run_as_the_chunks_stream(small, tmp_path):
    plan = campaign_plan.load_plan(small)
    d = tmp_path / 'ext'
    _copy_campaign(small, d)
    external.save_externals(d, (external.External('pd', 'python n.py'),))
    metrics = {'rms_err_deg': 0.1, 'max_err_deg': 99.0, 'iae_deg_s': 0.3, 'ise_deg2_s': 0.4,
               'itae_deg_s2': 0.5, 'energy_deg2_s': 0.6, 'fin_tv_deg': 0.7, 'sat_duty': 0.0,
               'fhat_err_rms': 0.8, 'duration_s': 1.0, 'samples': 101,
               'outside_fit_box': [], 'failed': True}
    for k in range(RUNS - 1):                        # the last one failed: no result
        r = external.run_dir(d, 'pd', k)
        r.mkdir(parents=True)
        (r / external.RESULT_FILE).write_text(json.dumps({'outcome': 'complete',
                                                          'metrics': metrics}))
    rows, _ = assembled(plan, campaign_plan.load_chunks(d))
    view, every = external.joined(plan, rows, d)
    table.write_rows(tmp_path / 'ref.csv', plan.parsed.keys, every)
    sview, cols, env = R.write_table(plan, d, envelope=False)
    assert env is None and sview.controllers == view.controllers == (*plan.controllers, 'pd')
    assert (d / 'runs.csv').read_bytes() == (tmp_path / 'ref.csv').read_bytes()
    assert cols.count('pd') == RUNS and cols.worst('pd')['run'] == RUNS - 1   # NaN: worst
    assert int(cols.column('pd', 'failed').sum()) == RUNS
    # The figures' and the worst-case search's worst draw is over the laws only.
    w, ref = cols.worst(plan.controllers), table.worst_row(rows)
    assert (w['run'], w['controller']) == (ref['run'], ref['controller'])


def test_columns_give_the_rows_worst_rows_ties_and_non_finite_first():
    rows = [{'run': k, 'controller': c, 'x': float(k), 'failed': False, 'valid': True,
             **dict.fromkeys(METRIC_KEYS, 0.5), 'max_err_deg': e}
            for k, c, e in [(0, 'a', 1.0), (0, 'b', 2.0), (1, 'a', 2.0), (1, 'b', math.nan),
                            (2, 'a', math.inf), (2, 'b', 1.0)]]
    cols = table.Columns.of_rows(('a', 'b'), ('x',), rows)
    for c in ('a', 'b'):
        assert cols.worst(c) is table.worst_row(rows, c)
        np.testing.assert_array_equal(cols.column(c, 'max_err_deg'),
                                      table.metric_array(rows, c, 'max_err_deg'))
    assert cols.worst(('a', 'b')) is table.worst_row(rows)       # run 1 b: NaN, first of inf
    assert cols.worst(('b', 'a')) is table.worst_row(rows)
    assert cols.real('a', 'x') and cols.numbers('x', ('a', 'b'))
    mixed = table.Columns.of_rows(('a',), ('x',), [rows[0], {**rows[2], 'x': 'rk4'}])
    assert not mixed.real('a', 'x') and mixed.column('a', 'x').tolist() == [0.0, 'rk4']
    flags = table.Columns.of_rows(('a',), ('x',), [{**rows[0], 'x': True}])
    assert flags.numbers('x', ('a',)) and not flags.real('a', 'x')


def test_columns_blocks_join_in_run_order(monkeypatch):
    monkeypatch.setattr(table.Columns, 'BLOCK_ROWS', 3)
    rows = [{'run': k, 'controller': 'a', 'x': k, 'failed': k % 2 == 0, 'valid': True,
             **dict.fromkeys(METRIC_KEYS, float(k))} for k in range(10)]
    cols = table.Columns.of_rows(('a',), ('x',), rows)
    assert cols.column('a', 'run').tolist() == list(range(10)) and cols.count('a') == 10
    assert cols.column('a', 'failed').sum() == 5
    assert cols.column('a', 'x').dtype == float


def test_envelope_bands_are_numpys_over_the_whole_array():
    rng = np.random.default_rng(3)
    e = rng.lognormal(size=(500, 2 * F.ENVELOPE_BLOCK + 5)).astype(np.float32)
    e[rng.random(e.shape) < 0.1] = np.nan
    e[:, 3] = np.inf
    e[::7, 4] = np.inf
    data = np.where(np.isfinite(e), e, np.nan)
    with np.errstate(all='ignore'), pytest.warns(RuntimeWarning):
        got = F.envelope_bands(e)
        ref = [np.nanpercentile(data, p, axis=0) for p in F.BANDS] + [np.nanmax(data, axis=0)]
    np.testing.assert_allclose(got, np.array(ref), rtol=BANDS_RTOL)


def test_the_figures_of_a_streamed_campaign(small, tmp_path):
    plan = campaign_plan.load_plan(small)
    d = tmp_path / 'fig'
    _copy_campaign(small, d)
    _, cols, env = R.write_table(plan, d)
    names = R.write_figures(plan, cols, env, d)
    assert all((d / 'figures' / f'{n}.png').stat().st_size > 0 for n in names)
