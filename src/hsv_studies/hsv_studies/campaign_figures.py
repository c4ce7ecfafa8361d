"""Figures of a campaign (PNG, matplotlib's Agg backend, ROS-free).

* ``envelope``: the tracking-error envelope over time per controller: P5/P50/P95 bands and the
  maximum over runs of each window's largest |e| (the batch engine's decimated trace);
* ``ecdf``: empirical CDFs of the peak error max |e| and of the RMS error, per controller;
* ``scatter``: peak error against each drawn parameter, per controller;
* ``worst_run/``: the single-run figures (tracking, error, fin, ...) of the campaign's worst
  draw, re-run with full traces for every controller (the same draw for each).
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hsv_bringup.figures import colors_for, pyplot, save_figure
from hsv_studies.table import Columns

BANDS = (5.0, 50.0, 95.0)
ENVELOPE_BLOCK = 16          # windows a pass of envelope_bands


def envelope_bands(e: np.ndarray) -> np.ndarray:
    """Per window of ``e`` (runs, windows): the BANDS percentiles over the runs with a finite
    value, then their maximum; (len(BANDS) + 1, windows). Computed ENVELOPE_BLOCK windows at a
    time: each window's figures are its own column's, and the copies made on the way are
    ENVELOPE_BLOCK columns, not the whole array (10^5 runs x 301 windows is 120 MB a law)."""
    out = np.empty((len(BANDS) + 1, e.shape[1]))
    for w0 in range(0, e.shape[1], ENVELOPE_BLOCK):
        part = e[:, w0:w0 + ENVELOPE_BLOCK]
        data = np.where(np.isfinite(part), part, np.nan)
        for i, p in enumerate(BANDS):
            out[i, w0:w0 + ENVELOPE_BLOCK] = np.nanpercentile(data, p, axis=0)
        out[-1, w0:w0 + ENVELOPE_BLOCK] = np.nanmax(data, axis=0)
    return out


def plot_envelope(env: dict[str, np.ndarray], window_s: float, out: Path) -> Path:
    """``env[controller]``: (runs, windows) largest |e| [deg] per window."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9.0, 4.6))
    for (c, e), color in zip(env.items(), colors_for(len(env))):
        t = (np.arange(e.shape[1]) + 0.5) * window_s
        p5, p50, p95, top = envelope_bands(e)
        ax.fill_between(t, p5, p95, color=color, alpha=0.25, lw=0,
                        label=f'{c}: P5-P95')
        ax.plot(t, p50, color=color, lw=1.2, label=f'{c}: P50')
        ax.plot(t, top, color=color, lw=0.8, ls='--', label=f'{c}: max')
    ax.set_yscale('log')
    ax.set_xlabel('time t [s]')
    ax.set_ylabel(f'largest |e| in each {window_s:g} s window [deg]')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize='small', ncol=2)
    runs = next(iter(env.values())).shape[0]
    return save_figure(fig, out, f'tracking-error envelope over {runs} '
                 'runs per controller')


def plot_ecdf(cols: Columns, controllers: Sequence[str], out: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.2))
    for ax, key, label in zip(axes, ('max_err_deg', 'rms_err_deg'),
                              ('peak error max |e| [deg]', 'RMS error [deg]')):
        for c, color in zip(controllers, colors_for(len(controllers))):
            v = cols.column(c, key)
            v = np.sort(v[np.isfinite(v)])
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where='post', color=color, label=c)
        ax.set_xlabel(label)
        ax.set_ylabel('fraction of runs ≤ x')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize='small')
    return save_figure(fig, out, 'empirical CDFs over the campaign')


def plot_scatter(cols: Columns, controllers: Sequence[str], keys: Sequence[str],
                 out: Path) -> Path:
    plt = pyplot()
    keys = [k for k in keys if cols.numbers(k, controllers)] or list(keys)
    ncol = min(3, len(keys))
    nrow = -(-len(keys) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.0 * ncol, 3.3 * nrow), squeeze=False)
    for ax, key in zip(axes.flat, keys):
        for c, color in zip(controllers, colors_for(len(controllers))):
            x = cols.column(c, key)
            ax.scatter(x.tolist() if x.dtype == object else x, cols.column(c, 'max_err_deg'),
                       s=4, alpha=0.5, color=color, label=c)
        ax.set_xlabel(key)
        ax.set_ylabel('max |e| [deg]')
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize='small', markerscale=3)
    return save_figure(fig, out, 'peak error against each drawn parameter')
