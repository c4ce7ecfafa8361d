"""Campaigns of any law: the third shipped law and a user's law given as ``module.path:NAME``
(``campaign_laws``, beside this file) or by an ``hsv.laws`` entry-point name fly every draw;
their rows equal the offline runner's and their re-runs (offline, in a fresh process, and
through the node graph); a law returning NaN fails its row with the reason; a spec that is not
a law is one line and writes nothing; Dask workers must import the same law."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from hsv_bringup import loop as L
from hsv_studies import campaign, campaign_plan, table
from hsv_studies.campaign_results import compare_row, rerun_offline

HERE = Path(__file__).resolve().parent
SHORT = 'duration_s=4.0'                   # 401 samples
PID, NAN = 'campaign_laws:PID', 'campaign_laws:NAN_LAW'
PID_KP = 'controller.campaign_pid.kp_ps2=20.0'    # the module law's own section, by --set
NAN_REASON = ('the loop stopped after t = 0.99 s: law campaign_nan returned a non-finite fin '
              'command at t = 1.00 s')


def _main(*args):
    return campaign.main([*args, '--quiet', '--no-figures'])


def _pythonpath(*extra: str) -> str:
    return os.pathsep.join([*extra, *filter(None, [os.environ.get('PYTHONPATH')])])


def _campaign_process(*args, pythonpath: str, timeout: float = 600):
    return subprocess.run([sys.executable, '-m', 'hsv_studies.campaign', *args], text=True,
                          capture_output=True, timeout=timeout,
                          env={**os.environ, 'PYTHONPATH': pythonpath})


@pytest.fixture(scope='module')
def on_path():
    """``campaign_laws`` importable here and in the processes the tests start."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(HERE))
        mp.setenv('PYTHONPATH', _pythonpath(str(HERE)))
        yield


@pytest.fixture(scope='module')
def mixed(on_path, tmp_path_factory):
    """8 draws of sliding_mode and the module law (its kp set by --set), chunks of 3."""
    out = tmp_path_factory.mktemp('laws') / 'm'
    assert _main('--runs', '8', '--set', SHORT, '--set', PID_KP, '--controller',
                 f'sliding_mode,{PID}', '--chunk-runs', '3', '--out', str(out)) == 0
    return out


@pytest.fixture(scope='module')
def with_nan(on_path, tmp_path_factory):
    """10 draws of adrc and the NaN law, whose t_nan_s is drawn: 1 s (the run stops) or 100 s
    (after the end: the run completes)."""
    d = tmp_path_factory.mktemp('nan')
    disp = d / 'nan.yaml'
    paper = yaml.safe_load((Path(campaign_plan.__file__).parent / 'dispersions' /
                            'paper.yaml').read_text())
    paper['parameters']['controller.campaign_nan.t_nan_s'] = {'choice': [1.0, 100.0]}
    disp.write_text(yaml.safe_dump(paper, sort_keys=False))
    out = d / 'c'
    assert _main('--runs', '10', '--set', SHORT, '--dispersion', str(disp), '--controller',
                 f'adrc,{NAN}', '--out', str(out)) == 0
    return out


def test_sliding_mode_and_a_module_law_rows_equal_the_offline_runner(mixed, tmp_path):
    from campaign_laws import INTERNALS
    rows = table.read_rows(mixed / 'runs.csv')
    assert [(r['run'], r['controller']) for r in rows] == [
        (k, c) for k in range(8) for c in ('sliding_mode', PID)]
    assert not any(r['failed'] or r['error'] for r in rows)
    plan = campaign_plan.load_plan(mixed)
    assert plan.scenario['controller']['campaign_pid'] == {'kp_ps2': 20.0}
    by = {(r['run'], r['controller']): r for r in rows}
    for k in (0, 5):
        values = plan.parsed.draw(plan.seed, k)
        for c in plan.controllers:
            run = rerun_offline(plan, values, c, tmp_path / f'{k}-{c}')
            assert compare_row(by[k, c], run.metrics.as_dict()) == []
            if c == PID:       # the section given by --set is the one the law flew
                assert run.scenario.controller.get('campaign_pid').kp_ps2 == 20.0
                assert run.info['internals'] == dict(INTERNALS)
    # the table does not depend on the chunking or the threads, for a user's law too
    other = tmp_path / 'one-chunk'
    assert _main('--runs', '8', '--set', SHORT, '--set', PID_KP, '--controller',
                 f'sliding_mode,{PID}', '--chunk-runs', '8', '--threads', '1', '--out',
                 str(other)) == 0
    assert (other / 'runs.csv').read_bytes() == (mixed / 'runs.csv').read_bytes()


