"""Campaigns on a real Dask distributed cluster: a scheduler and two workers on 127.0.0.1.

The table of a campaign run on the cluster equals the in-process campaign's bit for bit, with
other chunk sizes and one thread per task; a worker killed mid-campaign changes nothing (Dask
reschedules its task). The plan goes to each worker once (a worker plugin), also to one that
joins mid-campaign, never in a chunk's message; Ctrl-C keeps the chunks done, removes the plan
from the cluster, and the printed command continues to the same table. The scheduler and
workers listen on 127.0.0.1 only.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import pytest

from hsv_bringup.supervisor import Supervisor
from hsv_testing.dask import WORKER, start_scheduler

# The helpers below run on the scheduler and the workers, where this module is not
# importable: Dask sends them by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])
pytestmark = pytest.mark.slow


def _listening_tcp() -> dict[int, str]:
    """port -> local address of every listening TCP socket (/proc/net/tcp, IPv4)."""
    out = {}
    for line in Path('/proc/net/tcp').read_text().splitlines()[1:]:
        fields = line.split()
        if fields[3] != '0A':                     # LISTEN
            continue
        addr, port = fields[1].split(':')
        ip = '.'.join(str(int(addr[i:i + 2], 16)) for i in (6, 4, 2, 0))
        out[int(port, 16)] = ip
    return out


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    d = tmp_path_factory.mktemp('dask')
    with Supervisor(log_dir=d) as sup:
        # Each server also runs an HTTP endpoint (metrics, and the dashboard if enabled): it
        # must be told 127.0.0.1 too, --no-dashboard alone leaves it on 0.0.0.0.
        sched, address = start_scheduler(sup, d)
        workers = [sup.start(f'worker{i}', [*WORKER, address, '--nthreads', '1', '--no-nanny',
                                            '--host', '127.0.0.1',
                                            '--dashboard-address', '127.0.0.1:0',
                                            '--name', f'w{i}'])
                   for i in range(2)]
        from distributed import Client
        with Client(address, timeout='30s') as c:
            c.wait_for_workers(2, timeout=60)
        yield {'address': address, 'workers': workers, 'scheduler': sched}


def _inodes(pids):
    return {os.readlink(f'/proc/{pid}/fd/{fd}')[8:-1] for pid in pids
            for fd in os.listdir(f'/proc/{pid}/fd')
            if os.readlink(f'/proc/{pid}/fd/{fd}').startswith('socket:')}


def _campaign(out, *extra, runs=40, duration='4.0'):
    cmd = [sys.executable, '-m', 'hsv_studies.campaign', '--runs', str(runs), '--set',
           f'duration_s={duration}', '--out', str(out), '--quiet', '--no-figures', *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def test_servers_listen_on_loopback_only(cluster):
    port = int(cluster['address'].rsplit(':', 1)[1])
    assert _listening_tcp()[port] == '127.0.0.1'
    pids = {p.pid for p in (cluster['scheduler'], *cluster['workers'])}
    assert None not in pids
    seen = 0
    # Every socket the scheduler and the workers listen on is bound to loopback.
    for pid in pids:
        inodes = {os.readlink(f'/proc/{pid}/fd/{fd}')[8:-1]
                  for fd in os.listdir(f'/proc/{pid}/fd')
                  if os.readlink(f'/proc/{pid}/fd/{fd}').startswith('socket:')}
        for line in Path('/proc/net/tcp').read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == '0A' and f[9] in inodes:
                assert f[1].split(':')[0] == '0100007F', line
                seen += 1
    assert seen >= 3 * 2          # each: its own server and its HTTP endpoint
    assert not any(line.split()[3] == '0A' for line in
                   Path('/proc/net/tcp6').read_text().splitlines()[1:]
                   if line.split()[9] in _inodes(pids))


def test_cluster_table_equals_the_in_process_table(cluster, tmp_path):
    local = _campaign(tmp_path / 'local')
    assert local.returncode == 0, local.stderr
    for chunk in ('3', '7'):
        remote = _campaign(tmp_path / f'dask{chunk}', '--scheduler', cluster['address'],
                           '--chunk-runs', chunk)
        assert remote.returncode == 0, remote.stderr
        assert ((tmp_path / f'dask{chunk}' / 'runs.csv').read_bytes()
                == (tmp_path / 'local' / 'runs.csv').read_bytes())
    summary = json.loads((tmp_path / 'dask3' / 'summary.json').read_text())
    assert summary['timing']['executor'] == f'Dask {cluster["address"]}'


def _plan(runs, duration='4.0'):
    from hsv_studies.campaign_plan import make_plan
    return make_plan('disturbed', [f'duration_s={duration}'], ['backstepping', 'adrc'], runs,
                     'paper', 1)


def _what_carries(dask_scheduler, needle):
    """On the scheduler: which of what it sends to workers carries ``needle``: the name of each
    worker plugin, and key -> (carries it, its dependencies) of each task it holds (both
    pickled as they are sent)."""
    from distributed.protocol.pickle import dumps

    def carries(obj):
        return needle in (obj if isinstance(obj, bytes) else dumps(obj))
    return {'plugins': sorted(n for n, p in dask_scheduler.worker_plugins.items() if carries(p)),
            'tasks': {str(k): (carries(ts.run_spec), sorted(str(d.key) for d in ts.dependencies))
                      for k, ts in dask_scheduler.tasks.items() if ts.run_spec is not None}}


def _plans_held(dask_worker):
    """On a worker: the plan plugins installed there."""
    return sorted(n for n in dask_worker.plugins if n.startswith('hsv-plan-'))


def _executed(dask_worker):
    return dask_worker.state.executed_count


def test_the_plan_goes_to_each_worker_once_not_with_each_chunk(cluster):
    """No chunk's message carries the plan (only its plugin's name): the plan is in one
    worker plugin, installed on each worker, removed when the campaign ends."""
    import numpy as np

    from hsv_studies.campaign_exec import connect, run_dask, split
    from hsv_studies.chunks import run_chunk
    plan = _plan(24)
    seen, results = {}, []
    with connect(cluster['address']) as client:
        assert len(client.scheduler_info()['workers']) == 2

        def on_result(res):
            results.append(res)
            if len(results) == 1:      # every chunk is on the scheduler (each chunk is
                                       # released once saved, this one after this call)
                seen.update(client.run_on_scheduler(_what_carries, needle=plan.key().encode()))
                seen['workers'] = client.run(_plans_held)
        run_dask(plan, split(list(range(24)), 2), on_result, client)
        after = client.run_on_scheduler(_what_carries, needle=plan.key().encode())
        held_after = client.run(_plans_held)
    assert [k for k, (carries, _) in seen['tasks'].items() if carries] == []
    chunks = {k: v for k, v in seen['tasks'].items() if k.startswith('run_chunk_of-')}
    assert len(chunks) == 12
    assert all(deps == [] for _, deps in chunks.values())      # placed as independent tasks
    (name,) = seen['plugins']
    assert name.startswith('hsv-plan-')
    assert list(seen['workers'].values()) == [[name], [name]]
    assert after['plugins'] == [] and list(held_after.values()) == [[], []]
    for res in results:                            # the same numbers as in this process
        here = run_chunk(plan.key(), [int(k) for k in res['runs']], 1)
        for field in ('acc', 'status', 'done', 'env'):
            assert np.array_equal(res[field], here[field], equal_nan=True), field


class _Enough(Exception):
    pass


def test_a_worker_that_joins_later_gets_the_plan(tmp_path):
    """One worker runs a campaign; a second one, started after its first chunk, gets the plan
    as it joins and runs chunks too; the plan is removed when the campaign stops."""
    from distributed import Client

    from hsv_studies.campaign_exec import connect, run_dask, split
    plan = _plan(600, '150.0')      # some 20 s of chunks for the first worker alone
    args = ['--nthreads', '1', '--no-nanny', '--host', '127.0.0.1', '--dashboard-address',
            '127.0.0.1:0']
    with Supervisor(log_dir=tmp_path) as sup:
        _sched, address = start_scheduler(sup, tmp_path)
        sup.start('first', [*WORKER, address, *args, '--name', 'first'])
        with Client(address, timeout='30s') as c:
            c.wait_for_workers(1, timeout=60)
        seen, names = {}, {}
        with connect(address) as client:
            def on_result(res):
                if not seen:
                    seen.update(client.run_on_scheduler(_what_carries,
                                                        needle=plan.key().encode()))
                    sup.start('late', [*WORKER, address, *args, '--name', 'late'])
                names.update({i['name']: w for w, i in
                              client.scheduler_info()['workers'].items()})
                late = names.get('late')
                if late and client.run(_executed, workers=[late])[late] >= 3:
                    seen['late'] = client.run(_plans_held, workers=[late])[late]
                    raise _Enough
            with pytest.raises(_Enough):           # the late worker ran chunks, 3 or more
                run_dask(plan, split(list(range(plan.runs)), 1), on_result, client)
            after = client.run_on_scheduler(_what_carries, needle=plan.key().encode())
            held_after = client.run(_plans_held)
    assert seen['late'] == seen['plugins'] and len(seen['plugins']) == 1
    assert after['plugins'] == [] and held_after == {names['first']: [], names['late']: []}


def _plan_plugins(dask_scheduler):
    return sorted(n for n in dask_scheduler.worker_plugins if n.startswith('hsv-plan-'))


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)    # a background job inherits it ignored


def test_ctrl_c_on_the_cluster_keeps_the_chunks_and_removes_the_plan(cluster, tmp_path):
    plan = ['--runs', '200', '--set', 'duration_s=150.0', '--quiet', '--no-figures']
    local = _campaign(tmp_path / 'local', runs=200, duration='150.0')
    assert local.returncode == 0, local.stderr
    out = tmp_path / 'c'
    proc = subprocess.Popen([sys.executable, '-m', 'hsv_studies.campaign', *plan, '--out',
                             str(out), '--scheduler', cluster['address'], '--chunk-runs', '2'],
                            stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_default)
    deadline = time.monotonic() + 300
    while len(list((out / 'chunks').glob('runs-*.npz'))) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    (line,) = err.strip().splitlines()
    assert line.startswith('hsv-campaign: interrupted: ') and ' of 200 runs kept in ' in line
    command = line.split('; continue with: ')[1]
    assert command == (f'scripts/campaign.sh --resume --out {out} --scheduler '
                       f'{cluster["address"]} --no-figures')
    from distributed import Client
    with Client(cluster['address'], timeout='30s') as c:
        assert c.run_on_scheduler(_plan_plugins) == []
        assert all(held == [] for held in c.run(_plans_held).values())
    resumed = subprocess.run([sys.executable, '-m', 'hsv_studies.campaign',
                              *command.split()[1:], '--quiet'],
                             capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert (out / 'runs.csv').read_bytes() == (tmp_path / 'local' / 'runs.csv').read_bytes()


def test_a_worker_killed_mid_campaign_changes_nothing(cluster, tmp_path):
    local = _campaign(tmp_path / 'local', runs=120, duration='150.0')
    assert local.returncode == 0, local.stderr
    out = tmp_path / 'killed'
    proc = subprocess.Popen([sys.executable, '-m', 'hsv_studies.campaign', '--runs', '120',
                             '--set', 'duration_s=150.0', '--out', str(out), '--quiet',
                             '--no-figures', '--scheduler', cluster['address'],
                             '--chunk-runs', '4'], stderr=subprocess.PIPE, text=True)
    victim = cluster['workers'][0]
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list((out / 'chunks').glob('*.npz'))) < 3:
        time.sleep(0.02)
    chunks_at_kill = len(list((out / 'chunks').glob('*.npz')))
    victim.signal_group(signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert 3 <= chunks_at_kill < 30                 # the kill landed mid-campaign
    assert (out / 'runs.csv').read_bytes() == (tmp_path / 'local' / 'runs.csv').read_bytes()
