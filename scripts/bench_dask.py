"""Section ``dask`` of scripts/bench.py: prints numbers, asserts nothing.

A Dask cluster on this machine (a scheduler and :data:`WORKERS` workers of one thread, all on
127.0.0.1) against the in-process campaign on the same cores: :data:`RUNS` draws x 2 laws of
the default campaign (``hsv-campaign`` with its defaults), in-process (chunks of its default
size) and on the cluster with chunks of each size of :data:`CHUNKS`, alternating, REPEAT times
each. Printed as min / median:

* the whole command's wall time and the executor's (``summary.json``'s ``timing.wall_s``: the
  chunks alone, without imports, the plan's checks and the table), and the throughput ratios
  Dask / in-process of both, each of a Dask run and the in-process run just before it;
* from the scheduler's task stream: a chunk's compute time on a worker, the per-chunk
  overhead (a worker's idle time between the end of a chunk and the start of its next), the
  tail (a worker's idle time at the end, waiting for the last chunk elsewhere), the client's
  extra start-up (connecting, the workers' check; the command's wall beyond the executor's
  against in-process's);
* a fresh worker's start-up (imports, kernel caches): a chunk of one draw run twice on each
  worker before the timed runs (``client.run``), the first time against the second;
* the implied scaling to N machines of WORKERS workers: throughput = N x WORKERS x per-worker
  throughput x chunk_time / (chunk_time + overhead), with the client's own bound (receiving and
  saving a chunk, measured on a chunk of this run).
"""
from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

PY = sys.executable
RUNS = 1000                        # the default campaign's draws
WORKERS = 2
CHUNKS = (100, 25)                 # the command's default --chunk-runs, and a quarter of it
SCALING_MACHINES = (1, 4, 16, 64)
SCHEDULER_START_S = 60.0           # the Dask scheduler writes its address file within this


def stats(xs: list[float], fmt: str = '.3g') -> str:
    return f'{min(xs):{fmt}} / {statistics.median(xs):{fmt}}'


def say(text: str = '') -> None:
    print(text, flush=True)


def campaign(extra: list[str], keep: Path | None = None) -> tuple[float, float, int]:
    """(whole command s, executor s, loops) of one campaign of RUNS draws."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'c'
        t0 = time.perf_counter()
        subprocess.run([PY, '-m', 'hsv_studies.campaign', '--runs', str(RUNS), '--quiet',
                        '--no-figures', '--out', str(out), *extra], check=True,
                       capture_output=True)
        wall = time.perf_counter() - t0
        timing = json.loads((out / 'summary.json').read_text())['timing']
        if keep is not None:
            keep.mkdir(parents=True, exist_ok=True)
            first = sorted((out / 'chunks').glob('runs-*.npz'))[0]
            (keep / first.name).write_bytes(first.read_bytes())
        return wall, timing['wall_s'], timing['loops']


def compute_intervals(client, since: float) -> dict[str, list[tuple[float, float]]]:
    """worker -> its chunk tasks' (start, stop) of compute since ``since`` (time.time())."""
    per = defaultdict(list)
    for rec in client.get_task_stream(start=since):
        if str(rec['key']).startswith('run_chunk_of-'):
            per[rec['worker']] += [(s['start'], s['stop']) for s in rec['startstops']
                                   if s['action'] == 'compute']
    return {w: sorted(v) for w, v in per.items()}


def idle(per: dict[str, list[tuple[float, float]]]) -> dict[str, float]:
    """A chunk's compute time, the median gap between a worker's chunks, the mean tail."""
    end = max(v[-1][1] for v in per.values())
    gaps = [b[0] - a[1] for v in per.values() for a, b in zip(v, v[1:])]
    return {'chunk_s': statistics.median(b - a for v in per.values() for a, b in v),
            'gap_s': statistics.median(gaps) if gaps else 0.0,
            'tail_s': sum(end - v[-1][1] for v in per.values()) / WORKERS,
            'busy_s': sum(b - a for v in per.values() for a, b in v)}


def client_chunk_s(chunk_file: Path, n: int) -> float:
    """What the client does a chunk beside the workers, timed: a result unpickled and saved."""
    import pickle

    from hsv_studies.campaign_plan import CHUNK_DIR, read_chunk, save_chunk
    res = read_chunk(chunk_file)
    res['errors'] = {}
    blob = pickle.dumps(res, protocol=5)
    xs = []
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / CHUNK_DIR).mkdir()
        for _ in range(max(n, 5)):
            t0 = time.perf_counter()
            save_chunk(Path(tmp), pickle.loads(blob))
            xs.append(time.perf_counter() - t0)
    return min(xs)


def start_cluster(sup, tmp: Path) -> str:
    sched = tmp / 's.json'
    scheduler = sup.start('scheduler', [PY, '-m', 'distributed.cli.dask_scheduler', '--host',
                                        '127.0.0.1', '--port', '0', '--dashboard-address',
                                        '127.0.0.1:0', '--scheduler-file', str(sched)])
    deadline = time.monotonic() + SCHEDULER_START_S
    while not sched.exists():           # the scheduler writes its address once it listens
        if scheduler.returncode is not None or time.monotonic() > deadline:
            raise SystemExit(f'bench.py: error: the Dask scheduler wrote no address file within '
                             f'{SCHEDULER_START_S:g} s (exit code {scheduler.returncode}); its '
                             'last lines: ' + ' | '.join(scheduler.lines()[-3:]))
        time.sleep(0.1)
    address = json.loads(sched.read_text())['address']
    for i in range(WORKERS):
        sup.start(f'w{i}', [PY, '-m', 'distributed.cli.dask_worker', address, '--nthreads', '1',
                            '--no-nanny', '--host', '127.0.0.1', '--dashboard-address',
                            '127.0.0.1:0'])
    return address


