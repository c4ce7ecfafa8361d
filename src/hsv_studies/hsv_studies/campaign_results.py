"""What a finished campaign writes: the table, the summary, the figures, the worst cases, and
re-runs of single draws as ordinary run directories (ROS-free but for ``--graph`` re-runs,
which start ``hsv-run``)."""
from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hsv_bringup.metrics import METRIC_KEYS
from hsv_studies import table
from hsv_studies.chunks import Plan, chunk_metrics, run_scenario


def assemble(plan: Plan, chunks: list[dict[str, Any]]) -> tuple[list[dict[str, Any]],
                                                                dict[str, np.ndarray]]:
    """The table's rows sorted by (run, controller) and the envelope per controller
    (runs, windows), from the chunks (each run once; the first copy wins)."""
    by_run: dict[int, list[dict[str, Any]]] = {}
    env = {c: np.full((plan.runs, plan.windows), np.nan, dtype=np.float32)
           for c in plan.controllers}
    for ch in chunks:
        metrics = chunk_metrics(plan, ch)
        for i, k in enumerate(int(x) for x in ch['runs']):
            if k in by_run or k >= plan.runs:
                continue
            rows = []
            for ci, c in enumerate(plan.controllers):
                rows.append(table.row_of(k, c, plan.seed, ch['draws'][i],
                                         int(ch['status'][ci, i]), metrics[ci][i],
                                         ch['errors'].get((ci, i), '')))
                env[c][k] = ch['env'][ci, i]
            by_run[k] = rows
    rows = [r for k in sorted(by_run) for r in by_run[k]]
    return rows, env


def rerun_offline(plan: Plan, values: dict[str, Any], controller: str, run_dir: Path) -> Any:
    """One draw as an offline run directory with its full bag; returns the OfflineRun."""
    from hsv_bringup.offline import run_trace, write_run_dir
    run_dir.mkdir(parents=True, exist_ok=False)
    run = run_trace(run_scenario(plan, values), controller)
    write_run_dir(run, run_dir)
    return run


def rerun_graph(plan: Plan, values: dict[str, Any], controller: str, run_dir: Path) -> dict:
    """One draw through the node graph (``hsv-run`` on the draw's resolved scenario file);
    returns the metrics it wrote (metrics.json)."""
    import json
    scenario = run_scenario(plan, values)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    path = run_dir.parent / f'{run_dir.name}.scenario.yaml'
    path.write_text(scenario.to_yaml())
    proc = subprocess.run([sys.executable, '-m', 'hsv_bringup.run', '--quiet', '--scenario',
                           str(path), '--controller', controller, '--out', str(run_dir)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f'node-graph re-run failed (exit {proc.returncode}): '
                           + (proc.stderr.strip().splitlines() or ['no output'])[-1])
    return json.loads((run_dir / 'metrics.json').read_text())['metrics']


def compare_row(row: dict[str, Any], metrics: dict[str, Any]) -> list[str]:
    """The metrics that differ from the table's row (exact comparison; NaN equals NaN)."""
    def same(a: float, b: float) -> bool:
        return a == b or (math.isnan(a) and math.isnan(b))
    return [f'{k}: row {row[k]!r}, re-run {metrics[k]!r}' for k in METRIC_KEYS
            if not same(float(row[k]), float(metrics[k]))]


def write_figures(plan: Plan, rows: list[dict[str, Any]], env: dict[str, np.ndarray],
                  out: Path) -> list[str]:
    from hsv_bringup.figures import Plotted
    from hsv_bringup.figures import write_figures as single_run_figures
    from hsv_bringup.offline import run_data, run_trace
    from hsv_studies import campaign_figures as F

    fig_dir = out / 'figures'
    fig_dir.mkdir(exist_ok=True)
    F.plot_envelope(env, plan.envelope_every / plan.base.sample_rate_hz,
                    fig_dir / 'envelope.png')
    F.plot_ecdf(rows, plan.controllers, fig_dir / 'ecdf.png')
    F.plot_scatter(rows, plan.controllers, plan.parsed.keys, fig_dir / 'scatter.png')
    worst = table.worst_row(rows)            # the worst draw over every controller
    values = {k: worst[k] for k in plan.parsed.keys}
    runs = [Plotted(f'{c} (run #{worst["run"]})', run_data(run_trace(
        run_scenario(plan, values), c)), plan.base.plant.fin_limit_deg)
        for c in plan.controllers]
    (fig_dir / 'worst_run').mkdir(exist_ok=True)
    single_run_figures(runs, fig_dir / 'worst_run')
    return ['envelope', 'ecdf', 'scatter', 'worst_run/tracking', 'worst_run/error',
            'worst_run/fin']


def worst_cases(plan: Plan, rows: list[dict[str, Any]], out: Path, generations: int,
                say: Callable[[str], None]) -> dict[str, Any]:
    """The search per controller, each result re-run in full (``worst-case/<controller>/``)."""
    from hsv_studies.worst_case import search
    found = {}
    for c in plan.controllers:
        w = table.worst_row(rows, c)
        res = search(plan, c, {k: w[k] for k in plan.parsed.keys}, w['run'], w['max_err_deg'],
                     generations, say)
        run = rerun_offline(plan, res.values, c, out / 'worst-case' / c)
        say(f'{c}: worst case peak error {res.peak_err_deg:.4g} deg (campaign worst '
            f'{res.campaign_peak_err_deg:.4g} deg, run #{res.campaign_run}); re-run in full: '
            f'max |e| {run.metrics.max_err_deg:.4g} deg in {out / "worst-case" / c}')
        found[c] = res.as_dict()
    return found
