"""A law's internals in a comparison (ROS-free): the fields of each run's
``hsv/controller/internals`` with their units, summarised for ``metrics.md``/``metrics.json``
and drawn in ``internals.png``.

Any law declares its internals as (name, unit) pairs (:class:`hsv_controller.law.ControlLaw`);
a run records them as the named vector's names and, in its run info, ``internals: {name:
unit}`` (:func:`hsv_bringup.scenario.run_info`). A bag without that record (written before
units were recorded) takes the units of its law from the registry when the law is known here
and declares the same fields; otherwise the unit is shown as '?'. A run of an external
controller node records no internals: it is listed as such.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hsv_bag.messages import internals_units
from hsv_bag.runbag import RunData

UNKNOWN_UNIT = '?'


def units_of(run: RunData, info: dict[str, Any]) -> dict[str, str]:
    """The unit of each internal of ``run``, in the recorded order."""
    units = internals_units(run.custom_data)
    if not units and run.internals:
        units = _registry_units(str(info.get('controller', '')), tuple(run.internals))
    return {n: units.get(n, UNKNOWN_UNIT) for n in run.internals}


def _registry_units(spec: str, fields: tuple[str, ...]) -> dict[str, str]:
    from hsv_controller.law import LawError
    from hsv_controller.registry import get_law
    try:
        law = get_law(spec)
    except LawError:
        return {}
    return dict(law.internals) if law.fields == fields else {}


def _finite(v: np.ndarray) -> np.ndarray:
    return v[np.isfinite(v)]


def summarise(runs: Sequence[tuple[str, RunData, dict[str, Any]]]) -> dict[str, list[dict]]:
    """Per run label: each internal's name, unit, and min, max and final value over the
    compared span (None when it has no finite value)."""
    out: dict[str, list[dict]] = {}
    for label, run, info in runs:
        units = units_of(run, info)
        rows = []
        for name, values in run.internals.items():
            v = _finite(np.asarray(values, dtype=float))
            rows.append({'name': name, 'unit': units[name],
                         'min': float(v.min()) if v.size else None,
                         'max': float(v.max()) if v.size else None,
                         'final': float(values[-1]) if len(values) and
                         math.isfinite(values[-1]) else None})
        out[label] = rows
    return out


def _g(v: float | None) -> str:
    return '—' if v is None else f'{v:.6g}'


def markdown(summary: dict[str, list[dict]], laws: dict[str, str]) -> list[str]:
    """The lines of ``metrics.md``'s internals section (``laws``: label -> law text)."""
    lines = ['Controller internals (`hsv/controller/internals`, the fields each law declares, '
             'with their units; over the compared span):', '']
    for label, rows in summary.items():
        lines.append(f'- {label} ({laws.get(label, "?")}): '
                     + ('no internals recorded' if not rows else f'{len(rows)} internals'))
    lines.append('')
    if any(summary.values()):
        lines += ['| run | internal | unit | min | max | final |', '|---|---|---|---|---|---|']
        for label, rows in summary.items():
            lines += [f"| {label} | {r['name']} | {r['unit']} | {_g(r['min'])} | "
                      f"{_g(r['max'])} | {_g(r['final'])} |" for r in rows]
        lines.append('')
    return lines


def plot_internals(runs: Sequence[tuple[str, RunData, dict[str, Any]]], out: Path,
                   width_in: float = 9.0) -> Path:
    """``internals.png``: one column per run, one axes per internal (its name and unit on the
    axis), on the run's time axis. A run without internals says so in its column."""
    from hsv_bringup.figures import pyplot, save_figure

    plt = pyplot()
    ncols = max(1, len(runs))
    nrows = max([len(run.internals) for _, run, _ in runs] + [1])
    fig, axes = plt.subplots(nrows, ncols, squeeze=False,
                             figsize=(width_in, 1.0 + 1.5 * nrows))
    for j, (label, run, info) in enumerate(runs):
        units = units_of(run, info)
        axes[0, j].set_title(label, fontsize='small')
        items = list(run.internals.items())
        for i in range(nrows):
            ax = axes[i, j]
            ax.grid(True, alpha=0.3)
            if i < len(items):
                name, values = items[i]
                ax.plot(run.t_s, values, lw=0.9, color=f'C{j % 10}')
                ax.set_ylabel(f'{name}\n[{units[name]}]', fontsize='x-small')
                ax.tick_params(labelsize='x-small')
                ax.ticklabel_format(axis='y', useOffset=False)
            elif i == 0:
                ax.text(0.5, 0.5, 'no internals recorded', ha='center', va='center',
                        transform=ax.transAxes, fontsize='small')
                ax.set_yticks([])
            else:
                ax.set_visible(False)
        axes[min(len(items), nrows) - 1 if items else 0, j].set_xlabel('time t [s]',
                                                                      fontsize='x-small')
    return save_figure(fig, out / 'internals.png', 'Controller internals (name [unit])')
