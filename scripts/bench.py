"""Speed of the product on this machine: prints numbers, asserts nothing.

1. offline runner, the 150 s nominal scenario with each controller: wall time, real-time factor
   (with the bag written, as users run it), and the cores alone (no bag) for reference;
2. node graph, the same scenario through ``hsv-run`` (6 processes): wall time of the whole run
   and of the loop alone (first to last loop message), real-time factor, time per step, and the
   CPU time all processes used per step (the whole run minus a 1 s run of the same graph, so
   start-up and shut-down drop out);
3. the middleware floor, measured in the same run: the median round trip of a minimal
   publish→reply between two processes (EventsExecutor, raw CDR, the loop QoS), times the
   number of one-way hops on the loop's critical path (plant → ESO → controller → plant: 3),
   halved because a round trip is two hops;
4. the CPU bound: what one delivery (a send and its receive) costs the machine in CPU, from the
   same round trips, times the deliveries a step needs by the topic contract, divided by the
   cores. The loop cannot run faster than this whatever the latency, because on a small machine
   every process's middleware work shares the same cores.

Targets (issue 4): node-graph real-time factor ≥ 20 and a step within 1.5x the floor; offline
≥ 200.
"""
import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_rtt import measure_rtt_us

from hsv_bringup.offline import simulate
from hsv_bringup.run import MODULES
from hsv_bringup.scenario import load_scenario
from hsv_msgs_py import topics as T

HOPS = 3   # plant → eso → controller → plant


def offline(controller: str, duration_s: float, bag: bool) -> float:
    s = load_scenario('nominal', [f'duration_s={duration_s}'])
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        simulate(s, controller, Path(tmp) / 'bag' if bag else None)
        return time.perf_counter() - t0


def node_graph(controller: str, duration_s: float) -> tuple[float, float, float]:
    """(wall s, loop s, CPU s of every process of the run) of one ``hsv-run``."""
    with tempfile.TemporaryDirectory() as tmp:
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, '-m', 'hsv_bringup.run', '--quiet', '--controller',
                               controller, '--duration', str(duration_s), '--out',
                               str(Path(tmp) / 'run')], capture_output=True, text=True,
                              timeout=600)
        wall = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)   # hsv-run reaps its nodes
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    loop = float(re.search(r'the loop alone ([\d.]+) s', proc.stderr).group(1))
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    return wall, loop, cpu


def deliveries_per_step() -> dict[str, int]:
    """Inter-process deliveries of one sample in the default graph, by topic (the contract's
    subscribers; /clock goes to every node but the plant that publishes it)."""
    out = {t.name: len(t.subscribers) for t in T.RECORDED if t is not T.CLOCK}
    out[T.TRUE_STATE.name] -= 1      # the ESO reads it only with b0.source: live
    out[T.CLOCK.name] = len(MODULES) - 1
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=150.0, help='simulated seconds')
    args = ap.parse_args()
    d = args.duration
    steps = round(d * 100)
    print(f'# bench: nominal scenario, {d:g} s simulated, {steps} steps at 100 Hz')
    print('\n## offline runner (one process, same cores as the nodes)')
    print(f'{"controller":<14}{"bag":>5}{"wall s":>9}{"RTF":>8}{"µs/step":>9}')
    offline('backstepping', 1.0, True)   # warm-up: first imports and table builds
    for c in ('backstepping', 'adrc'):
        for bag in (True, False):
            w = offline(c, d, bag)
            print(f'{c:<14}{"yes" if bag else "no":>5}{w:9.2f}{d / w:8.1f}{1e6 * w / steps:9.1f}')
    print('\n## node graph (hsv-run: plant, reference, eso, controller, recorder)')
    print(f'{"controller":<14}{"wall s":>9}{"RTF":>8}{"loop s":>9}{"loop RTF":>10}{"µs/step":>9}'
          f'{"CPU µs/step":>13}')
    _, _, cpu_short = node_graph('backstepping', 1.0)   # start-up + shut-down, ~no loop
    loops, cpus = {}, {}
    for c in ('backstepping', 'adrc'):
        wall, loop, cpu = node_graph(c, d)
        loops[c] = loop
        cpus[c] = 1e6 * (cpu - cpu_short) / max(1, steps - 100)
        print(f'{c:<14}{wall:9.2f}{d / wall:8.1f}{loop:9.2f}{d / loop:10.1f}'
              f'{1e6 * loop / steps:9.1f}{cpus[c]:13.0f}')
    print('\n## middleware floor (same machine, same run)')
    rtt = measure_rtt_us(2000, 'events', raw=True)
    floor = HOPS * rtt['median_us'] / 2
    print(f'round trip publish→reply (EventsExecutor, raw): median {rtt["median_us"]:.0f} µs, '
          f'p90 {rtt["p90_us"]:.0f} µs')
    print(f'floor per step = {HOPS} hops x RTT/2 = {floor:.0f} µs  (RTF ceiling '
          f'{1e6 / 100 / floor:.1f})')
    for c, loop in loops.items():
        step = 1e6 * loop / steps
        print(f'{c}: step {step:.0f} µs = {step / floor:.2f} x floor')
    print('\n## CPU bound (same round trips)')
    if rtt['cpu_ping_us'] is None or rtt['cpu_echo_us'] is None:
        print('CPU per process not available here (no /proc)')
        return 0
    per_delivery = (rtt['cpu_ping_us'] + rtt['cpu_echo_us']) / 2
    cores = len(os.sched_getaffinity(0))
    deliveries = deliveries_per_step()
    n = sum(deliveries.values())
    bound = n * per_delivery / cores
    print(f'CPU per round trip: ping {rtt["cpu_ping_us"]:.0f} µs + echo '
          f'{rtt["cpu_echo_us"]:.0f} µs → one delivery (send + receive) ≈ {per_delivery:.0f} µs')
    print(f'deliveries per step: {n} (' + ', '.join(f'{k} {v}' for k, v in deliveries.items())
          + ')')
    print(f'bound: {n} x {per_delivery:.0f} µs / {cores} cores = {bound:.0f} µs a step '
          f'(RTF ceiling {1e6 / 100 / bound:.1f}) before any computation')
    for c, loop in loops.items():
        step = 1e6 * loop / steps
        print(f'{c}: step {step:.0f} µs = {step / bound:.2f} x CPU bound; deliveries are '
              f'≈ {100 * n * per_delivery / cpus[c]:.0f} % of the {cpus[c]:.0f} µs of CPU a '
              f'step uses')
    return 0


if __name__ == '__main__':
    sys.exit(main())
