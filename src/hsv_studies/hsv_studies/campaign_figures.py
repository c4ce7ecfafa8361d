"""Figures of a campaign (PNG, matplotlib's Agg backend, ROS-free).

* ``envelope``: the tracking-error envelope over time per controller: P5/P50/P95 bands and the
  maximum over runs of each window's largest |e| (the batch engine's decimated trace);
* ``ecdf``: empirical CDFs of the peak error max |e| and of the RMS error, per controller;
* ``scatter``: peak error against each drawn parameter, per controller;
* ``worst_run/``: the single-run figures (tracking, error, fin, ...) of the campaign's worst
  draw, re-run with full traces for every controller (the same draw for each).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hsv_bringup.figures import colors_for, pyplot, save_figure

BANDS = (5.0, 50.0, 95.0)


def plot_envelope(env: dict[str, np.ndarray], window_s: float, out: Path) -> Path:
    """``env[controller]``: (runs, windows) largest |e| [deg] per window."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9.0, 4.6))
    for (c, e), color in zip(env.items(), colors_for(len(env))):
        t = (np.arange(e.shape[1]) + 0.5) * window_s
        data = np.where(np.isfinite(e), e, np.nan)
        p5, p50, p95 = (np.nanpercentile(data, p, axis=0) for p in BANDS)
        ax.fill_between(t, p5, p95, color=color, alpha=0.25, lw=0,
                        label=f'{c}: P5-P95')
        ax.plot(t, p50, color=color, lw=1.2, label=f'{c}: P50')
        ax.plot(t, np.nanmax(data, axis=0), color=color, lw=0.8, ls='--', label=f'{c}: max')
    ax.set_yscale('log')
    ax.set_xlabel('time t [s]')
    ax.set_ylabel(f'largest |e| in each {window_s:g} s window [deg]')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize='small', ncol=2)
    runs = next(iter(env.values())).shape[0]
    return save_figure(fig, out, f'tracking-error envelope over {runs} '
                 'runs per controller')


def plot_ecdf(rows: Sequence[dict[str, Any]], controllers: Sequence[str], out: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.2))
    for ax, key, label in zip(axes, ('max_err_deg', 'rms_err_deg'),
                              ('peak error max |e| [deg]', 'RMS error [deg]')):
        for c, color in zip(controllers, colors_for(len(controllers))):
            v = np.sort([r[key] for r in rows if r['controller'] == c and math.isfinite(r[key])])
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where='post', color=color, label=c)
        ax.set_xlabel(label)
        ax.set_ylabel('fraction of runs ≤ x')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize='small')
    return save_figure(fig, out, 'empirical CDFs over the campaign')


def plot_scatter(rows: Sequence[dict[str, Any]], controllers: Sequence[str],
                 keys: Sequence[str], out: Path) -> Path:
    plt = pyplot()
    keys = [k for k in keys if all(isinstance(r[k], (int, float)) for r in rows)] or list(keys)
    ncol = min(3, len(keys))
    nrow = -(-len(keys) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.0 * ncol, 3.3 * nrow), squeeze=False)
    for ax, key in zip(axes.flat, keys):
        for c, color in zip(controllers, colors_for(len(controllers))):
            mine = [r for r in rows if r['controller'] == c]
            ax.scatter([r[key] for r in mine], [r['max_err_deg'] for r in mine], s=4,
                       alpha=0.5, color=color, label=c)
        ax.set_xlabel(key)
        ax.set_ylabel('max |e| [deg]')
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize='small', markerscale=3)
    return save_figure(fig, out, 'peak error against each drawn parameter')
