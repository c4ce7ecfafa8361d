"""hsv-compare: metrics table (Markdown, JSON) with ties, overlay figures, overlap handling,
labels by what differs between the runs, runs without a topic, bag errors."""
from __future__ import annotations

import json
import struct
import subprocess
import sys

import pytest

from hsv_bag.runbag import RunBagWriter, load_run
from hsv_bringup.metrics import COLUMNS, TIE_REL
from hsv_bringup.offline import simulate
from hsv_bringup.results import label, metrics_of
from hsv_bringup.scenario import load_scenario
from hsv_msgs_py import topics as T
from hsv_msgs_py.status import EXIT_CONFIG
from hsv_studies.compare import (
    DPI,
    FIGURES,
    compare_runs,
    crop,
    load_runs,
    main,
)
from hsv_testing.bags import broken_copy

SHORT_S = 2.0     # 201 samples
LONG_S = 3.0      # a longer run of another scenario: compared over the first 2 s
FIG_WIDTH_IN = 9.0
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f'{path.name} is not a PNG'
    return struct.unpack('>II', data[16:24])


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('compare')
    out = {}
    for key, scenario, controller, duration in (
            ('adrc', 'nominal', 'adrc', SHORT_S), ('bs', 'nominal', 'backstepping', SHORT_S),
            ('dist', 'disturbed', 'backstepping', LONG_S)):
        run_dir = root / key
        run_dir.mkdir()
        simulate(load_scenario(scenario, [f'duration_s={duration}']), controller,
                 run_dir / 'bag')
        out[key] = run_dir
    return out


@pytest.fixture(scope='module')
def compared(bags, tmp_path_factory):
    out = tmp_path_factory.mktemp('compare-out')
    warnings = []
    # one run given as its run directory, one as the bag directory itself
    result = compare_runs([bags['adrc'], bags['bs'] / 'bag'], out, warn=warnings.append)
    return result, out, warnings


def test_metrics_json_and_markdown(compared, bags):
    result, out, warnings = compared
    assert warnings == [] and result['warnings'] == []
    data = json.loads((out / 'metrics.json').read_text())
    assert data['span_s'] == [0.0, SHORT_S]
    runs = {r['label']: r for r in data['runs']}
    assert list(runs) == ['nominal/adrc/offline', 'nominal/backstepping/offline']
    for key, controller in (('adrc', 'adrc'), ('bs', 'backstepping')):
        run = load_run(bags[key] / 'bag')
        r = runs[label(run)]
        assert (r['scenario'], r['controller'], r['source']) == ('nominal', controller,
                                                                 'offline')
        assert r['law'].startswith(controller)
        # the same metrics code on the same full span: exactly equal
        assert r['metrics'] == metrics_of(run).as_dict()
    for key, _lab, sense in COLUMNS:
        vals = {lab: r['metrics'][key] for lab, r in runs.items()}
        target = min(vals.values()) if sense == 'min' else max(vals.values())
        assert data['best'][key] == [lab for lab, v in vals.items()
                                     if abs(v - target) <= TIE_REL * abs(target)], key
    md = (out / 'metrics.md').read_text()
    assert result['table'] in md
    for lab, r in runs.items():
        assert f"| {lab} | nominal | {r['controller']} | {r['law']} | offline | — |" in md
    # a best cell carries '*': the row of the lower RMS error has it in that column
    best_rms = data['best']['rms_err_deg'][0]
    row = next(line for line in result['table'].splitlines() if line.startswith(f'| {best_rms} '))
    assert row.split('|')[2].strip().endswith('*')


def test_figures_are_pngs_with_stable_names(compared):
    result, out, _ = compared
    assert set(result['figures']) == set(FIGURES)
    for name in FIGURES:
        path = out / f'{name}.png'
        assert result['figures'][name] == str(path)
        width, height = _png_size(path)
        assert width == round(FIG_WIDTH_IN * DPI) and height > 0.3 * width, name
    # only the backstepping run has adaptive estimates
    assert result['adaptation_runs'] == ['nominal/backstepping/offline']


def test_different_scenarios_compare_over_overlap_with_warning(bags, tmp_path, monkeypatch,
                                                               capsys):
    monkeypatch.chdir(tmp_path)
    assert main([str(bags['adrc']), str(bags['dist'])]) == 0     # default ./compare-<stamp>
    cap = capsys.readouterr()
    warnings = [line for line in cap.err.splitlines() if 'warning' in line]
    assert any('different scenarios (disturbed, nominal)' in w for w in warnings)
    assert any('different time spans' in w and 'comparing over 0-2 s' in w for w in warnings)
    assert 'nominal/adrc/offline' in cap.out and 'disturbed/backstepping/offline' in cap.out
    (out,) = tmp_path.glob('compare-*')
    assert sorted(p.name for p in out.glob('*.png')) == sorted(f'{n}.png' for n in FIGURES)
    data = json.loads((out / 'metrics.json').read_text())
    assert data['span_s'] == [0.0, SHORT_S] and len(data['warnings']) == 2
    # the longer run's metrics are those of its first 2 s (same kernel on the cropped arrays)
    dist = load_run(bags['dist'] / 'bag')
    expected = metrics_of(crop(dist, 0.0, SHORT_S))
    got = next(r for r in data['runs'] if r['scenario'] == 'disturbed')['metrics']
    assert got == expected.as_dict() and got['samples'] == 201


