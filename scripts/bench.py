"""Speed of the product on this machine: prints numbers, asserts nothing (scripts/bench.sh).

Every figure is measured REPEAT times in this one run and printed as min / median (these
machines are shared and noisy); every ratio is of two figures of this run. Sections:

1. compiled loop (issue 10): the loop kernel alone and the offline runner without a bag
   (µs a step, real-time factor), the runner with its bag, the bag writer against the `mcap`
   library's writer (messages/s), the whole ``hsv-simulate`` command of a 1500 s run as extra
   wall time over a 10 s run, the batch engine over all cores against one core (parallel
   efficiency), the ADRC tuning, the kernels' first compile and a node's start-up;
2. campaigns (issue 11): 1000 paired draws x 2 laws x 150 s in-process, and on a Dask cluster
   (scheduler + 2 workers on 127.0.0.1) the throughput and overhead per chunk; bytes kept a run;
3. node graph (issues 12 and 14): per configuration (default; /clock at 10 Hz; 10 Hz and the
   recorder without true state and internals) the whole run, the loop, the step time against
   its CPU bound (deliveries a step x CPU per delivery / cores, from the round trips of a
   minimal ping-pong measured here) and the start-up cost (whole minus loop); real-time pacing
   against the asked factor; bag compression ratio and cost.
"""
from __future__ import annotations

import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

PY = sys.executable
REPEAT = 3


def stats(xs: list[float]) -> str:
    return f'{min(xs):.3g} / {statistics.median(xs):.3g}'


def repeat(fn, n: int) -> list[float]:
    return [fn() for _ in range(n)]


def say(text: str = '') -> None:
    print(text, flush=True)


# -- 1. compiled loop -------------------------------------------------------------------------
def loop_section(n: int) -> dict[str, float]:
    import numpy as np

    from hsv_bringup import loop as L
    from hsv_bringup.offline import run_trace, simulate
    from hsv_bringup.scenario import load_scenario, node_configs

    s = load_scenario('disturbed')
    steps = round(s.duration_s * s.sample_rate_hz) + 1
    c = node_configs(s, 'backstepping')
    lp = L.compile_loop(c.plant, c.reference, c.eso, c.controller, c.trim_point)
    no_env, no_tr = np.zeros(0), np.zeros((0, L.N_TRACE))
    L.run_loop(lp, L.loop_init(lp), lp.final_step, no_tr, no_env, 1)       # warm

    def kernel() -> float:
        t0 = time.perf_counter()
        L.run_loop(lp, L.loop_init(lp), lp.final_step, no_tr, no_env, 1)
        return time.perf_counter() - t0

    def runner(bag: bool) -> float:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            if bag:
                simulate(s, 'backstepping', Path(tmp) / 'bag')
            else:
                run_trace(s, 'backstepping')
            return time.perf_counter() - t0
    runner(True)
    k, r, b = repeat(kernel, n), repeat(lambda: runner(False), n), repeat(lambda: runner(True), n)
    say('## 1. compiled loop (disturbed scenario, 150 s, 15 001 samples, backstepping)')
    for name, xs in (('loop kernel alone (run_loop, no trace)', k),
                     ('offline runner, no bag (trace kept)', r),
                     ('offline runner with its bag', b)):
        us = [1e6 * x / steps for x in xs]
        rtf = [s.duration_s / x for x in xs]
        say(f'{name:<42} {stats(xs)} s   {stats(us)} µs/step   RTF {stats(rtf)}')
    return {'kernel_us': 1e6 * min(k) / steps, 'steps': steps}