def test_a_fresh_process_reruns_the_module_law_from_the_plan(mixed):
    proc = _campaign_process('--rerun', '4', '--out', str(mixed),
                             pythonpath=_pythonpath(str(HERE)))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert [line.split(': metrics ')[1] for line in lines] == [
        'equal the campaign row exactly'] * 2
    assert f'run 4 {PID}: ' in lines[1]
    # where the law's module is not importable, --rerun says so in one line, runs nothing
    bare = os.pathsep.join(p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep)
                           if p and Path(p).resolve() != HERE)
    proc = _campaign_process('--rerun', '5', '--out', str(mixed), pythonpath=bare)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f'hsv-campaign: error: {mixed / "campaign.yaml"}: law {PID}: importing campaign_laws '
        "failed: ModuleNotFoundError: No module named 'campaign_laws'"]
    assert not list((mixed / 'reruns').glob('5-*'))


def test_an_entry_point_name_flies_the_same_numbers(mixed, tmp_path):
    """The law registered as an ``hsv.laws`` entry point of an installed distribution (a
    dist-info on the path, as pip leaves it) is named by its name alone."""
    site = tmp_path / 'site'
    info = site / 'campaign_pid_law-0.1.dist-info'
    info.mkdir(parents=True)
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: campaign-pid-law\n'
                                   'Version: 0.1\n')
    (info / 'entry_points.txt').write_text(f'[hsv.laws]\ncampaign_pid = {PID}\n')
    out = tmp_path / 'ep'
    proc = _campaign_process('--runs', '8', '--set', SHORT, '--set', PID_KP, '--controller',
                             'campaign_pid', '--out', str(out), '--quiet', '--no-figures',
                             pythonpath=_pythonpath(str(site), str(HERE)))
    assert proc.returncode == 0, proc.stderr
    mine = [r for r in table.read_rows(out / 'runs.csv')]
    theirs = [r for r in table.read_rows(mixed / 'runs.csv') if r['controller'] == PID]
    assert [r['controller'] for r in mine] == ['campaign_pid'] * 8
    assert [{**r, 'controller': ''} for r in mine] == [{**r, 'controller': ''} for r in theirs]


def test_a_law_returning_nan_fails_its_row_with_the_reason(with_nan, tmp_path):
    rows = table.read_rows(with_nan / 'runs.csv')
    stops = [r for r in rows if r['controller'] == NAN
             and r['controller.campaign_nan.t_nan_s'] == 1.0]
    flies = [r for r in rows if r not in stops]
    assert stops and len(flies) > 10
    for r in stops:
        assert (r['status'], r['failed'], r['t_end_s'], r['error']) == (
            L.STATUS_LAW_NONFINITE, True, 0.99, NAN_REASON)
    assert all(r['status'] == 0 and not r['failed'] and r['error'] == '' for r in flies)
    s = json.loads((with_nan / 'summary.json').read_text())
    assert s['controllers'][NAN]['failures']['count'] == len(stops)
    assert s['controllers']['adrc']['failures']['count'] == 0
    # the re-run of a stopped row stops the same way, with the same metrics
    plan = campaign_plan.load_plan(with_nan)
    k = stops[0]['run']
    run = rerun_offline(plan, plan.parsed.draw(plan.seed, k), NAN, tmp_path / 'r')
    assert compare_row(stops[0], run.metrics.as_dict()) == [] and run.failure == NAN_REASON
    assert campaign.main(['--rerun', str(k), '--out', str(with_nan)]) == 0


def test_the_worst_case_search_takes_any_law(on_path, tmp_path):
    out = tmp_path / 'w'
    assert _main('--runs', '4', '--set', SHORT, '--controller', f'sliding_mode,{PID}',
                 '--worst-case', '--generations', '1', '--out', str(out)) == 0
    s = json.loads((out / 'summary.json').read_text())
    for c in ('sliding_mode', PID):
        w = s['worst_case'][c]
        assert w['peak_err_deg'] >= w['campaign_peak_err_deg'] > 0
        rerun = json.loads((out / 'worst-case' / c / 'metrics.json').read_text())
        assert rerun['metrics']['max_err_deg'] == w['peak_err_deg']      # re-run in full


