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
    return max(mine, key=peak_of)


def peak_of(row: dict[str, Any]) -> float:
    """The row's peak error max |e| as the worst row is chosen by it (non-finite: inf)."""
    return row['max_err_deg'] if math.isfinite(row['max_err_deg']) else math.inf


def _number(v: Any) -> bool:
    return isinstance(v, (int, float))


def _real(v: Any) -> bool:
    return _number(v) and not isinstance(v, bool)


class Columns:
    """The table's columns as arrays, per controller in run order, collected row by row as the
    table is written (:meth:`add`): what the summary, the figures and the worst-case search read,
    without a dict per row (2 x 10^5 rows of dicts would be several hundred MB; these arrays are
    about 8 B a value). Per controller: ``run``, ``failed``, ``valid``, every metric and every
    drawn key (float64 when each value is a number, else the values as objects), and the row of
    :func:`worst_row` (kept whole: its draw seeds the figures and the worst-case search)."""

    BLOCK_ROWS = 1024       # rows of a controller held as dicts before they become arrays

    def __init__(self, controllers: Sequence[str], keys: Sequence[str]) -> None:
        self.controllers, self.keys = tuple(controllers), tuple(keys)
        self._pending: dict[str, list[dict[str, Any]]] = {c: [] for c in self.controllers}
        self._blocks: dict[str, dict[str, list[np.ndarray]]] = {
            c: {col: [] for col in self._stored()} for c in self.controllers}
        self._real = {c: dict.fromkeys(self.keys, True) for c in self.controllers}
        self._numbers = {c: dict.fromkeys(self.keys, True) for c in self.controllers}
        self._worst: dict[str, dict[str, Any]] = {}
        self._done: dict[tuple[str, str], np.ndarray] = {}

    @classmethod
    def of_rows(cls, controllers: Sequence[str], keys: Sequence[str],
                rows: Iterable[dict[str, Any]]) -> Columns:
        cols = cls(controllers, keys)
        for r in rows:
            cols.add(r)
        return cols

    def _stored(self) -> tuple[str, ...]:
        return ('run', 'failed', 'valid', *METRIC_KEYS, *self.keys)

    def add(self, row: dict[str, Any]) -> None:
        """One more row (rows come in the table's order; KeyError for another controller)."""
        c = row['controller']
        pending = self._pending[c]
        pending.append(row)
        worst = self._worst.get(c)
        if worst is None or peak_of(row) > peak_of(worst):     # the first of equals stays
            self._worst[c] = row
        if len(pending) >= self.BLOCK_ROWS:
            self._flush(c)

    def _flush(self, c: str) -> None:
        rows, blocks = self._pending[c], self._blocks[c]
        if not rows:
            return
        self._done = {}
        blocks['run'].append(np.array([r['run'] for r in rows], dtype=np.int64))
        for col in ('failed', 'valid'):
            blocks[col].append(np.array([bool(r[col]) for r in rows]))
        for col in METRIC_KEYS:
            blocks[col].append(np.array([r[col] for r in rows], dtype=float))
        for k in self.keys:
            values = [r[k] for r in rows]
            self._real[c][k] = self._real[c][k] and all(_real(v) for v in values)
            numbers = all(_number(v) for v in values)
            self._numbers[c][k] = self._numbers[c][k] and numbers
            blocks[k].append(np.array(values, dtype=float if numbers else object))
        self._pending[c] = []

    def column(self, controller: str, col: str) -> np.ndarray:
        """``col`` of ``controller``'s rows in run order (a drawn key that is not a number in
        every row: an object array)."""
        self._flush(controller)
        if (controller, col) not in self._done:
            parts = self._blocks[controller][col]
            if col in self.keys and not self._numbers[controller][col]:
                parts = [p.astype(object) for p in parts]
            self._done[controller, col] = np.concatenate(parts) if parts else \
                np.array([], dtype=np.int64 if col == 'run' else float)
        return self._done[controller, col]

    def count(self, controller: str) -> int:
        return len(self.column(controller, 'run'))

    def real(self, controller: str, key: str) -> bool:
        """Every value of drawn key ``key`` in ``controller``'s rows is a real number (not a
        bool): its rank correlation with the peak error is defined."""
        self._flush(controller)
        return self._real[controller][key]

    def numbers(self, key: str, controllers: Sequence[str]) -> bool:
        """Every value of ``key`` in the rows of ``controllers`` is a number (bools count)."""
        for c in controllers:
            self._flush(c)
        return all(self._numbers[c][key] for c in controllers)

    def worst(self, controllers: Sequence[str] | str) -> dict[str, Any]:
        """:func:`worst_row` of the rows of one controller or of several (the first of equals
        in the table's order: run, then controller). ValueError without rows."""
        names = [controllers] if isinstance(controllers, str) else list(controllers)
        found = sorted(((self._worst[c]['run'], names.index(c)), self._worst[c])
                       for c in names if c in self._worst)
        if not found:
            raise ValueError('no rows: no worst row')
        return max((row for _, row in found), key=peak_of)