def writer_section(n: int) -> None:
    """Our bag writer against the mcap library's (both zstd chunks, same messages)."""
    from mcap.writer import CompressionType, Writer

    from hsv_bag.runbag import RunBagWriter
    from hsv_bringup.offline import bag_messages, custom_data, run_trace
    from hsv_bringup.scenario import load_scenario

    run = run_trace(load_scenario('disturbed'), 'backstepping')
    msgs = [(topic, rows[0:len(rows)]) for topic, rows in bag_messages(run)]   # encoded once
    total = sum(len(p) for _, p in msgs)

    def ours(compression: str) -> tuple[float, int]:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            with RunBagWriter(Path(tmp) / 'bag', custom_data(run), compression=compression) as w:
                w.write_run(run.t_ns, msgs)
            dt = time.perf_counter() - t0
            return dt, (Path(tmp) / 'bag' / 'bag.mcap').stat().st_size

    def library() -> float:
        with tempfile.TemporaryDirectory() as tmp, open(Path(tmp) / 'x.mcap', 'wb') as f:
            t0 = time.perf_counter()
            w = Writer(f, chunk_size=1 << 20, compression=CompressionType.ZSTD)
            w.start('ros2', 'hsv')
            sid = w.register_schema('s', 'ros2msg', b'')
            cids = {t: w.register_channel(t, 'cdr', sid) for t, _ in msgs}
            for i, t_ns in enumerate(run.t_ns):
                for topic, payload in msgs:
                    w.add_message(cids[topic], int(t_ns), payload[i].tobytes(), int(t_ns))
            w.finish()
            return time.perf_counter() - t0
    z = repeat(lambda: ours('zstd'), n)
    u = repeat(lambda: ours(''), n)
    lib = repeat(library, n)
    say(f'\nbag writer, {total} messages of a 150 s run:')
    say(f'  ours, zstd chunks          {stats([x for x, _ in z])} s   '
        f'{stats([total / x / 1e6 for x, _ in z])} M messages/s   {z[0][1] / 1e6:.2f} MB')
    say(f'  ours, uncompressed         {stats([x for x, _ in u])} s   '
        f'{stats([total / x / 1e6 for x, _ in u])} M messages/s   {u[0][1] / 1e6:.2f} MB')
    say(f'  mcap library Writer, zstd  {stats(lib)} s   {stats([total / x / 1e6 for x in lib])} '
        f'M messages/s (add_message per message)')
    def runner(compression: str) -> float:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            r = run_trace(load_scenario('disturbed'), 'backstepping')
            with RunBagWriter(Path(tmp) / 'bag', custom_data(r), compression=compression) as w:
                w.write_run(r.t_ns, bag_messages(r))
            return time.perf_counter() - t0
    rz, ru = [], []
    for _ in range(max(n, 3)):
        rz.append(runner('zstd'))
        ru.append(runner(''))
    cost = statistics.median(rz) / statistics.median(ru) - 1
    say(f'  compression: {u[0][1] / z[0][1]:.1f}x smaller; offline runner with its bag '
        f'{stats(rz)} s zstd against {stats(ru)} s uncompressed: zstd costs {100 * cost:.1f} % '
        'of the offline throughput (medians; the default is zstd while this is < 10 %)')


def command_section(n: int) -> None:
    def cmd(duration: float) -> float:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([PY, '-m', 'hsv_bringup.offline', '--quiet', '--scenario', 'nominal',
                            '--duration', str(duration), '--out', f'{tmp}/r'], check=True,
                           capture_output=True)
            return time.perf_counter() - t0
    short, long_ = repeat(lambda: cmd(10.0), n), repeat(lambda: cmd(1500.0), n)
    extra = [b - a for a, b in zip(short, long_)]
    say(f'\nhsv-simulate, whole command: 10 s run {stats(short)} s, 1500 s run {stats(long_)} s;'
        f' extra wall for 1490 s simulated {stats(extra)} s = RTF '
        f'{stats([1490 / x for x in extra])}')


