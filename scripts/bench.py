"""Speed of the product on this machine: prints numbers, asserts nothing (scripts/bench.sh).

Every figure is measured REPEAT times in this one run and printed as min / median (these
machines are shared and noisy); every ratio is of two figures of this run. Sections:

1. compiled loop: the loop kernel alone and the offline runner without a bag
   (µs a step, real-time factor), the runner with its bag, the bag writer against the `mcap`
   library's on the same payloads, schemas, chunks and compression (messages/s; alone with
   ``--only writer``), the whole ``hsv-simulate`` command of a 1500 s run as extra
   wall time over a 10 s run, the batch engine over all cores against one core (parallel
   efficiency), the ADRC tuning, the kernels' first compile and a node's start-up;
2. campaigns: 1000 paired draws x 2 laws of the scenario in-process, and on a Dask cluster
   (scripts/bench_dask.py: scheduler + 2 workers on 127.0.0.1) the throughput against
   in-process, the overhead per chunk and the implied scaling; bytes kept a run;
3. node graph: per configuration (default; /clock at 10 Hz; 10 Hz and the
   recorder without true state and internals) the whole run, the loop, the step time against
   its CPU bound (deliveries a step x CPU per delivery / cores, from the round trips of a
   minimal ping-pong measured here) and the start-up cost (whole minus loop); real-time pacing
   against the asked factor; bag compression ratio and cost;
4. laws and interface (scripts/bench_laws.py): the loop kernel's µs a step of every shipped law
   and of the example package's law, and the law interface against the hard-wired loop before it;
5. external campaigns (scripts/bench_external.py): node-graph runs per minute of a campaign with
   an external controller node, with --graph-jobs 1 and 2;
6. scale (scripts/bench_scale.py, only with ``--only scale``): campaigns of 1 000, 10 000 and
   100 000 draws x 2 laws, the whole command's wall time and peak RSS.

Every duration, rate and count is the scenario's (or this script's parameter below); the node
graph's figures are read from the run's ``metrics.json`` (its ``timing``).
"""
from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

PY = sys.executable
REPEAT = 3
SECTIONS = ('loop', 'writer', 'campaign', 'dask', 'graph', 'laws', 'interface',  # --only;
            'profile', 'external', 'scale')
# writer: part of loop; laws, interface: scripts/bench_laws.py; profile: bench_profile.py;
# external: bench_external.py;
# scale: bench_scale.py (about 30 min: run only when named, as writer alone)
LOOP_SCENARIO = 'disturbed'         # sections 1 and 2 (the campaigns' default scenario)
GRAPH_SCENARIO = 'nominal'          # section 3: hsv-run's default scenario and controller
COMMAND_DURATIONS_S = (10.0, 1500.0)   # hsv-simulate: a short and a long run
BATCH_RUNS = 200
CAMPAIGN_RUNS = 1000
PACING_DURATION_S = 10.0
KERNEL_US_REFERENCE = 0.5           # µs a loop step (README, Speed) when section 1 is not run


def steps_of(scenario) -> int:
    """Samples of a run of ``scenario`` (its last step + 1)."""
    from hsv_msgs_py import topics as T
    return T.final_step(scenario.duration_s, T.sample_time_ns(scenario.sample_rate_hz)) + 1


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

    s = load_scenario(LOOP_SCENARIO)
    steps = steps_of(s)
    c = node_configs(s, 'backstepping')
    lp = L.compile_loop(c.plant, c.reference, c.eso, c.controller)
    no_env, no_tr = np.zeros(0), np.zeros((0, L.N_TRACE))
    L.run_loop(lp, L.loop_init(lp), L.law_work(lp), lp.final_step, no_tr, no_env, 1)       # warm

    def kernel() -> float:
        t0 = time.perf_counter()
        L.run_loop(lp, L.loop_init(lp), L.law_work(lp), lp.final_step, no_tr, no_env, 1)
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
    say(f'## 1. compiled loop ({s.name} scenario, {s.duration_s:g} s, {steps} samples, '
        'backstepping)')
    for name, xs in (('loop kernel alone (run_loop, no trace)', k),
                     ('offline runner, no bag (trace kept)', r),
                     ('offline runner with its bag', b)):
        us = [1e6 * x / steps for x in xs]
        rtf = [s.duration_s / x for x in xs]
        say(f'{name:<42} {stats(xs)} s   {stats(us)} µs/step   RTF {stats(rtf)}')
    return {'kernel_us': 1e6 * min(k) / steps, 'steps': steps}