def dask_section(n: int) -> None:
    import cloudpickle
    from distributed import Client

    from hsv_bringup.supervisor import Supervisor
    with tempfile.TemporaryDirectory() as tmp, Supervisor(log_dir=Path(tmp)) as sup:
        address = start_cluster(sup, Path(tmp))
        with Client(address, timeout='60s') as client:
            client.wait_for_workers(WORKERS, timeout=SCHEDULER_START_S)
            client.get_task_stream()             # installs the scheduler's task-stream plugin
            # first_chunks runs on the workers, where this module is unknown: sent by value
            cloudpickle.register_pickle_by_value(sys.modules[__name__])
            first = list(client.run(first_chunks, default_plan_key()).values())
            local: list[tuple[float, float, int]] = []
            remote: dict[int, list] = {c: [] for c in CHUNKS}
            for _ in range(n):                   # alternated: each pair under the same load
                local.append(campaign([]))
                for c in CHUNKS:
                    t0 = time.time()
                    run = campaign(['--scheduler', address, '--chunk-runs', str(c)],
                                   keep=Path(tmp) / 'keep' if c == CHUNKS[0] else None)
                    remote[c].append((*run, idle(compute_intervals(client, t0))))
        client_s = client_chunk_s(sorted((Path(tmp) / 'keep').glob('*.npz'))[0], n)
    report(first, local, remote, client_s)


def default_plan_key() -> str:
    from hsv_studies.campaign_plan import PLAN_DEFAULTS, make_plan
    d = PLAN_DEFAULTS
    return make_plan(d['scenario'], d['set'], d['controller'].split(','), RUNS,
                     d['dispersion'], d['seed']).key()


def first_chunks(plan_key: str) -> list[float]:
    """On a fresh worker (client.run): a chunk of run 0, twice, timed; the first one with the
    imports and the kernels' cache loads."""
    t0 = time.perf_counter()
    from hsv_studies.chunks import run_chunk
    xs = []
    for _ in range(2):
        run_chunk(plan_key, [0], 1)
        xs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
    return xs


def report(first: list[list[float]], local: list[tuple[float, float, int]],
           remote: dict[int, list], client_s: float) -> None:
    loops = local[0][2]
    say(f'\n## Dask: {WORKERS} workers x 1 thread on 127.0.0.1 against in-process on the same '
        f'{WORKERS} cores ({RUNS} draws x {loops // RUNS} laws, the default campaign)')
    say(f'fresh workers: a chunk of one draw takes {stats([f[0] for f in first])} s the first '
        f'time, {stats([f[1] for f in first])} s the next: a worker\'s start-up '
        f'{stats([f[0] - f[1] for f in first])} s (imports, kernel caches; once a worker, '
        'before the timed runs)')
    say(f'in-process: command {stats([r[0] for r in local])} s, executor '
        f'{stats([r[1] for r in local])} s = {stats([loops / r[1] for r in local], ".4g")} '
        'loops/s')
    for c, rs in remote.items():
        chunk_s = [r[3]['chunk_s'] for r in rs]
        gap = [r[3]['gap_s'] for r in rs]
        say(f'Dask, chunks of {c} ({-(-RUNS // c)} chunks): command {stats([r[0] for r in rs])}'
            f' s (throughput ratio {stats([lo[0] / r[0] for lo, r in zip(local, rs)])}), '
            f'executor {stats([r[1] for r in rs])} s (ratio '
            f'{stats([lo[1] / r[1] for lo, r in zip(local, rs)])}); a chunk {stats(chunk_s)} s '
            f'of compute, overhead a chunk {stats([1e3 * g for g in gap])} ms (efficiency '
            f'{stats([s / (s + g) for s, g in zip(chunk_s, gap)], ".4f")}), tail '
            f'{stats([1e3 * r[3]["tail_s"] for r in rs])} ms; the client\'s extra start-up '
            f'{stats([(r[0] - r[1]) - (lo[0] - lo[1]) for lo, r in zip(local, rs)])} s')
    c = CHUNKS[0]
    rs = remote[c]
    per_worker = statistics.median(loops / r[3]['busy_s'] for r in rs)     # loops a worker-s
    chunk_s = statistics.median(r[3]['chunk_s'] for r in rs)
    gap = statistics.median(r[3]['gap_s'] for r in rs)
    eff = chunk_s / (chunk_s + gap)
    say(f'implied scaling, chunks of {c} ({chunk_s:.3g} s of compute, {1e3 * gap:.3g} ms '
        f'overhead): throughput of N machines x {WORKERS} workers = N x {WORKERS} x '
        f'{per_worker:.4g} loops/s x {eff:.4f} = ' + ', '.join(
            f'N={m}: {m * WORKERS * per_worker * eff:.4g}' for m in SCALING_MACHINES)
        + f' loops/s, while the campaign has a chunk left for each worker ({-(-RUNS // c)} '
        f'chunks here); the client receives and saves a chunk in {1e3 * client_s:.3g} ms: '
        f'at most {c * loops / RUNS / client_s:.4g} loops/s whatever N')