def batch_section(n: int, kernel_us: float, steps: int) -> None:
    import numba

    from hsv_bringup import loop as L
    from hsv_studies.campaign import make_plan
    from hsv_studies.chunks import loop_params

    plan = make_plan('disturbed', [], ['backstepping'], 200, 'paper', 1)
    lps = L.batch_list([loop_params(plan, plan.parsed.draw(1, k), 'backstepping')
                        for k in range(200)])
    L.run_batch(L.batch_list([lps[0]]), 50, 301)
    cores = numba.config.NUMBA_NUM_THREADS

    def batch(threads: int) -> float:
        numba.set_num_threads(threads)
        t0 = time.perf_counter()
        L.run_batch(lps, 50, 301)
        return time.perf_counter() - t0
    one, alln = repeat(lambda: batch(1), n), repeat(lambda: batch(cores), n)
    numba.set_num_threads(cores)
    eff = [min(one) / (x * cores) for x in alln]
    say(f'\nbatch engine, 200 runs of 150 s: 1 thread {stats(one)} s '
        f'({stats([200 / x for x in one])} runs/s), {cores} threads {stats(alln)} s '
        f'({stats([200 / x for x in alln])} runs/s); parallel efficiency {stats(eff)}')
    say(f'  one-run kernel speed x cores would give {cores * 1e6 / (kernel_us * steps):.0f} '
        'runs/s')


def tuning_section() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([PY, '-m', 'hsv_controller.tuning', '--out', f'{tmp}/g.yaml'],
                       check=True, capture_output=True)
        say(f'\nADRC gain tuning (hsv-tune-adrc, DE on the compiled loop kernels): '
            f'{time.perf_counter() - t0:.1f} s')


def compile_section() -> None:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        subprocess.run([PY, '-m', 'hsv_bringup.warm'], env=env, check=True, capture_output=True)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run([PY, '-m', 'hsv_bringup.warm'], env=env, check=True, capture_output=True)
        warm = time.perf_counter() - t0
    say(f'\nkernels: first compile (empty cache, as on a fresh clone) {cold:.1f} s; with the '
        f'cache {warm:.1f} s')
    probe = ('import time; t = time.perf_counter(); import rclpy; t1 = time.perf_counter(); '
             'import {m}; from {c} import {k}; {k}(); print(t1 - t, time.perf_counter() - t1)')
    for m, c, k in (('hsv_plant.node', 'hsv_plant.core', 'PlantNodeConfig'),
                    ('hsv_eso.node', 'hsv_eso.core', 'EsoNodeConfig'),
                    ('hsv_controller.node', 'hsv_controller.core', 'ControllerNodeConfig'),
                    ('hsv_reference.node', 'hsv_reference.core', 'ReferenceNodeConfig'),
                    ('hsv_bringup.recorder', 'hsv_bringup.recording', 'RecorderConfig')):
        xs = []
        for _ in range(3):
            out = subprocess.run([PY, '-c', probe.format(m=m, c=c, k=k)], check=True,
                                 capture_output=True, text=True).stdout.split()
            xs.append(float(out[1]))
        say(f'  {m:<22} import + config with a warm cache {stats(xs)} s (beyond rclpy)')


# -- 2. campaigns -----------------------------------------------------------------------------
def campaign_section(n: int, kernel_us: float, steps: int) -> None:
    import numba
    cores = numba.config.NUMBA_NUM_THREADS
    walls = []
    for _ in range(n):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([PY, '-m', 'hsv_studies.campaign', '--runs', '1000', '--quiet',
                            '--no-figures', '--out', f'{tmp}/c'], check=True,
                           capture_output=True)
            walls.append(time.perf_counter() - t0)
            kept = sum(p.stat().st_size for p in Path(f'{tmp}/c/chunks').glob('*.npz')) / 2000
            row = Path(f'{tmp}/c/runs.csv').stat().st_size / 2000
    ideal = cores * 1e6 / (kernel_us * steps)
    say('\n## 2. campaigns (disturbed, dispersion paper, 1000 draws x 2 laws x 150 s = 30 M steps)')
    say(f'in-process, whole command incl. imports, draws, table and summary: {stats(walls)} s = '
        f'{stats([2000 / w for w in walls])} loops/s; one-run kernel speed x {cores} cores '
        f'would be {ideal:.0f} loops/s (ratio {stats([2000 / w / ideal for w in walls])})')
    say(f'kept per run and law: {kept:.0f} B in chunks/ (metrics accumulator, status, 301-window '
        f'float32 envelope, draw), {row:.0f} B of runs.csv; 100 000 runs x 2 laws: '
        f'{2e5 * kept / 1e6:.0f} MB on disk, streamed chunk by chunk')


