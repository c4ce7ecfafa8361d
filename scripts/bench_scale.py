"""Section ``scale`` of scripts/bench.py (``scripts/bench.sh --only scale``): prints numbers,
asserts nothing.

Campaigns of :data:`DRAWS` draws x 2 laws (``hsv-campaign --runs N --controller
backstepping,adrc``: the disturbed scenario, the paper dispersion, figures on, as a user runs
it), each the whole command in a child process: its wall time, its peak resident memory (the
child's own ``ru_maxrss`` from ``os.wait4``), the closed loops a second, the time after the
runs (the table streamed from the chunks, the summary and the figures: the whole command less
the runs' wall time in summary.json, less the imports), and what it wrote. The smallest size is
measured REPEAT times (min / median); the larger ones once each (a 10^5-draw campaign takes
about 25 minutes of both cores here), which the output says.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PY = sys.executable
DRAWS = (1000, 10_000, 100_000)
CONTROLLERS = 'backstepping,adrc'
REPEATED_MAX_DRAWS = 1000            # sizes above this are measured once
RSS_LIMIT_MB = 1000.0                # issue 20's bound for 10^5 draws x 2 laws


def stats(xs: list[float]) -> str:
    return f'{min(xs):.3g} / {statistics.median(xs):.3g}' if len(xs) > 1 else f'{xs[0]:.3g}'


def campaign(draws: int) -> dict[str, float]:
    """One whole campaign command: wall s, peak RSS MB, the runs' wall s, the bytes written."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'c'
        t0 = time.perf_counter()
        proc = subprocess.Popen([PY, '-m', 'hsv_studies.campaign', '--runs', str(draws),
                                 '--controller', CONTROLLERS, '--quiet', '--out', str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        with proc.stderr:
            err = proc.stderr.read()
        _, status, usage = os.wait4(proc.pid, 0)        # this child's own peak RSS
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise SystemExit(f'bench.py: error: the {draws}-draw campaign exited with '
                             f'{proc.returncode}: {err.decode(errors="replace").strip()[-300:]}')
        timing = json.loads((out / 'summary.json').read_text())['timing']
        return {'wall_s': wall, 'rss_mb': usage.ru_maxrss / 1024.0,     # Linux: kB
                'runs_s': timing['wall_s'], 'loops': timing['loops'],
                'chunks_mb': sum(p.stat().st_size for p in (out / 'chunks').glob('*.npz')) / 1e6,
                'csv_mb': (out / 'runs.csv').stat().st_size / 1e6}


def scale_section(n: int, draws: tuple[int, ...] = DRAWS) -> None:
    from hsv_bringup.scenario import load_scenario
    from hsv_studies.campaign_plan import make_plan
    plan = make_plan('disturbed', [], CONTROLLERS.split(','), 1, 'paper', 1)
    laws, windows = len(plan.controllers), plan.windows
    print(f'\n## scale: campaigns of {", ".join(f"{d:,}" for d in draws)} draws x {laws} laws '
          f'({load_scenario("disturbed").duration_s:g} s, dispersion paper, figures on; the '
          f'whole command; sizes above {REPEATED_MAX_DRAWS:,} draws measured once)', flush=True)
    print('| draws | runs | wall [s] | loops/s | after the runs [s] | peak RSS [MB] | '
          'envelope kept [MB] | chunks/ [MB] | runs.csv [MB] |', flush=True)
    print('|---|---|---|---|---|---|---|---|---|', flush=True)
    for d in draws:
        got = [campaign(d) for _ in range(n if d <= REPEATED_MAX_DRAWS else 1)]
        g = got[0]
        rss = [x['rss_mb'] for x in got]
        print(f'| {d:,} | {len(got)} | {stats([x["wall_s"] for x in got])} | '
              f'{stats([x["loops"] / x["wall_s"] for x in got])} | '
              f'{stats([x["wall_s"] - x["runs_s"] for x in got])} | {stats(rss)}'
              f'{"" if max(rss) < RSS_LIMIT_MB else " (over 1 GB)"} | '
              f'{laws * d * windows * 4 / 1e6:.0f} | {g["chunks_mb"]:.0f} | {g["csv_mb"]:.1f} |',
              flush=True)
    print(f'(envelope kept: the figures\' {windows}-window float32 envelope per run and law, the '
          'one part of memory that grows with the draws; the table streams from chunks/ one '
          'chunk at a time; "after the runs" includes the imports)', flush=True)
