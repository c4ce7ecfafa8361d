"""Speed of the product on this machine: prints numbers, asserts nothing.

1. offline runner, the 150 s nominal scenario with each controller: wall time, real-time factor
   (with the bag written, as users run it), and the cores alone (no bag) for reference;
2. node graph, the same scenario through ``hsv-run`` (6 processes): wall time of the whole run
   and of the loop alone (first to last loop message), real-time factor, time per step;
3. the middleware floor, measured in the same run: the median round trip of a minimal
   publish→reply between two processes (EventsExecutor, raw CDR, the loop QoS), times the
   number of one-way hops on the loop's critical path (plant → ESO → controller → plant: 3),
   halved because a round trip is two hops.

Targets (issue 4): node-graph real-time factor ≥ 20 and a step within 1.5x the floor; offline
≥ 200.
"""
import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_rtt import measure_rtt_us  # noqa: E402

from hsv_bringup.offline import simulate  # noqa: E402
from hsv_bringup.scenario import load_scenario  # noqa: E402

HOPS = 3   # plant → eso → controller → plant


def offline(controller: str, duration_s: float, bag: bool) -> float:
    s = load_scenario('nominal', [f'duration_s={duration_s}'])
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        simulate(s, controller, Path(tmp) / 'bag' if bag else None)
        return time.perf_counter() - t0


def node_graph(controller: str, duration_s: float) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, '-m', 'hsv_bringup.run', '--quiet', '--controller',
                               controller, '--duration', str(duration_s), '--out',
                               str(Path(tmp) / 'run')], capture_output=True, text=True,
                              timeout=600)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    loop = float(re.search(r'the loop alone ([\d.]+) s', proc.stderr).group(1))
    return wall, loop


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
    print(f'{"controller":<14}{"wall s":>9}{"RTF":>8}{"loop s":>9}{"loop RTF":>10}{"µs/step":>9}')
    loops = {}
    for c in ('backstepping', 'adrc'):
        wall, loop = node_graph(c, d)
        loops[c] = loop
        print(f'{c:<14}{wall:9.2f}{d / wall:8.1f}{loop:9.2f}{d / loop:10.1f}'
              f'{1e6 * loop / steps:9.1f}')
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
    return 0


if __name__ == '__main__':
    sys.exit(main())
