"""What a finished campaign writes: the table, the summary, the figures, the worst cases, and
re-runs of single draws as ordinary run directories (ROS-free but for ``--graph`` re-runs,
which start ``hsv-run``)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from hsv_bringup import loop as L
from hsv_bringup.metrics import METRIC_KEYS
from hsv_msgs_py import topics as T
from hsv_studies import external, table
from hsv_studies.campaign_plan import chunk_paths, read_chunk
from hsv_studies.chunks import STATUS_CONFIG, Plan, chunk_metrics, run_scenario


def stop_reason(plan: Plan, controller: str, status: int, acc_row: np.ndarray) -> str:
    """Why a run's loop stopped, in the offline runner's words (the same line its re-run
    records as its outcome): the plant broke down, the observer's input was not finite, or the
    law returned a non-finite command, with the time. '' for a run that did not stop."""
    from hsv_bringup.offline import _loop_failure  # the one wording of a loop's failure
    from hsv_controller.registry import get_law

    if status in (L.STATUS_OK, STATUS_CONFIG):
        return ''
    done = int(acc_row[0])                               # samples complete (MetricsAcc.n)
    return _loop_failure(status, T.seconds(max(done - 1, 0) * plan.sample_time_ns),
                         get_law(controller).name, T.seconds(done * plan.sample_time_ns))


class _ChunkRows:
    """The table's rows of one chunk's runs, each run's made when asked."""

    def __init__(self, plan: Plan, ch: dict[str, Any]) -> None:
        self.plan, self.ch = plan, ch
        self.metrics = chunk_metrics(plan, ch)
        self.at: dict[int, int] = {}
        for i, k in enumerate(int(x) for x in ch['runs']):
            self.at.setdefault(k, i)                 # the first copy wins

    def run(self, k: int) -> tuple[list[dict[str, Any]], np.ndarray]:
        """Run k's rows (one per controller, in the plan's order) and its envelope
        (controllers, windows)."""
        plan, ch, i = self.plan, self.ch, self.at[k]
        rows = []
        for ci, c in enumerate(plan.controllers):
            st = int(ch['status'][ci, i])
            rows.append(table.row_of(k, c, plan.seed, ch['draws'][i], st, self.metrics[ci][i],
                                     ch['errors'].get((ci, i))
                                     or stop_reason(plan, c, st, ch['acc'][ci, i])))
        return rows, ch['env'][:, i]


def runs_in_order(plan: Plan, out: Path) -> Iterator[tuple[int, list[dict[str, Any]],
                                                           np.ndarray]]:
    """Every run of the campaign's chunks once, in run order: (k, its rows, its envelope). A
    run found in several chunks is the first chunk's (in name order); runs outside the plan
    are left out. Only the chunks holding runs still to come are held, each dropped after its
    last run: one at a time for chunks of consecutive runs, as the campaign writes them (the
    chunks of a resumed campaign may interleave: then those that overlap)."""
    paths = chunk_paths(out)
    owner = np.full(plan.runs, -1, dtype=np.int64)
    for j, path in enumerate(paths):
        with np.load(path) as z:
            runs = np.asarray(z['runs'], dtype=np.int64)     # the runs alone, not the arrays
        runs = runs[(runs >= 0) & (runs < plan.runs)]
        owner[runs[owner[runs] < 0]] = j
    todo = np.flatnonzero(owner >= 0)
    last = dict(zip(owner[todo].tolist(), todo.tolist()))   # the last run of each chunk
    held: dict[int, _ChunkRows] = {}
    for k, j in zip(todo.tolist(), owner[todo].tolist()):
        if j not in held:
            held[j] = _ChunkRows(plan, read_chunk(paths[j]))
        rows, env = held[j].run(k)
        if last[j] == k:
            del held[j]
        yield k, rows, env


def write_table(plan: Plan, out: Path, envelope: bool = True
                ) -> tuple[Any, table.Columns, dict[str, np.ndarray] | None]:
    """``runs.csv`` from the chunks, written run by run as each chunk is read, the rows of the
    external controllers (``--external``) beside the laws'. Returns (the plan or its
    :class:`~hsv_studies.external.CampaignView`, the table's columns per controller for the
    summary, the figures and the worst-case search, and with ``envelope`` the envelope per
    law (runs, windows) float32, NaN for a run not done)."""
    view, externals = external.view_of(plan, out)
    cols = table.Columns(view.controllers, plan.parsed.keys)
    env = {c: np.full((plan.runs, plan.windows), np.nan, dtype=np.float32)
           for c in plan.controllers} if envelope else None

    def rows() -> Iterator[dict[str, Any]]:
        for k, mine, e in runs_in_order(plan, out):
            if env is not None:
                for ci, c in enumerate(plan.controllers):
                    env[c][k] = e[ci]
            for r in external.with_external(plan, externals, k, mine, out):
                cols.add(r)
                yield r
    table.write_rows(out / 'runs.csv', plan.parsed.keys, rows())
    return view, cols, env


