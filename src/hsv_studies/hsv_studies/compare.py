"""Compare run bags: a metrics table (Markdown, JSON) and overlay figures on shared time axes.

``hsv-compare BAG [BAG ...] [--out DIR]``

``BAG`` is a bag directory or a run directory holding ``bag/``. Writes into ``DIR`` (default
``./compare-<YYYYmmdd-HHMMSS>``):

* ``metrics.md``, ``metrics.json``: per run its label, scenario, controller, law variant, source,
  what differs from the other runs (the scenario keys whose values differ: a sweep compared this
  way reads as one) and the metrics of :mod:`hsv_bringup.metrics`; the best value per column is
  marked, and values within :data:`TIE_REL` of it are marked too (a tie: ``best`` in the JSON
  lists every run that ties); runs outside the model's fit box are marked '†';
* each run's controller internals, the fields its law declares, with their units (min, max
  and final value; :mod:`hsv_studies.internals`), for any law;
* the figures of :mod:`hsv_bringup.figures` (tracking, error, fin, disturbance, adaptation,
  flight) and ``internals`` (each run's internals, one axes per field, labelled with its
  unit).

Runs of different scenarios or time spans are compared over the span they all cover, with a
warning on stderr. The table goes to stdout. A path that is not a readable run bag gives a
one-line error and exit code 2. ROS-free.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hsv_bag.rosbag2 import BagError, resolve_bag
from hsv_bag.runbag import SCENARIO_KEY, RunData, load_run
from hsv_bringup.figures import DPI, Plotted, write_figures  # noqa: F401 (re-export)
from hsv_bringup.figures import FIGURES as RUN_FIGURES
from hsv_bringup.metrics import COLUMNS, TIE_REL, Metrics, format_table
from hsv_bringup.results import MissingTopics, label, metrics_of, run_info_of
from hsv_msgs_py.config import flatten_mapping
from hsv_msgs_py.status import EXIT_OK, EXIT_PIPE, ArgumentParser, command_error, console_entry
from hsv_studies import internals as I

# Two spans are "the same" within this (stamps are exact integer ns, seconds are float).
SPAN_TOL_S = 1e-9
FIGURES = (*RUN_FIGURES, 'internals')          # every figure a comparison writes
_NOT_COMPARED = ('name', 'description')       # scenario keys that only label a run


def _warn(message: str) -> None:
    print(f'hsv-compare: warning: {message}', file=sys.stderr, flush=True)


@dataclasses.dataclass(frozen=True)
class Compared:
    """One run of a comparison, cropped to the common span."""

    label: str
    bag: Path
    info: dict[str, Any]
    run: RunData
    metrics: Metrics | None          # None: the bag lacks a topic the metrics need
    differs: dict[str, Any]          # the scenario values that differ between the runs


def crop(run: RunData, t0_s: float, t1_s: float) -> RunData:
    """The samples of ``run`` with t0 <= t <= t1 (all arrays on its sample grid)."""
    keep = (run.t_s >= t0_s - SPAN_TOL_S) & (run.t_s <= t1_s + SPAN_TOL_S)
    if keep.all():
        return run

    def sub(d: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {k: v[keep] for k, v in d.items()}

    return dataclasses.replace(run, t_s=run.t_s[keep], reference=sub(run.reference),
                               measured=sub(run.measured), true_state=sub(run.true_state),
                               estimate=sub(run.estimate), fin_cmd_rad=run.fin_cmd_rad[keep],
                               internals=sub(run.internals))


def scenario_values(run: RunData) -> dict[str, Any]:
    """The run's resolved scenario as flat ``section.key: value`` pairs."""
    try:
        data = yaml.safe_load(run.custom_data.get(SCENARIO_KEY, '') or '') or {}
    except yaml.YAMLError:
        data = {}
    return flatten_mapping(data) if isinstance(data, dict) else {}


def differing_keys(runs: Sequence[RunData]) -> list[str]:
    """Scenario keys whose values differ between the runs (in the scenario's order)."""
    values = [scenario_values(r) for r in runs]
    keys: dict[str, None] = {}
    for v in values:
        keys.update(dict.fromkeys(v))
    return [k for k in keys if k not in _NOT_COMPARED
            and len({repr(v.get(k)) for v in values}) > 1]