def dask_section(n: int) -> None:
    from hsv_msgs_py.supervisor import Supervisor
    with tempfile.TemporaryDirectory() as tmp, Supervisor(log_dir=Path(tmp)) as sup:
        sched = Path(tmp) / 's.json'
        sup.start('scheduler', [PY, '-m', 'distributed.cli.dask_scheduler', '--host',
                                '127.0.0.1', '--port', '0', '--dashboard-address', '127.0.0.1:0',
                                '--scheduler-file', str(sched)])
        while not sched.exists():
            time.sleep(0.1)
        address = json.loads(sched.read_text())['address']
        for i in range(2):
            sup.start(f'w{i}', [PY, '-m', 'distributed.cli.dask_worker', address, '--nthreads',
                                '1', '--no-nanny', '--host', '127.0.0.1', '--dashboard-address',
                                '127.0.0.1:0'])
        from distributed import Client
        with Client(address) as c:
            c.wait_for_workers(2)

        def run(extra: list[str], chunk: int) -> float:
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                subprocess.run([PY, '-m', 'hsv_studies.campaign', '--runs', '400', '--quiet',
                                '--no-figures', '--chunk-runs', str(chunk), '--out', f'{out}/c',
                                *extra], check=True, capture_output=True)
                return time.perf_counter() - t0
        run(['--scheduler', address], 50)                      # workers load the kernels
        local = repeat(lambda: run([], 50), n)
        for chunk in (50, 10):
            remote = repeat(lambda c=chunk: run(['--scheduler', address], c), n)
            chunks = 400 // chunk
            over = [(r - statistics.median(local)) / chunks for r in remote]
            say(f'Dask, 2 workers x 1 thread on 127.0.0.1, 400 draws in chunks of {chunk}: '
                f'{stats(remote)} s against {stats(local)} s in-process '
                f'(throughput ratio {stats([statistics.median(local) / r for r in remote])}); '
                f'overhead a chunk {stats([1e3 * o for o in over])} ms')


# -- 3. node graph ----------------------------------------------------------------------------
CONFIGS = {
    'default': [],
    'clock 10 Hz': ['--clock-rate', '10'],
    'clock 10 Hz, no true state/internals': ['--clock-rate', '10', '--record-exclude',
                                             'hsv/true_state,hsv/controller/internals',
                                             '--record-force'],
}


def deliveries(extra: list[str]) -> float:
    """Inter-process deliveries a step needs: every subscriber of every loop topic (the ESO
    reads the true state only with a live b0), /clock to the recorder and to the time source of
    every node but the plant, divided by the samples per tick."""
    from hsv_bringup.run import START_ORDER
    from hsv_msgs_py import topics as T
    every = int(extra[extra.index('--clock-rate') + 1]) if '--clock-rate' in extra else 100
    excluded = set(extra[extra.index('--record-exclude') + 1].split(',')) \
        if '--record-exclude' in extra else set()
    n = 0.0
    for t in T.RECORDED:
        if t is T.CLOCK:
            n += (len(START_ORDER) - 1) * every / 100
            continue
        subs = len(t.subscribers) - (t is T.TRUE_STATE)
        n += subs - (t.name in excluded)
    return n