@pytest.mark.parametrize('spec,message', [
    ('nosuch', "--controller nosuch: law 'nosuch' is not registered: allowed backstepping, "
               'adrc, sliding_mode'),
    ('adrc,adrc', '--controller adrc,adrc: adrc is given twice: allowed each law once'),
    (f'adrc,{PID},{PID}', f'{PID} is given twice: allowed each law once'),
    ('campaign_laws:MISSING', 'law campaign_laws:MISSING: module campaign_laws has no '
                              'attribute MISSING'),
    ('no_such_module_zz:LAW', 'importing no_such_module_zz failed: ModuleNotFoundError'),
    ('campaign_laws:NOT_A_LAW', 'is not a hsv_controller.law.ControlLaw'),
    ('', "--controller '': no controller given: allowed a comma-separated list of laws"),
])
def test_a_controller_that_is_not_a_law_is_one_line_and_writes_nothing(on_path, spec, message,
                                                                        tmp_path, capsys):
    out = tmp_path / 'c'
    assert _main('--runs', '3', '--set', SHORT, '--controller', spec, '--out', str(out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('hsv-campaign: error: ') and message in err[0], err
    assert not out.exists()


def test_a_module_laws_section_is_checked_like_any_other(on_path, tmp_path, capsys):
    out = tmp_path / 'c'
    assert _main('--runs', '3', '--controller', PID, '--set',
                 'controller.campaign_pid.kp_ps2=-1.0', '--out', str(out)) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert 'controller.campaign_pid.kp_ps2 = -1.0 is out of range: allowed [0, 10000]' in line
    assert not out.exists()


@pytest.mark.ros
def test_graph_reruns_of_any_law_equal_their_rows(mixed, with_nan):
    """``--rerun K --graph``: sliding_mode and the module law (imported by the controller
    node) equal their rows; the NaN law's node stops at the sample its row stopped at."""
    path = _pythonpath(str(HERE))
    proc = _campaign_process('--rerun', '2', '--graph', '--out', str(mixed), pythonpath=path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert [line.split(': metrics ')[1] for line in lines] == [
        'equal the campaign row exactly'] * 2, lines
    k = next(r['run'] for r in table.read_rows(with_nan / 'runs.csv') if r['status'] > 0)
    proc = _campaign_process('--rerun', str(k), '--graph', '--out', str(with_nan),
                             pythonpath=path)
    assert proc.returncode == 0, proc.stderr
    adrc, nan = proc.stderr.strip().splitlines()
    assert adrc.endswith('metrics equal the campaign row exactly')
    assert nan.endswith(f'the node graph stopped as the campaign row did (row: {NAN_REASON}; '
                        'node graph: controller node exited with code 3: law campaign_nan '
                        'returned fin_cmd_rad = nan at t = 1.00 s (sample 100))'), nan


# -- Dask: every worker imports the plan's laws ------------------------------------------------
def _cluster(sup, d: Path, worker_pythonpath: str) -> str:
    dask = [sys.executable, '-m', 'distributed.cli.dask_scheduler']
    sched_file = d / 'scheduler.json'
    sup.start('scheduler', [*dask, '--host', '127.0.0.1', '--port', '0', '--dashboard-address',
                            '127.0.0.1:0', '--scheduler-file', str(sched_file)])
    deadline = time.monotonic() + 60
    while not sched_file.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    address = json.loads(sched_file.read_text())['address']
    sup.start('worker', [sys.executable, '-m', 'distributed.cli.dask_worker', address,
                         '--nthreads', '1', '--no-nanny', '--host', '127.0.0.1',
                         '--dashboard-address', '127.0.0.1:0', '--name', 'w0'],
              env={'PYTHONPATH': worker_pythonpath})
    from distributed import Client
    with Client(address, timeout='30s') as c:
        c.wait_for_workers(1, timeout=60)
    return address


@pytest.mark.slow
def test_dask_workers_run_a_module_law_they_can_import(mixed, tmp_path):
    from hsv_bringup.supervisor import Supervisor
    plan = ['--runs', '8', '--set', SHORT, '--set', PID_KP, '--controller',
            f'sliding_mode,{PID}', '--chunk-runs', '3', '--quiet', '--no-figures']
    here = _pythonpath(str(HERE))
    bare = os.pathsep.join(p for p in here.split(os.pathsep) if Path(p).resolve() != HERE)
    with Supervisor(log_dir=tmp_path) as sup:          # a worker without the law's module
        address = _cluster(sup, tmp_path, bare)
        proc = _campaign_process(*plan, '--scheduler', address, '--out', str(tmp_path / 'x'),
                                 pythonpath=here)
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith(f'hsv-campaign: error: --scheduler {address}: worker tcp://127.0.0.1:')
    assert line.endswith(f'cannot load the controllers: law {PID}: importing campaign_laws '
                         "failed: ModuleNotFoundError: No module named 'campaign_laws' (a law "
                         'must be importable on every worker: docs/campaigns.md)'), line
    assert not (tmp_path / 'x').exists()
    d = tmp_path / 'good'
    d.mkdir()
    with Supervisor(log_dir=d) as sup:                 # a worker that imports it
        address = _cluster(sup, d, here)
        proc = _campaign_process(*plan, '--scheduler', address, '--out', str(tmp_path / 'y'),
                                 pythonpath=here)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / 'y' / 'runs.csv').read_bytes() == (mixed / 'runs.csv').read_bytes()