def writer_section(n: int) -> None:
    """Our bag writer against the `mcap` library's `Writer` on the same run, each given what it
    takes: the same pre-serialised payloads (ours a (samples, size) array per topic, the library
    one bytes object per message, made before the clock starts), the real ros2msg schemas and
    the channels with their metadata, the same Metadata record, chunks of the same second each
    (the library's `flush()` closes its chunk where ours does), chunk, data-section and summary
    CRCs, message and chunk indexes, statistics, summary offsets, and the file fsynced. What the
    library cannot do alike: its zstd level (zstandard's default 3; ours 1), a batch API (one
    `add_message` call per message), schemas and channels before the first chunk (it puts them
    in it). Ours also writes metadata.yaml and the disk reserve (the whole bag directory)."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, IndexType, Writer

    from hsv_bag.rosbag2 import CUSTOM_METADATA, mcap_layout
    from hsv_bag.runbag import CHUNK_PERIOD_NS, RunBagWriter, run_topics
    from hsv_bringup.offline import bag_messages, custom_data, run_trace
    from hsv_bringup.scenario import load_scenario

    run = run_trace(load_scenario(LOOP_SCENARIO), 'backstepping')
    msgs = [(topic, rows[0:len(rows)]) for topic, rows in bag_messages(run)]   # encoded once
    total = sum(len(p) for _, p in msgs)
    custom = custom_data(run)
    schemas, channels = mcap_layout(run_topics())
    t_list = run.t_ns.tolist()
    samples = [[(cid, payload[i].tobytes()) for cid, (_t, payload) in enumerate(msgs, start=1)]
               for i in range(len(t_list))]              # channel ids 1.. in topic order, as ours
    periods = [t // CHUNK_PERIOD_NS for t in t_list]
    cuts = {i for i in range(1, len(t_list)) if periods[i] != periods[i - 1]}

    root = Path(tempfile.mkdtemp(prefix='hsv-bench-writer-'))
    made = itertools.count()

    def ours(compression: str) -> tuple[float, Path]:
        path = root / f'{next(made)}' / 'bag'
        t0 = time.perf_counter()
        with RunBagWriter(path, custom, compression=compression) as w:
            w.write_run(run.t_ns, msgs)
        return time.perf_counter() - t0, path / 'bag.mcap'

    def library(compression: CompressionType) -> tuple[float, Path]:
        path = root / f'{next(made)}.mcap'
        t0 = time.perf_counter()
        with open(path, 'wb') as f:
            w = Writer(f, chunk_size=1 << 40, compression=compression,
                       index_types=IndexType.ALL, enable_crcs=True, enable_data_crcs=True)
            w.start('ros2', 'mcap-python')
            sids = {s.id: w.register_schema(s.name, s.encoding, s.data) for s in schemas}
            for c in channels:
                w.register_channel(c.topic, c.message_encoding, sids[c.schema_id], c.metadata)
            w.add_metadata(CUSTOM_METADATA, custom)
            add, flush = w.add_message, w.flush
            for i, (t, items) in enumerate(zip(t_list, samples)):
                if i in cuts:
                    flush()                                   # the chunk ends where ours does
                for cid, data in items:
                    add(cid, t, data, t)
            w.finish()
            f.flush()
            os.fsync(f.fileno())
        return time.perf_counter() - t0, path

    def shape(path: Path) -> str:
        with open(path, 'rb') as f:
            st = make_reader(f).get_summary().statistics
        return (f'{st.message_count} messages, {st.chunk_count} chunks, '
                f'{path.stat().st_size / 1e6:.2f} MB')

    say(f'\nbag writer, {total} messages of a {run.scenario.duration_s:g} s run (the same '
        'payloads, schemas, chunks, CRCs and indexes; docs/bags.md):')
    size = {}
    try:
        for label, fn in (('ours, zstd (level 1)', lambda: ours('zstd')),
                          ('mcap library Writer, zstd (level 3)',
                           lambda: library(CompressionType.ZSTD)),
                          ('ours, uncompressed', lambda: ours('')),
                          ('mcap library Writer, uncompressed',
                           lambda: library(CompressionType.NONE))):
            fn()                                              # warm (imports, first pages)
            got = repeat(fn, n)
            xs = [x for x, _ in got]
            size[label] = got[0][1].stat().st_size
            say(f'  {label:<36} {stats(xs)} s   {stats([total / x / 1e6 for x in xs])} M '
                f'messages/s   {shape(got[0][1])}')
    finally:
        shutil.rmtree(root, ignore_errors=True)

    def runner(compression: str) -> float:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            r = run_trace(load_scenario(LOOP_SCENARIO), 'backstepping')
            with RunBagWriter(Path(tmp) / 'bag', custom_data(r), compression=compression) as w:
                w.write_run(r.t_ns, bag_messages(r))
            return time.perf_counter() - t0
    rz, ru = [], []
    for _ in range(max(n, 3)):
        rz.append(runner('zstd'))
        ru.append(runner(''))
    cost = statistics.median(rz) / statistics.median(ru) - 1
    ratio = size['ours, uncompressed'] / size['ours, zstd (level 1)']
    say(f'  compression: {ratio:.1f}x smaller; offline runner with its bag '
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
    a, b = COMMAND_DURATIONS_S
    short, long_ = repeat(lambda: cmd(a), n), repeat(lambda: cmd(b), n)
    extra = [y - x for x, y in zip(short, long_)]
    say(f'\nhsv-simulate, whole command: {a:g} s run {stats(short)} s, {b:g} s run '
        f'{stats(long_)} s; extra wall for {b - a:g} s simulated {stats(extra)} s = RTF '
        f'{stats([(b - a) / x for x in extra])}')


def batch_section(n: int, kernel_us: float, steps: int) -> float:
    import numba

    from hsv_bringup import loop as L
    from hsv_studies.campaign_plan import make_plan
    from hsv_studies.chunks import loop_params

    runs = BATCH_RUNS
    plan = make_plan(LOOP_SCENARIO, [], ['backstepping'], runs, 'paper', 1)
    lps = L.batch_list([loop_params(plan, plan.parsed.draw(1, k), 'backstepping')
                        for k in range(runs)])
    every, windows = plan.envelope_every, plan.windows            # as a campaign's chunk
    L.run_batch(L.batch_list([lps[0]]), every, windows)
    cores = numba.config.NUMBA_NUM_THREADS

    def batch(threads: int) -> float:
        numba.set_num_threads(threads)
        t0 = time.perf_counter()
        L.run_batch(lps, every, windows)
        return time.perf_counter() - t0
    one, alln = repeat(lambda: batch(1), n), repeat(lambda: batch(cores), n)
    numba.set_num_threads(cores)
    eff = [min(one) / (x * cores) for x in alln]
    say(f'\nbatch engine, {runs} runs of {plan.base.duration_s:g} s: 1 thread {stats(one)} s '
        f'({stats([runs / x for x in one])} runs/s), {cores} threads {stats(alln)} s '
        f'({stats([runs / x for x in alln])} runs/s); parallel efficiency {stats(eff)}')
    say(f'  one-run kernel speed x cores would give {cores * 1e6 / (kernel_us * steps):.0f} '
        'runs/s')
    return max(runs / x for x in alln)


def tuning_section() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([PY, '-m', 'hsv_design.tuning', '--out', f'{tmp}/g.yaml'],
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
    # Each node's configuration built from the run's parameters, as the node does (the plant's
    # initial state and the observer's b0 have no defaults: the run gives them).
    from hsv_bringup.scenario import load_scenario, loop_nodes, node_configs
    from hsv_msgs_py.config import flatten
    params = {role: flatten(cfg) for role, cfg in
              loop_nodes(node_configs(load_scenario('nominal'), 'backstepping')).items()}
    params['recorder'] = {}
    probe = ('import json, sys, time; t = time.perf_counter(); import rclpy; '
             't1 = time.perf_counter(); import {m}; from {c} import {k}; '
             'from hsv_msgs_py.config import from_flat; from_flat({k}, json.loads(sys.argv[1])); '
             'print(t1 - t, time.perf_counter() - t1)')
    for m, c, k, role in (('hsv_plant.node', 'hsv_plant.core', 'PlantNodeConfig', 'plant'),
                          ('hsv_eso.node', 'hsv_eso.core', 'EsoNodeConfig', 'eso'),
                          ('hsv_controller.node', 'hsv_controller.core', 'ControllerNodeConfig',
                           'controller'),
                          ('hsv_reference.node', 'hsv_reference.core', 'ReferenceNodeConfig',
                           'reference'),
                          ('hsv_bringup.recorder', 'hsv_bringup.recording', 'RecorderConfig',
                           'recorder')):
        xs = []
        for _ in range(3):
            out = subprocess.run([PY, '-c', probe.format(m=m, c=c, k=k),
                                  json.dumps(params[role])], check=True,
                                 capture_output=True, text=True).stdout.split()
            xs.append(float(out[1]))
        say(f'  {m:<22} import + config with a warm cache {stats(xs)} s (beyond rclpy)')


# -- 2. campaigns -----------------------------------------------------------------------------
def campaign_section(n: int, kernel_us: float, steps: int, batch_loops_s: float | None) -> None:
    import numba

    from hsv_studies.campaign_plan import load_plan
    cores = numba.config.NUMBA_NUM_THREADS
    walls, engines = [], []
    for _ in range(n):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([PY, '-m', 'hsv_studies.campaign', '--runs', str(CAMPAIGN_RUNS),
                            '--quiet', '--no-figures', '--out', f'{tmp}/c'], check=True,
                           capture_output=True)
            walls.append(time.perf_counter() - t0)
            engines.append(json.loads(Path(f'{tmp}/c/summary.json').read_text())['timing']
                           ['wall_s'])
            plan = load_plan(Path(f'{tmp}/c'))
            loops = plan.runs * len(plan.controllers)
            kept = sum(p.stat().st_size for p in Path(f'{tmp}/c/chunks').glob('*.npz')) / loops
            row = Path(f'{tmp}/c/runs.csv').stat().st_size / loops
    base, laws = plan.base, len(plan.controllers)
    ideal = cores * 1e6 / (kernel_us * steps)
    say(f'\n## 2. campaigns ({base.name}, dispersion {plan.parsed.name}, {plan.runs} draws x '
        f'{laws} laws x {base.duration_s:g} s = {loops * plan.samples / 1e6:.0f} M steps)')
    say(f'in-process, whole command incl. imports, draws, table and summary: {stats(walls)} s = '
        f'{stats([loops / w for w in walls])} loops/s; one-run kernel speed x {cores} cores '
        f'would be {ideal:.0f} loops/s (ratio {stats([loops / w / ideal for w in walls])})')
    engine = [loops / e for e in engines]
    say(f'the runs alone (summary.json timing): {stats(engines)} s = {stats(engine)} loops/s; '
        f'against the one-run kernel x {cores} cores {stats([e / ideal for e in engine])}'
        + ('' if batch_loops_s is None else
           f'; against the batch engine on {cores} threads (section 1, its best) '
           f'{batch_loops_s:.0f} loops/s: {stats([e / batch_loops_s for e in engine])}'))
    say(f'kept per run and law: {kept:.0f} B in chunks/ (metrics accumulator, status, '
        f'{plan.windows}-window float32 envelope, draw), {row:.0f} B of runs.csv; 100 000 runs x '
        f'{laws} laws: {1e5 * laws * kept / 1e6:.0f} MB on disk, streamed chunk by chunk')


def dask_section(n: int) -> None:
    """A Dask cluster here against in-process on the same cores (scripts/bench_dask.py)."""
    from bench_dask import dask_section as run
    run(n)


# -- 3. node graph ----------------------------------------------------------------------------
CONFIGS = {
    'default': [],
    'clock 10 Hz': ['--clock-rate', '10'],
    'clock 10 Hz, no true state/internals': ['--clock-rate', '10', '--record-exclude',
                                             'hsv/true_state,hsv/controller/internals',
                                             '--record-force'],
}


def deliveries(extra: list[str], sample_rate_hz: float) -> float:
    """Inter-process deliveries a step needs: every subscriber of every loop topic (the ESO
    reads the true state only with a live b0), /clock to the recorder and to the time source of
    every node but the plant, divided by the samples per tick."""
    from hsv_msgs_py import topics as T
    clock_hz = (float(extra[extra.index('--clock-rate') + 1]) if '--clock-rate' in extra
                else sample_rate_hz)
    excluded = set(extra[extra.index('--record-exclude') + 1].split(',')) \
        if '--record-exclude' in extra else set()
    n = 0.0
    for t in T.RECORDED:
        if t is T.CLOCK:
            n += (len(T.ROLES) - 1) * clock_hz / sample_rate_hz
            continue
        subs = len(t.subscribers) - (t is T.TRUE_STATE)
        n += subs - (t.name in excluded)
    return n


def graph_run(extra: list[str], duration: float | None = None) -> dict[str, float]:
    """One ``hsv-run`` of the graph scenario: the whole command's wall time as seen from here,
    and what the run wrote in its metrics.json: its duration and rate, the loop's wall time, a
    step's, and the CPU all nodes used a step in the loop (NaN if not measured)."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [PY, '-m', 'hsv_bringup.run', '--quiet', '--scenario', GRAPH_SCENARIO, '--out',
               f'{tmp}/r', *extra] + ([] if duration is None else ['--duration', str(duration)])
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr)
        record = json.loads(Path(f'{tmp}/r/metrics.json').read_text())
    run, timing = record['run'], record['timing']
    cpu = timing['nodes_cpu_us_per_step']
    return {'wall_s': wall, 'duration_s': run['duration_s'], 'rate_hz': run['sample_rate_hz'],
            'loop_s': timing['loop_wall_s'], 'step_us': timing['loop_step_us'],
            'cpu_us': math.nan if cpu is None else cpu}


