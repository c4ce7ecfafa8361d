"""Campaigns on a real Dask distributed cluster: a scheduler and two workers on 127.0.0.1.

The table of a campaign run on the cluster equals the in-process campaign's bit for bit, with
other chunk sizes and one thread per task; a worker killed mid-campaign changes nothing (Dask
reschedules its task). The scheduler and workers listen on 127.0.0.1 only.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hsv_bringup.supervisor import Supervisor

DASK = [sys.executable, '-m', 'distributed.cli.dask_scheduler']
WORKER = [sys.executable, '-m', 'distributed.cli.dask_worker']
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
    sched_file = d / 'scheduler.json'
    with Supervisor(log_dir=d) as sup:
        # Each server also runs an HTTP endpoint (metrics, and the dashboard if enabled): it
        # must be told 127.0.0.1 too, --no-dashboard alone leaves it on 0.0.0.0.
        sched = sup.start('scheduler', [*DASK, '--host', '127.0.0.1', '--port', '0',
                                        '--dashboard-address', '127.0.0.1:0',
                                        '--scheduler-file', str(sched_file)])
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())['address']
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