def rerun_offline(plan: Plan, values: dict[str, Any], controller: str, run_dir: Path) -> Any:
    """One draw as an offline run directory with its full bag; returns the OfflineRun."""
    from hsv_bringup.offline import run_trace, write_run_dir
    run_dir.mkdir(parents=True, exist_ok=False)
    run = run_trace(run_scenario(plan, values), controller)
    write_run_dir(run, run_dir)
    return run


class GraphRunFailed(ValueError):
    """A node-graph re-run stopped without metrics (one line: hsv-run's reason)."""


def graph_scenario_yaml(scenario: Any, controller: str) -> str:
    """The scenario file ``hsv-run --controller controller`` reads for a re-run: the draw's
    resolved scenario without the sections of the plan's other ``module.path:NAME`` laws (a
    fresh process knows a law's section by its name only once that law is named by
    ``--controller``; the sections of other laws do not enter this run)."""
    import yaml

    from hsv_controller.registry import get_law, law_names
    data = yaml.safe_load(scenario.to_yaml())
    keep = set(law_names()) | {get_law(controller).name}
    data['controller'] = {k: v for k, v in (data.get('controller') or {}).items() if k in keep}
    return yaml.safe_dump(data, sort_keys=False)


def rerun_graph(plan: Plan, values: dict[str, Any], controller: str, run_dir: Path) -> dict:
    """One draw through the node graph (``hsv-run`` on the draw's resolved scenario file, in an
    environment like this process's: a ``module.path:NAME`` law must be importable there too);
    returns the metrics it wrote (metrics.json). :class:`GraphRunFailed` when it stopped
    without them (e.g. the law's non-finite command stopped it: hsv-run's reason)."""
    scenario = run_scenario(plan, values)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    path = run_dir.parent / f'{run_dir.name}.scenario.yaml'
    path.write_text(graph_scenario_yaml(scenario, controller))
    proc = subprocess.run([sys.executable, '-m', 'hsv_bringup.run', '--quiet', '--scenario',
                           str(path), '--controller', controller, '--out', str(run_dir)],
                          capture_output=True, text=True)
    record = run_dir / 'metrics.json'
    if proc.returncode != 0 and not record.is_file():
        lines = [ln for ln in proc.stderr.strip().splitlines() if ': error: ' in ln] or \
            proc.stderr.strip().splitlines() or ['no output']
        raise GraphRunFailed(f'node-graph re-run of {controller} failed (exit {proc.returncode}): '
                             + lines[0].split(': error: ', 1)[-1])
    return json.loads(record.read_text())['metrics']


def compare_row(row: dict[str, Any], metrics: dict[str, Any]) -> list[str]:
    """The metrics that differ from the table's row (exact comparison; NaN equals NaN)."""
    def same(a: float, b: float) -> bool:
        return a == b or (math.isnan(a) and math.isnan(b))
    return [f'{k}: row {row[k]!r}, re-run {metrics[k]!r}' for k in METRIC_KEYS
            if not same(float(row[k]), float(metrics[k]))]


def write_figures(plan: Plan, cols: table.Columns, env: dict[str, np.ndarray],
                  out: Path) -> list[str]:
    from hsv_bringup.figures import Plotted
    from hsv_bringup.figures import write_figures as single_run_figures
    from hsv_bringup.offline import run_data, run_trace
    from hsv_studies import campaign_figures as F

    fig_dir = out / 'figures'
    fig_dir.mkdir(exist_ok=True)
    F.plot_envelope(env, plan.envelope_every / plan.base.sample_rate_hz,
                    fig_dir / 'envelope.png')
    F.plot_ecdf(cols, plan.controllers, fig_dir / 'ecdf.png')
    F.plot_scatter(cols, plan.controllers, plan.parsed.keys, fig_dir / 'scatter.png')
    worst = cols.worst(plan.controllers)     # the worst draw over every controller
    values = {k: worst[k] for k in plan.parsed.keys}
    runs = [Plotted(f'{c} (run #{worst["run"]})', run_data(run_trace(
        run_scenario(plan, values), c)), plan.base.plant.fin_limit_deg)
        for c in plan.controllers]
    (fig_dir / 'worst_run').mkdir(exist_ok=True)
    single_run_figures(runs, fig_dir / 'worst_run')
    return ['envelope', 'ecdf', 'scatter', 'worst_run/tracking', 'worst_run/error',
            'worst_run/fin']


def worst_cases(plan: Plan, cols: table.Columns, out: Path, generations: int,
                say: Callable[[str], None]) -> dict[str, Any]:
    """The search per controller, each result re-run in full (``worst-case/<controller>/``)."""
    from hsv_studies.worst_case import search
    found = {}
    for c in plan.controllers:
        w = cols.worst(c)
        res = search(plan, c, {k: w[k] for k in plan.parsed.keys}, w['run'], w['max_err_deg'],
                     generations, say)
        run = rerun_offline(plan, res.values, c, out / 'worst-case' / c)
        say(f'{c}: worst case peak error {res.peak_err_deg:.4g} deg (campaign worst '
            f'{res.campaign_peak_err_deg:.4g} deg, run #{res.campaign_run}); re-run in full: '
            f'max |e| {run.metrics.max_err_deg:.4g} deg in {out / "worst-case" / c}')
        found[c] = res.as_dict()
    return found