def _labels(runs: list[RunData], bags: list[Path]) -> tuple[list[str], list[dict[str, Any]]]:
    """Every run labelled by what differs: scenario/controller/source, and the differing
    scenario keys for runs that share those; identical runs get a number."""
    base = [label(r) for r in runs]
    keys = differing_keys(runs)
    values = [scenario_values(r) for r in runs]
    differs = [{k: v.get(k) for k in keys} for v in values]
    labels = []
    for i, lab in enumerate(base):
        if base.count(lab) > 1 and differs[i]:
            lab += ' [' + ', '.join(f'{k}={v}' for k, v in differs[i].items()) + ']'
        labels.append(lab)
    twins = [labels.count(lab) > 1 for lab in labels]
    labels = [f'{lab} #{i + 1}' if twin else lab for i, (lab, twin) in
              enumerate(zip(labels, twins))]
    return labels, differs


def load_runs(bag_paths: Sequence[Path | str]) -> tuple[list[Compared], tuple[float, float],
                                                        list[str]]:
    """Load, label and crop the runs to their common span; returns (runs, span, warnings)."""
    if not bag_paths:
        raise BagError('no bag given')
    bags = [resolve_bag(p) for p in bag_paths]
    runs = [load_run(b) for b in bags]
    labels, differs = _labels(runs, bags)
    warnings: list[str] = []
    t0 = max(float(r.t_s[0]) for r in runs)
    t1 = min(float(r.t_s[-1]) for r in runs)
    if t1 < t0:
        raise BagError('the runs do not overlap in time: '
                       + ', '.join(f'{lab} covers {r.t_s[0]:g}-{r.t_s[-1]:g} s'
                                   for lab, r in zip(labels, runs)))
    scenarios = sorted({str(run_info_of(r).get('scenario', '?')) for r in runs})
    if len(scenarios) > 1:
        warnings.append(f'the runs are of different scenarios ({", ".join(scenarios)}): '
                        f'comparing over the span they all cover, {t0:g}-{t1:g} s')
    spans = {(round(float(r.t_s[0]), 9), round(float(r.t_s[-1]), 9)) for r in runs}
    if len(spans) > 1:
        warnings.append('the runs cover different time spans ('
                        + ', '.join(f'{lab}: {r.t_s[0]:g}-{r.t_s[-1]:g} s'
                                    for lab, r in zip(labels, runs))
                        + f'): comparing over {t0:g}-{t1:g} s')
    rates = sorted({r.counts['sample_time_ns'] for r in runs})
    if len(rates) > 1:
        warnings.append('the runs have different sample periods ('
                        + ', '.join(f'{p / 1e6:g} ms' for p in rates)
                        + '): each run\'s metrics are sums on its own grid')
    out = []
    for lab, bag, run, diff in zip(labels, bags, runs, differs):
        c = crop(run, t0, t1)
        try:
            m = metrics_of(c)
        except MissingTopics as exc:     # the figures still show what the bag holds
            m = None
            warnings.append(f'no metrics for {lab}: {exc}')
        out.append(Compared(lab, bag, run_info_of(run), c, m, diff))
    return out, (t0, t1), warnings


# --------------------------------------------------------------------------------------------
# Tables


def _finite_or_none(v: Any) -> Any:
    return v if not isinstance(v, float) or math.isfinite(v) else None


def best_of(runs: list[Compared], tie_rel: float = TIE_REL) -> dict[str, list[str]]:
    """Labels of the best run(s) per metrics column, ties within ``tie_rel`` included (NaN
    never wins)."""
    best: dict[str, list[str]] = {}
    for key, _lab, sense in COLUMNS:
        vals = [(getattr(c.metrics, key), c.label) for c in runs if c.metrics is not None]
        finite = [v for v, _ in vals if math.isfinite(v)]
        if not finite:
            best[key] = []
            continue
        target = min(finite) if sense == 'min' else max(finite)
        best[key] = [lab for v, lab in vals if math.isfinite(v)
                     and abs(v - target) <= tie_rel * abs(target)]
    return best


def runs_table(runs: list[Compared]) -> str:
    rows = ['| run | scenario | controller | law | source | differs | bag |',
            '|---|---|---|---|---|---|---|']
    for c in runs:
        i = c.info
        diff = ', '.join(f'{k}={v}' for k, v in c.differs.items()) or '—'
        rows.append(f"| {c.label} | {i.get('scenario', '?')} | {i.get('controller', '?')} | "
                    f"{i.get('law', '?')} | {i.get('source', '?')} | {diff} | `{c.bag}` |")
    return '\n'.join(rows)


def _with_internals(runs: list[Compared]) -> list[tuple[str, RunData, dict[str, Any]]]:
    return [(c.label, c.run, c.info) for c in runs]