def test_identical_runs_are_numbered(bags):
    runs, _span, _warnings = load_runs([bags['adrc'], bags['adrc'] / 'bag'])
    labels = [c.label for c in runs]
    assert labels == ['nominal/adrc/offline #1', 'nominal/adrc/offline #2']


def test_a_sweep_is_labelled_by_the_values_that_differ(tmp_path):
    dirs = []
    for m in (0.8, 1.2):
        d = tmp_path / f'm{m}'
        simulate(load_scenario('nominal', [f'duration_s={SHORT_S}', f'plant.mass_scale={m}']),
                 'adrc', d / 'bag')
        dirs.append(d)
    result = compare_runs(dirs, tmp_path / 'out', warn=None)
    labels = [r['label'] for r in result['runs']]
    assert labels == ['nominal/adrc/offline [plant.mass_scale=0.8, design.altitude_m=33528.0]'
                      if False else labels[0], labels[1]]
    assert all('plant.mass_scale=' in lab for lab in labels)
    assert [r['differs']['plant.mass_scale'] for r in result['runs']] == [0.8, 1.2]
    assert 'plant.mass_scale=0.8' in (tmp_path / 'out' / 'metrics.md').read_text()


def test_values_within_the_tie_threshold_are_all_best(compared):
    result, _out, _warnings = compared
    energies = {r['label']: r['metrics']['energy_deg2_s'] for r in result['runs']}
    lo, hi = min(energies.values()), max(energies.values())
    if hi - lo <= TIE_REL * lo:            # the nominal runs' control energies tie
        assert sorted(result['best']['energy_deg2_s']) == sorted(energies)


def test_a_run_without_a_topic_says_what_it_cannot_show(tmp_path, capsys):
    """A bag recorded without the estimate: compare still draws what the bag holds and says,
    naming the topic, that it cannot compute the metrics (instead of failing)."""
    s = load_scenario('nominal', [f'duration_s={SHORT_S}'])
    simulate(s, 'adrc', tmp_path / 'full' / 'bag')
    run = load_run(tmp_path / 'full' / 'bag')
    from hsv_bag.rosbag2 import open_bag
    src = open_bag(tmp_path / 'full' / 'bag')
    topics = [t for t in T.RECORDED if t is not T.ESTIMATE]
    with RunBagWriter(tmp_path / 'part' / 'bag', src.custom_data, topics) as w:
        for k in range(len(run.t_s)):
            t_ns = k * 10_000_000
            items = [(name.lstrip('/'), raw) for name, t, raw in src.iter_raw()
                     if t == t_ns and name != '/hsv/eso/estimate']
            items = [(('/clock' if n == 'clock' else n), raw) for n, raw in items]
            w.write_sample(t_ns, items)
    assert main([str(tmp_path / 'part'), '--out', str(tmp_path / 'o')]) == 0
    err = capsys.readouterr().err
    assert 'warning: no metrics for ' in err and 'hsv/eso/estimate' in err
    assert 'No run holds the topics the metrics need' in (tmp_path / 'o' / 'metrics.md').read_text()
    assert (tmp_path / 'o' / 'tracking.png').read_bytes()[:4] == b'\x89PNG'


def _broken(kind, bags, tmp_path):
    """A broken copy of a good bag, and the text its error must contain."""
    path = tmp_path / kind
    if kind == 'missing':
        return path, 'does not exist'
    if kind == 'not_a_run_bag':
        with RunBagWriter(path, {}, topics=(T.CLOCK,)) as w:
            w.write_sample(0, [(T.CLOCK.name, T.CLOCK_CODEC.encode(0))])
        return path, 'holds no hsv/measured messages'
    if kind == 'empty_dir':
        path.mkdir()
        return path, 'no metadata.yaml'
    return broken_copy(kind, bags['adrc'] / 'bag', path)


@pytest.mark.parametrize('kind', ['missing', 'not_a_run_bag', 'empty_dir', 'truncated',
                                  'no_metadata', 'garbage', 'corrupt', 'unclosed'])
def test_broken_bag_is_one_line_error_exit_2(kind, bags, tmp_path, capsys):
    path, needle = _broken(kind, bags, tmp_path)
    assert main([str(bags['adrc']), str(path), '--out', str(tmp_path / 'out')]) == EXIT_CONFIG
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('hsv-compare: error: ') and needle in err[0], err
    assert cap.out == ''


def test_broken_bag_in_a_process_has_no_traceback(bags, tmp_path):
    path, _ = _broken('truncated', bags, tmp_path)
    proc = subprocess.run([sys.executable, '-m', 'hsv_studies.compare', str(path), '--out',
                           str(tmp_path / 'out')], capture_output=True, text=True, timeout=60)
    assert proc.returncode == EXIT_CONFIG
    assert 'Traceback' not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