def graph_section(n: int) -> None:
    """Per configuration: the step time against the CPU bound (the CPU every node used per
    step during the loop, read by hsv-run from /proc, over the cores: no loop can step faster),
    and the delivery model of that CPU (deliveries a step x CPU per delivery, ping-pong)."""
    from bench_rtt import measure_rtt_us
    rtt = measure_rtt_us(2000, 'events', raw=True)
    per = (rtt['cpu_ping_us'] + rtt['cpu_echo_us']) / 2 if rtt['cpu_ping_us'] else None
    from hsv_bringup.scenario import load_scenario
    s = load_scenario(GRAPH_SCENARIO)
    cores = len(os.sched_getaffinity(0))
    say(f'\n## 3. node graph (hsv-run, {s.name} {s.duration_s:g} s, backstepping, '
        f'{steps_of(s) - 1} steps)')
    say(f'middleware: round trip median {rtt["median_us"]:.0f} µs; one delivery (send + receive) '
        f'costs ≈ {per:.0f} µs of CPU in a ping-pong; {cores} cores' if per else
        'CPU per delivery: n/a')
    for name, extra in CONFIGS.items():
        runs = repeat(lambda e=extra: graph_run(e), n)
        step = [r['step_us'] for r in runs]
        cpu = [r['cpu_us'] for r in runs]    # µs of CPU a step of all nodes during the loop
        bound = [c / cores for c in cpu]
        rate = runs[0]['rate_hz']
        d = deliveries(extra, rate)
        say(f'{name}:')
        say(f'  whole {stats([r["wall_s"] for r in runs])} s, loop '
            f'{stats([r["loop_s"] for r in runs])} s (RTF '
            f'{stats([r["duration_s"] / r["loop_s"] for r in runs])}), {stats(step)} µs/step; '
            f'start-up + report (whole − loop) {stats([r["wall_s"] - r["loop_s"] for r in runs])}'
            ' s')
        say(f'  CPU of all nodes in the loop {stats(cpu)} µs/step → bound {stats(bound)} µs/step '
            f'(RTF {stats([1e6 / (b * rate) for b in bound])}); step / bound '
            f'{stats([s_ / b for s_, b in zip(step, bound)])}')
        if per:
            say(f'  delivery model: {d:.1f} deliveries/step x {per:.0f} µs = {d * per:.0f} µs of '
                f'CPU a step ({stats([100 * d * per / c for c in cpu])} % of the measured)')


