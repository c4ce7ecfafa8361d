"""Black-box controller nodes in campaigns (``hsv-campaign --external NAME='COMMAND'``).

The node is test/_external_pd.py: plain rclpy and standard messages, nothing of the project
(docs/own-controller.md's example), started by the campaign for every draw in the draw's own
node graph (``--controller none``, a ROS domain of its own). It computes the PD law of
examples/pd_law (``pd_law:LAW``, pd_example) with the same floating-point operations in the same
order, and the graph is driven by data, not by time: flown beside the compiled loop on the same
draws, its rows equal pd_example's bit for bit. Misbehaving nodes (a crash, a hang that ignores
SIGINT and SIGTERM, a node that never announces itself, a slow one) each make a failed row
with the reason, the campaign goes on, and no process is left behind. Ctrl-C mid-way stops every
graph and the printed command completes the campaign. Bad ``--external`` values are one line,
exit 2, nothing written.
"""
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hsv_bag.runbag import load_run
from hsv_bringup.metrics import METRIC_KEYS
from hsv_bringup.results import run_info_of
from hsv_bringup.rosenv import DOMAIN_ID_RANGE
from hsv_bringup.supervisor import Supervisor
from hsv_studies import table
from hsv_studies.external import STATUS_EXTERNAL_FAILED

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
CAMPAIGN = [sys.executable, '-m', 'hsv_studies.campaign']
NODE = [sys.executable, str(REPO / 'test' / '_external_pd.py')]
SHORT = ['--set', 'duration_s=2.0', '--quiet', '--no-figures']   # 201 samples a run
WAIT_S = 600.0            # bound of every campaign (a hang fails the test; no speed is asserted)
# Start-up allowance of the misbehaviour campaign: a Python rclpy node is ready in ~2 s here;
# 'late' never is, so the test waits this long for it.
READY_TIMEOUT_S = 20


