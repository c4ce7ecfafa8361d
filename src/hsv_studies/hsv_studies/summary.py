"""A campaign's summary (``summary.json`` and ``summary.md``) from its table (ROS-free).

Per controller: P50/P95/P99/max of each metric, the failure rate with its exact
(Clopper-Pearson) 95 % interval, how many runs left the fit box, and the worst run. For each
pair of controllers, per metric: the paired comparison on the same draws (who wins how often,
the mean difference with its 95 % interval, the Wilcoxon p-value). Per controller and drawn
key: the Spearman rank correlation with the peak error (which parameter drives the worst
cases). Definitions: :mod:`hsv_studies.stats`, docs/campaigns.md.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hsv_bringup.metrics import COLUMNS, FAILURE_ERROR_DEG, METRIC_KEYS, TIE_REL
from hsv_studies import stats, table
from hsv_studies.chunks import Plan

LABELS = {k: label for k, label, _ in COLUMNS}


def _per_controller(cols: table.Columns, plan: Plan, c: str) -> dict[str, Any]:
    n = cols.count(c)
    failed = int(np.count_nonzero(cols.column(c, 'failed')))
    outside = n - int(np.count_nonzero(cols.column(c, 'valid')))
    peak = cols.column(c, 'max_err_deg')
    worst = cols.worst(c) if n else None
    lo, hi = stats.clopper_pearson(failed, n)
    return {'runs': n,
            'metrics': {k: stats.quantiles(cols.column(c, k)) for k in METRIC_KEYS},
            'failures': {'count': failed, 'rate': failed / n if n else math.nan,
                         'ci95': [lo, hi]},
            'outside_fit_box': outside,
            'worst_run': {'run': worst['run'], 'max_err_deg': worst['max_err_deg'],
                          'values': {k: worst[k] for k in plan.parsed.keys}} if worst else None,
            'sensitivity': {k: dict(zip(('rho', 'p'), stats.spearman(
                cols.column(c, k).astype(float), peak)))
                for k in plan.parsed.keys if cols.real(c, k)}}


def summarise(plan: Plan, cols: table.Columns, extra: dict[str, Any] | None = None
              ) -> dict[str, Any]:
    """The summary of the table's columns (:class:`hsv_studies.table.Columns`, collected as
    runs.csv is written; ``Columns.of_rows`` for rows read back)."""
    out: dict[str, Any] = {'plan': plan.to_mapping(), 'runs': plan.runs,
                           'failure_error_deg': FAILURE_ERROR_DEG, 'tie_rel': TIE_REL,
                           'controllers': {c: _per_controller(cols, plan, c)
                                           for c in plan.controllers},
                           'paired': {}}
    for a, b in itertools.combinations(plan.controllers, 2):
        pair = {}
        for k in METRIC_KEYS:
            p = stats.paired(cols.column(a, k), cols.column(b, k), TIE_REL)
            pair[k] = {'n': p.n, 'mean_diff': p.mean_diff, 'ci95': list(p.ci),
                       'median_diff': p.median_diff, 'wilcoxon_p': p.wilcoxon_p,
                       f'{a}_wins': p.a_wins, f'{b}_wins': p.b_wins, 'ties': p.ties}
        out['paired'][f'{a} - {b}'] = pair
    out.update(extra or {})
    return out


def _g(v: float, digits: int = 4) -> str:
    return 'n/a' if v is None or (isinstance(v, float) and math.isnan(v)) else f'{v:.{digits}g}'


def _pct(v: float) -> str:
    return 'n/a' if math.isnan(v) else f'{100 * v:.1f} %'


def markdown(s: dict[str, Any], figures: Sequence[str] = ()) -> str:
    plan = s['plan']
    disp = plan['dispersion']
    lines = [f"# Campaign: {plan['scenario'].get('name', '?')} × dispersion "
             f"{disp.get('name', '?')}, {s['runs']} paired draws, seed {plan['seed']}", '',
             f"{disp.get('description', '')}. Controllers: {', '.join(plan['controllers'])}; "
             'every controller flew the same draws. A run *fails* when the loop broke down or '
             f"max |e| > {s['failure_error_deg']:g} deg; differences below "
             f"{100 * s['tie_rel']:g} % are ties. Definitions: docs/campaigns.md.", '']
    lines += ['## Distribution of each metric', '',
              '| controller | metric | P50 | P95 | P99 | max |', '|---|---|---|---|---|---|']
    for c, d in s['controllers'].items():
        for k in METRIC_KEYS:
            q = d['metrics'][k]
            lines.append(f"| {c} | {LABELS[k]} | {_g(q['p50'])} | {_g(q['p95'])} | "
                         f"{_g(q['p99'])} | {_g(q['max'])} |")
    lines += ['', '## Failures and validity', '',
              '| controller | failed | rate | 95 % interval (Clopper-Pearson) | outside fit box |'
              ' worst run (max abs e) |', '|---|---|---|---|---|---|']
    for c, d in s['controllers'].items():
        f = d['failures']
        w = d['worst_run'] or {}
        lines.append(f"| {c} | {f['count']} of {d['runs']} | {_pct(f['rate'])} | "
                     f"[{_pct(f['ci95'][0])}, {_pct(f['ci95'][1])}] | {d['outside_fit_box']} | "
                     f"#{w.get('run')} ({_g(w.get('max_err_deg'))} deg) |")
    for pair, metrics in s['paired'].items():
        a, b = pair.split(' - ')
        lines += ['', f'## Paired comparison: {a} against {b} (same draws)', '',
                  f'| metric | {a} wins | {b} wins | ties | mean({a} − {b}) | 95 % interval |'
                  ' median diff | Wilcoxon p |', '|---|---|---|---|---|---|---|---|']
        for k, p in metrics.items():
            lines.append(f"| {LABELS[k]} | {_pct(p[a + '_wins'])} | {_pct(p[b + '_wins'])} | "
                         f"{_pct(p['ties'])} | {_g(p['mean_diff'])} | [{_g(p['ci95'][0])}, "
                         f"{_g(p['ci95'][1])}] | {_g(p['median_diff'])} | "
                         f"{_g(p['wilcoxon_p'], 2)} |")
    lines += ['', '## What drives the peak error (Spearman rank correlation)', '',
              '| controller | ' + ' | '.join(disp['parameters']) + ' |',
              '|---|' + '---|' * len(disp['parameters'])]
    for c, d in s['controllers'].items():
        cells = [_g(d['sensitivity'].get(k, {}).get('rho', math.nan), 2)
                 for k in disp['parameters']]
        lines.append(f'| {c} | ' + ' | '.join(cells) + ' |')
    if s.get('worst_case'):
        lines += _worst_case_lines(s['worst_case'])
    if s.get('timing'):
        t = s['timing']
        lines += ['', f"Ran {t['loops']} closed loops in {t['wall_s']:.2f} s "
                  f"({t['runs_per_s']:.0f} loops/s, {t['executor']})."]
    lines += [''] + [f'![{name}](figures/{name}.png)' for name in figures]
    return '\n'.join(lines) + '\n'


def _worst_case_lines(wc: dict[str, Any]) -> list[str]:
    lines = ['', '## Worst case found by differential evolution', '',
             '| controller | peak error found [deg] | campaign worst draw [deg] | runs | '
             'values found |', '|---|---|---|---|---|']
    for c, w in wc.items():
        vals = ', '.join(f'{k} = {v:.6g}' if isinstance(v, float) else f'{k} = {v}'
                         for k, v in w['values'].items())
        lines.append(f"| {c} | {_g(w['peak_err_deg'])} | {_g(w['campaign_peak_err_deg'])} "
                     f"(#{w['campaign_run']}) | {w['evaluations']} | {vals} |")
    return lines
