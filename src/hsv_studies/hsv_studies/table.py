"""The campaign's per-run table (``runs.csv``): one row per run and controller (ROS-free).

Long format, sorted by (run, controller in the campaign's order). Floats are written as
Python's shortest round-trip repr, so reading the file back gives the values bit for bit (a
re-run's metrics are compared with a row exactly). Columns:

==================  ==========  =============================================================
column              unit        meaning
==================  ==========  =============================================================
run                 -           run index k (0 .. runs-1)
controller          -           the law's spec as given to --controller
seed                -           the campaign seed s; run k's draw comes from
                                SeedSequence(s, spawn_key=(k,)) (docs/campaigns.md)
<scenario key>      key's unit  one column per dispersed key: the value drawn (e.g.
                                plant.mass_scale [-], plant.disturbance_phase_rad [rad])
status              -           0 ok; the loop's status when it stopped (the plant's bits: NaN
                                state, V <= 0, outside the atmosphere table; the observer's
                                shifted by 8; 65536 = STATUS_LAW_NONFINITE, the law returned
                                NaN or inf); -1 the drawn scenario was not valid
failed              0/1         status != 0, or max |e| > FAILURE_ERROR_DEG (5 deg)
valid               0/1         the true state stayed inside the winged-cone fit box
outside_fit_box     -           which bounds were crossed and when ('' when valid)
t_end_s             s           time of the last complete sample
rms_err_deg ...     see the single-run table (docs/metrics.md): rms_err_deg [deg],
                    max_err_deg [deg], iae_deg_s [deg s], ise_deg2_s [deg² s], itae_deg_s2
                    [deg s²], energy_deg2_s [deg² s], fin_tv_deg [deg], sat_duty [-],
                    fhat_err_rms [rad/s²]
error               -           why a run has a non-zero status, one line: the drawn
                                scenario's error (status -1), or where and why the loop
                                stopped, as the offline runner says it (e.g. 'the loop stopped
                                after t = 0.99 s: law campaign_nan returned a non-finite fin
                                command at t = 1.00 s'); '' otherwise
==================  ==========  =============================================================
"""
from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hsv_bringup.metrics import METRIC_KEYS, Metrics

FIXED_BEFORE = ('run', 'controller', 'seed')
FIXED_AFTER = ('status', 'failed', 'valid', 'outside_fit_box', 't_end_s', *METRIC_KEYS,
               'error')


def columns(keys: Sequence[str]) -> tuple[str, ...]:
    return (*FIXED_BEFORE, *keys, *FIXED_AFTER)


def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return '1' if v else '0'
    if isinstance(v, float):
        return repr(v)
    return str(v)


def row_of(run: int, controller: str, seed: int, draw: dict[str, Any], status: int,
           m: Metrics | None, error: str = '') -> dict[str, Any]:
    row: dict[str, Any] = {'run': run, 'controller': controller, 'seed': seed, **draw,
                           'status': status}
    if m is None:
        row.update({'failed': True, 'valid': False, 'outside_fit_box': '', 't_end_s': math.nan,
                    **dict.fromkeys(METRIC_KEYS, math.nan)})
    else:
        row.update({'failed': m.failed, 'valid': m.valid,
                    'outside_fit_box': '; '.join(m.outside_fit_box),
                    't_end_s': m.duration_s, **{k: getattr(m, k) for k in METRIC_KEYS}})
    row['error'] = error
    return row


def write_rows(path: Path, keys: Sequence[str], rows: Iterable[dict[str, Any]]) -> None:
    """Write (replace atomically) the table."""
    tmp = path.with_name(path.name + '.tmp')
    with tmp.open('w', newline='', encoding='utf-8') as f:
        w = csv.writer(f, lineterminator='\n')
        cols = columns(keys)
        w.writerow(cols)
        for row in rows:
            w.writerow([_cell(row[c]) for c in cols])
    tmp.replace(path)


def _parse(column: str, text: str) -> Any:
    if column in ('run', 'seed', 'status'):
        return int(text)
    if column in ('failed', 'valid'):
        return text == '1'
    if column in ('controller', 'outside_fit_box', 'error'):
        return text
    try:
        return float(text) if ('.' in text or 'e' in text or 'n' in text) else int(text)
    except ValueError:
        return text          # a choice of strings


def read_rows(path: Path) -> list[dict[str, Any]]:
    with path.open(newline='', encoding='utf-8') as f:
        r = csv.reader(f)
        header = next(r)
        return [{c: _parse(c, v) for c, v in zip(header, line)} for line in r]


def metric_array(rows: Sequence[dict[str, Any]], controller: str, key: str) -> np.ndarray:
    """Column ``key`` of one controller's rows, in run order."""
    return np.array([r[key] for r in rows if r['controller'] == controller], dtype=float)


def worst_row(rows: Sequence[dict[str, Any]], controller: str | None = None) -> dict[str, Any]:
    """The row with the largest peak error max |e| (a non-finite one counts as the largest;
    the first of equals), among ``controller``'s rows or all of them."""
    mine = [r for r in rows if controller is None or r['controller'] == controller]
    return max(mine, key=lambda r: r['max_err_deg'] if math.isfinite(r['max_err_deg'])
               else math.inf)