def pacing_section(n: int) -> None:
    for factor in (1.0, 5.0):
        runs = repeat(lambda f=factor: graph_run(['--real-time-factor', str(f)],
                                                 PACING_DURATION_S), n)
        got = [r['duration_s'] / r['loop_s'] for r in runs]
        say(f'pacing --real-time-factor {factor:g}, {PACING_DURATION_S:g} s run: achieved '
            f'{stats(got)} '
            f'(error {stats([100 * abs(g - factor) / factor for g in got])} %)')


def main() -> int:
    from hsv_msgs_py.status import ArgumentParser
    ap = ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=REPEAT, help='repeats of each figure (3)')
    ap.add_argument('--only', default='', help='comma-separated sections: loop,campaign,dask,'
                    'graph,laws,interface,profile,external (default all); writer: the bag-writer '
                    'part of loop alone; scale: campaigns of 10^3..10^5 draws (only when named)')
    args = ap.parse_args()
    only = {x.strip() for x in args.only.split(',') if x.strip()}
    unknown = sorted(only - set(SECTIONS))
    if unknown:
        ap.error(f'--only {unknown[0]!r} is not a section: allowed {", ".join(SECTIONS)}')
    only = only or set(SECTIONS) - {'writer', 'scale'}
    n = args.repeat
    say(f'# scripts/bench.sh: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at '
        f'start, each figure {n}x as min / median')
    ref, batch_loops_s = None, None
    if 'loop' in only:
        ref = loop_section(n)
        writer_section(n)
        command_section(n)
        batch_loops_s = batch_section(n, ref['kernel_us'], ref['steps'])
        tuning_section()
        compile_section()
    elif 'writer' in only:
        writer_section(n)
    if 'campaign' in only:
        if ref is None:                  # section 1 not run: the README's kernel figure
            from hsv_bringup.scenario import load_scenario
            ref = {'kernel_us': KERNEL_US_REFERENCE,
                   'steps': steps_of(load_scenario(LOOP_SCENARIO))}
        campaign_section(n, ref['kernel_us'], ref['steps'], batch_loops_s)
    if 'dask' in only:
        dask_section(n)
    if 'graph' in only:
        graph_section(n)
        pacing_section(n)
    if 'laws' in only:
        from bench_laws import laws_section
        laws_section(n)
    if 'interface' in only:
        from bench_laws import interface_section
        interface_section(n)
    if 'profile' in only:
        from bench_profile import profile_section
        profile_section(LOOP_SCENARIO, 'backstepping')
    if 'external' in only:
        from bench_external import external_section
        external_section(n)
    if 'scale' in only:
        from bench_scale import scale_section
        scale_section(n)
    say(f'\nload average at the end {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