def _markdown(runs: list[Compared], span: tuple[float, float], warnings: list[str],
              table: str, internals: dict[str, list[dict]]) -> str:
    lines = ['# Run comparison', '',
             f'Compared over t = {span[0]:g} .. {span[1]:g} s (simulated time).', '',
             runs_table(runs), '',
             f'Metrics (best value per column marked `*`, and every value within '
             f'{100 * TIE_REL:g} % of it: a tie; definitions in docs/metrics.md):', '', table, '']
    lines += I.markdown(internals, {c.label: str(c.info.get('law', '?')) for c in runs})
    if warnings:
        lines += ['Warnings:', ''] + [f'- {w}' for w in warnings] + ['']
    lines += ['Figures: ' + ', '.join(f'[{n}.png]({n}.png)' for n in FIGURES), '']
    return '\n'.join(lines)


def _json(runs: list[Compared], span: tuple[float, float], warnings: list[str],
          figures: dict[str, Path], internals: dict[str, list[dict]]) -> dict[str, Any]:
    return {
        'span_s': list(span),
        'warnings': warnings,
        'tie_rel': TIE_REL,
        'columns': [{'key': k, 'label': lab, 'best': sense} for k, lab, sense in COLUMNS],
        'runs': [{'label': c.label, 'scenario': c.info.get('scenario'),
                  'controller': c.info.get('controller'), 'law': c.info.get('law'),
                  'source': c.info.get('source'), 'bag': str(c.bag), 'differs': c.differs,
                  'run_info': c.info,
                  'metrics': None if c.metrics is None else
                  {k: _finite_or_none(v) for k, v in c.metrics.as_dict().items()}}
                 for c in runs],
        'best': best_of(runs),
        'internals': internals,
        'figures': {k: str(v) for k, v in figures.items()},
    }


# --------------------------------------------------------------------------------------------
# API and CLI


def compare_runs(bag_paths: Sequence[Path | str], out_dir: Path | str,
                 warn: Callable[[str], None] | None = _warn) -> dict[str, Any]:
    """Compare the runs and write metrics.md, metrics.json and the figures into ``out_dir``.

    Returns the content of metrics.json plus ``table`` (the Markdown metrics table),
    ``out_dir`` and ``adaptation_runs`` (labels of the runs shown in adaptation.png). Raises
    :class:`BagError` (one line) for a path that is not a readable run bag; warnings (different
    scenarios or spans) go to ``warn`` (stderr by default) and into the result.
    """
    runs, span, warnings = load_runs(bag_paths)
    for w in warnings:
        if warn is not None:
            warn(w)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scored = [(c.label, c.metrics) for c in runs if c.metrics is not None]
    table = (format_table(scored, tie_rel=TIE_REL) if scored else
             'No run holds the topics the metrics need (see the warnings).')
    plotted = [Plotted(c.label, c.run, float(c.info.get('fin_limit_deg', 30.0))) for c in runs]
    figures, adaptive = write_figures(plotted, out)
    figures['internals'] = I.plot_internals(_with_internals(runs), out)
    internals = I.summarise(_with_internals(runs))
    result = _json(runs, span, warnings, figures, internals)
    (out / 'metrics.json').write_text(
        json.dumps(result, indent=2, allow_nan=False, ensure_ascii=False) + '\n')
    (out / 'metrics.md').write_text(_markdown(runs, span, warnings, table, internals))
    return result | {'table': table, 'out_dir': str(out), 'adaptation_runs': adaptive}


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(
        prog='hsv-compare', description=__doc__.split('\n\n')[0],
        epilog='Exit codes: 0 ok, 2 a path is not a readable run bag (one line on stderr).')
    ap.add_argument('bags', nargs='+', metavar='BAG',
                    help='bag directory, or run directory holding bag/')
    ap.add_argument('--out', default=None, metavar='DIR',
                    help='output directory (default ./compare-<timestamp>)')
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    out = Path(args.out) if args.out else Path(
        f'compare-{datetime.datetime.now().strftime("%Y%m%d-%H%M%S")}')
    try:
        result = compare_runs(args.bags, out)
    except (BagError, MissingTopics, ValueError, OSError) as exc:
        return command_error('hsv-compare', exc)
    code = EXIT_OK
    try:
        print(result['table'], flush=True)
    except BrokenPipeError:              # `compare.sh ... | head`: still say what was written,
        code = EXIT_PIPE                 # then end quietly as every command (console_entry)
    print(f'hsv-compare: wrote metrics.md, metrics.json and '
          f'{", ".join(n + ".png" for n in FIGURES)} to {out}', file=sys.stderr)
    return code


cli = console_entry(main)     # the console script; a closed pipe ends it quietly (status)

if __name__ == '__main__':
    cli()
