"""Section ``external`` of scripts/bench.py: prints numbers, asserts nothing.

External campaigns (``hsv-campaign --external``): a campaign of :data:`RUNS` draws of the
disturbed scenario shortened to :data:`DURATION_S`, backstepping in the compiled loop beside an
external PD node (test/_external_pd.py: plain rclpy, a Python process per run) through the
node graph, with ``--graph-jobs 1`` and ``2`` (alternating, REPEAT times each). Printed as
min / median: node-graph runs per minute (the campaign's ``runs/timing.json``: the external
phase alone), one run's wall time and its start-up (the user's node started to the plant's
sample 0; each run's ``external.json``), the whole command.
"""
from __future__ import annotations

import json
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PY = sys.executable
RUNS = 6
DURATION_S = 10.0                  # 1001 samples a run
JOBS = (1, 2)
NODE = shlex.join([PY, str(REPO / 'test' / '_external_pd.py')])


def stats(xs: list[float]) -> str:
    return f'{min(xs):.3g} / {statistics.median(xs):.3g}'


def campaign(jobs: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'c'
        t0 = time.perf_counter()
        subprocess.run([PY, '-m', 'hsv_studies.campaign', '--controller', 'backstepping',
                        '--runs', str(RUNS), '--set', f'duration_s={DURATION_S}', '--quiet',
                        '--no-figures', '--out', str(out), '--external', f'pd={NODE}',
                        '--graph-jobs', str(jobs)], check=True, capture_output=True,
                       timeout=3600)
        whole = time.perf_counter() - t0
        timing = json.loads((out / 'runs' / 'timing.json').read_text())
        results = [json.loads((out / 'runs' / 'pd' / str(k) / 'external.json').read_text())
                   for k in range(RUNS)]
    failed = sum(r['outcome'] != 'complete' for r in results)
    return {'per_min': timing['runs_per_min'], 'whole_s': whole, 'failed': failed,
            'run_s': statistics.median(r['timing']['wall_s'] for r in results),
            'ready_s': statistics.median(r['ready_wall_s'] for r in results)}


def external_section(n: int) -> None:
    print(f'\n## external campaigns ({RUNS} draws of disturbed, {DURATION_S:g} s each: '
          'backstepping in the compiled loop, an external rclpy PD node through the node '
          'graph)', flush=True)
    got: dict[int, list[dict[str, float]]] = {j: [] for j in JOBS}
    for _ in range(n):
        for j in JOBS:
            got[j].append(campaign(j))
    for j in JOBS:
        g = got[j]
        print(f'--graph-jobs {j}: {stats([x["per_min"] for x in g])} node-graph runs/min; a run '
              f'{stats([x["run_s"] for x in g])} s (median of its {RUNS}), of which start-up '
              f'{stats([x["ready_s"] for x in g])} s; whole command '
              f'{stats([x["whole_s"] for x in g])} s; failed runs '
              f'{sum(x["failed"] for x in g)}', flush=True)
    ratio = [b['per_min'] / a['per_min'] for a, b in zip(got[JOBS[0]], got[JOBS[1]])]
    print(f'--graph-jobs {JOBS[1]} against {JOBS[0]}: throughput x {stats(ratio)}', flush=True)