def _env() -> dict[str, str]:
    """This environment with examples/pd_law importable (``--controller pd_law:LAW``)."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO / 'examples' / 'pd_law'),
                                                      env.get('PYTHONPATH')]))
    return env


def _node(*args: str) -> str:
    return shlex.join([*NODE, *args])


def _campaign(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CAMPAIGN, *args], capture_output=True, text=True, timeout=WAIT_S,
                          env=_env())


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)    # a background job inherits it ignored


def _left_behind(marker: str) -> list[str]:
    """Live processes (not zombies) whose command line or environment names ``marker`` (the
    test's directory: every run process and forked node has it in its command line, every
    user's node and its children in ``HSV_RUN_DIR``)."""
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmd = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
            environ = (entry / 'environ').read_bytes().decode(errors='replace')
            state = (entry / 'stat').read_text().rsplit(')', 1)[1].split()[0]
        except OSError:
            continue
        if (marker in cmd or marker in environ) and state not in ('Z', 'X'):
            found.append(f'{entry.name}: {cmd}')
    return found


def _by(rows: list[dict], controller: str) -> dict[int, dict]:
    return {r['run']: r for r in rows if r['controller'] == controller}


def _assert_pd_equals_pd_example(rows: list[dict], runs: int) -> None:
    ext, law, bs = _by(rows, 'pd'), _by(rows, 'pd_law:LAW'), _by(rows, 'backstepping')
    assert sorted(ext) == list(range(runs))
    for k in range(runs):
        assert ext[k]['status'] == 0 and not ext[k]['failed'] and ext[k]['error'] == ''
        # Paired: the same draw values as the laws of --controller.
        assert {c: v for c, v in ext[k].items() if c != 'controller'} \
            == {c: v for c, v in law[k].items() if c != 'controller'}
        assert ext[k]['plant.mass_scale'] == bs[k]['plant.mass_scale']
        assert all(ext[k][m] == law[k][m] for m in METRIC_KEYS)


def test_an_external_pd_node_flies_a_campaign_beside_backstepping(tmp_path):
    out = tmp_path / 'c'
    proc = _campaign('--controller', 'backstepping,pd_law:LAW', '--runs', '4', '--out', str(out),
                     '--external', f'pd={_node()}', '--graph-jobs', '2', *SHORT)
    assert proc.returncode == 0, proc.stderr
    rows = table.read_rows(out / 'runs.csv')
    assert [r['controller'] for r in rows[:3]] == ['backstepping', 'pd_law:LAW', 'pd']
    assert len(rows) == 12
    _assert_pd_equals_pd_example(rows, 4)
    domains = set()
    for k in range(4):                    # every run's bag kept, the controller named in it
        d = out / 'runs' / 'pd' / str(k)
        res = json.loads((d / 'external.json').read_text())
        assert res['outcome'] == 'complete' and res['t_s'] == 2.0
        domains.add(res['domain_id'])
        info = run_info_of(load_run(d / 'bag'))
        assert info['controller'] == 'pd' and info['source'] == 'node graph'
        assert (d / 'logs' / 'external.log').read_text().strip().endswith(
            'run ended: complete')
    assert domains <= set(DOMAIN_ID_RANGE)
    s = json.loads((out / 'summary.json').read_text())
    assert s['plan']['controllers'] == ['backstepping', 'pd_law:LAW', 'pd']
    assert s['paired']['backstepping - pd']['rms_err_deg']['n'] == 4
    assert s['external']['controllers']['pd']['complete'] == 4
    assert s['external']['timing']['runs'] == 4
    assert '## External controllers' in (out / 'summary.md').read_text()
    assert _left_behind(str(tmp_path)) == []


def test_crashing_hanging_and_never_ready_nodes_fail_their_runs_and_leave_nothing(tmp_path):
    out, pids = tmp_path / 'c', tmp_path / 'pids'
    mine = ['--pid-file', str(pids)]
    proc = _campaign('--controller', 'backstepping', '--runs', '1', '--out', str(out),
                     '--external', f'crash={_node(*mine, "--crash-at-step", "50")}',
                     '--external', f'hang={_node(*mine, "--hang-at-step", "50")}',
                     '--external', f'late={_node(*mine, "--never-ready")}',
                     '--external', f'pd={_node(*mine)}',
                     '--graph-jobs', '2', '--ready-timeout', str(READY_TIMEOUT_S), *SHORT)
    assert proc.returncode == 0, proc.stderr
    rows = {r['controller']: r for r in table.read_rows(out / 'runs.csv')}
    assert list(rows) == ['backstepping', 'crash', 'hang', 'late', 'pd']
    assert rows['backstepping']['status'] == 0 and rows['pd']['status'] == 0   # it went on
    assert not rows['pd']['failed']
    for name in ('crash', 'hang', 'late'):
        assert rows[name]['status'] == STATUS_EXTERNAL_FAILED and rows[name]['failed']
    assert re.fullmatch(r'external node exited with code 1 at t = \d\.\d\d s: RuntimeError: '
                        r'simulated crash at step 50', rows['crash']['error']), rows['crash']
    assert rows['hang']['error'].startswith('external node stopped answering: recorder node '
                                            'exited with code 4: watchdog: ')
    assert 'hsv/fin_cmd (from controller) went silent: last step 49' in rows['hang']['error']
    assert rows['late']['error'].startswith(
        f'external node not ready within {READY_TIMEOUT_S} s (--ready-timeout): it never '
        'announced "controller" on hsv/run/ready')
    for name in ('crash', 'hang'):        # the bag of a failed run is kept, closed, readable
        run = load_run(out / 'runs' / name / '0' / 'bag')
        assert run.counts['hsv/measured'] in (50, 51)
    summary = (out / 'summary.md').read_text()
    assert '| hang | #0 | external node stopped answering' in summary
    # The nodes (the hanging one and its child ignore SIGINT and SIGTERM) are all gone.
    started = [int(p) for p in pids.read_text().split()]
    assert len(started) == 5              # four nodes and the hanging one's child
    assert [p for p in started if Path(f'/proc/{p}').exists()
            and (Path(f'/proc/{p}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z')] == []
    assert _left_behind(str(tmp_path)) == []


def test_a_slow_node_meets_the_run_timeout(tmp_path):
    out = tmp_path / 'c'
    # 1 s a step (under the 5 s watchdog): 200 steps cannot fit in 15 s.
    proc = _campaign('--controller', 'backstepping', '--runs', '1', '--out', str(out),
                     '--external', f'slow={_node("--step-delay-s", "1.0")}',
                     '--run-timeout', '15', *SHORT)
    assert proc.returncode == 0, proc.stderr
    row = _by(table.read_rows(out / 'runs.csv'), 'slow')[0]
    assert row['status'] == STATUS_EXTERNAL_FAILED
    assert row['error'].startswith('run timeout: not complete after 15 s (--run-timeout), at '
                                   't = '), row['error']
    assert row['error'].endswith(' of 2 s')
    assert _left_behind(str(tmp_path)) == []


@pytest.mark.slow
def test_ctrl_c_stops_every_graph_and_the_printed_command_completes(tmp_path):
    out = tmp_path / 'c'
    proc = subprocess.Popen([*CAMPAIGN, '--controller', 'backstepping,pd_law:LAW', '--runs',
                             '4', '--out', str(out), '--external', f'pd={_node()}',
                             '--graph-jobs', '2', *SHORT], stderr=subprocess.PIPE, text=True,
                            env=_env(), preexec_fn=_sigint_default)
    deadline = time.monotonic() + WAIT_S
    while not (out / 'runs' / 'pd' / '0' / 'bag').exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)       # graphs are running
    _, err = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 130, err
    assert 'Traceback' not in err, err
    (line,) = err.strip().splitlines()
    command = line.split('; continue with: ')[1]
    assert command == f'scripts/campaign.sh --resume --out {out} --no-figures --graph-jobs 2'
    assert _left_behind(str(tmp_path)) == []
    assert not (out / 'runs.csv').exists()
    resumed = _campaign(*shlex.split(command)[1:], '--quiet')
    assert resumed.returncode == 0, resumed.stderr
    _assert_pd_equals_pd_example(table.read_rows(out / 'runs.csv'), 4)
    assert _left_behind(str(tmp_path)) == []


@pytest.mark.slow
def test_external_runs_on_dask_workers(tmp_path):
    """One worker with two threads on 127.0.0.1: each task runs a graph in its own domain and
    sends the run directory back; the rows are the same as in this process."""
    from hsv_testing.dask import WORKER, start_scheduler
    with Supervisor(log_dir=tmp_path) as sup:
        _sched, address = start_scheduler(sup, tmp_path)
        sup.start('worker', [*WORKER, address, '--nthreads', '2', '--no-nanny', '--host',
                             '127.0.0.1', '--dashboard-address', '127.0.0.1:0'],
                  env={'PYTHONPATH': _env()['PYTHONPATH']})
        out = tmp_path / 'c'
        proc = _campaign('--controller', 'backstepping,pd_law:LAW', '--runs', '4', '--out',
                         str(out), '--external', f'pd={_node()}', '--scheduler', address,
                         *SHORT)
        assert proc.returncode == 0, proc.stderr
    _assert_pd_equals_pd_example(table.read_rows(out / 'runs.csv'), 4)
    s = json.loads((out / 'summary.json').read_text())
    assert s['external']['timing']['executor'] == f'Dask {address}'
    for k in range(4):                    # the bags came back from the worker
        assert load_run(out / 'runs' / 'pd' / str(k) / 'bag').counts['hsv/measured'] == 201


@pytest.mark.parametrize('args,said', [
    (['--external', 'pd'], "--external 'pd' is not allowed: allowed NAME='COMMAND' (no '='"),
    (['--external', 'pd=  '], "--external 'pd=  ': the command is empty"),
    (['--external', 'backstepping=x'], '--external backstepping: the name clashes with '
     '--controller backstepping'),
    (['--external', 'adrc=x'], '--external adrc: the name clashes with the registered law adrc'),
    (['--external', '1pd=x'], "the name '1pd' is not allowed: allowed a letter"),
    (['--external', 'pd=x', '--external', 'pd=y'], '--external pd is given twice'),
    (['--external', 'pd=x', '--graph-jobs', '0'], '--graph-jobs 0 is not allowed: allowed 1'),
    (['--graph-jobs', '2'], '--graph-jobs is only for --external'),
    (['--external', 'pd=x', '--run-timeout', '0'], '--run-timeout 0 is not allowed'),
])
def test_bad_external_options_are_one_line_and_write_nothing(tmp_path, args, said):
    proc = subprocess.run([*CAMPAIGN, '--controller', 'backstepping', '--runs', '2', '--out',
                           str(tmp_path / 'c'), *args], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith('hsv-campaign: error: ') and said in line, line
    assert list(tmp_path.iterdir()) == []