def graph_run(extra: list[str], duration: float = 150.0) -> tuple[float, float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run([PY, '-m', 'hsv_bringup.run', '--quiet', '--duration',
                               str(duration), '--out', f'{tmp}/r', *extra], capture_output=True,
                              text=True, timeout=900)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    loop = float(re.search(r'the loop alone ([\d.]+) s', proc.stderr).group(1))
    m = re.search(r'the nodes used (\d+) µs of CPU a step', proc.stderr)
    return wall, loop, float(m.group(1)) if m else float('nan')


def graph_section(n: int) -> None:
    """Per configuration: the step time against the CPU bound (the CPU every node used per
    step during the loop, read by hsv-run from /proc, over the cores: no loop can step faster),
    and the delivery model of that CPU (deliveries a step x CPU per delivery, ping-pong)."""
    from bench_rtt import measure_rtt_us
    rtt = measure_rtt_us(2000, 'events', raw=True)
    per = (rtt['cpu_ping_us'] + rtt['cpu_echo_us']) / 2 if rtt['cpu_ping_us'] else None
    cores = len(os.sched_getaffinity(0))
    say('\n## 3. node graph (hsv-run, nominal 150 s, backstepping, 15 000 steps)')
    say(f'middleware: round trip median {rtt["median_us"]:.0f} µs; one delivery (send + receive) '
        f'costs ≈ {per:.0f} µs of CPU in a ping-pong; {cores} cores' if per else
        'CPU per delivery: n/a')
    for name, extra in CONFIGS.items():
        runs = repeat(lambda e=extra: graph_run(e), n)
        step = [1e6 * loop / 15000 for _, loop, _ in runs]
        cpu = [c for _, _, c in runs]        # µs of CPU a step of all nodes during the loop
        bound = [c / cores for c in cpu]
        d = deliveries(extra)
        say(f'{name}:')
        say(f'  whole {stats([w for w, _, _ in runs])} s, loop {stats([lp for _, lp, _ in runs])}'
            f' s (RTF {stats([150 / lp for _, lp, _ in runs])}), {stats(step)} µs/step; '
            f'start-up + report (whole − loop) {stats([w - lp for w, lp, _ in runs])} s')
        say(f'  CPU of all nodes in the loop {stats(cpu)} µs/step → bound {stats(bound)} µs/step '
            f'(RTF {stats([1e4 / b for b in bound])}); step / bound '
            f'{stats([s_ / b for s_, b in zip(step, bound)])}')
        if per:
            say(f'  delivery model: {d:.1f} deliveries/step x {per:.0f} µs = {d * per:.0f} µs of '
                f'CPU a step ({stats([100 * d * per / c for c in cpu])} % of the measured)')


def pacing_section(n: int) -> None:
    for factor in (1.0, 5.0):
        runs = repeat(lambda f=factor: graph_run(['--real-time-factor', str(f)], 10.0), n)
        got = [10.0 / lp for _, lp, _ in runs]
        say(f'pacing --real-time-factor {factor:g}, 10 s run: achieved {stats(got)} '
            f'(error {stats([100 * abs(g - factor) / factor for g in got])} %)')


def main() -> int:
    from hsv_msgs_py.status import ArgumentParser
    ap = ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=REPEAT, help='repeats of each figure (3)')
    ap.add_argument('--only', default='', help='comma-separated sections: loop,campaign,dask,'
                    'graph (default all)')
    args = ap.parse_args()
    only = set(filter(None, args.only.split(','))) or {'loop', 'campaign', 'dask', 'graph'}
    n = args.repeat
    say(f'# scripts/bench.sh: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at '
        f'start, each figure {n}x as min / median')
    ref = {'kernel_us': 0.5, 'steps': 15001}
    if 'loop' in only:
        ref = loop_section(n)
        writer_section(n)
        command_section(n)
        batch_section(n, ref['kernel_us'], ref['steps'])
        tuning_section()
        compile_section()
    if 'campaign' in only:
        campaign_section(n, ref['kernel_us'], ref['steps'])
    if 'dask' in only:
        dask_section(n)
    if 'graph' in only:
        graph_section(n)
        pacing_section(n)
    say(f'\nload average at the end {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
