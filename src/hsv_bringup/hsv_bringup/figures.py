"""Figures of one or more runs on shared time axes (PNG, matplotlib's Agg backend, ROS-free).

Used by ``compare.sh`` (any number of runs) and ``run.sh --plot`` / ``simulate.sh --plot``
(one run). Each figure draws what the runs recorded and says what it cannot show when a topic is
missing (a run recorded with ``--record-exclude``, an external controller without internals):

* ``tracking``: reference φ_r and pitch φ [deg]; ``error``: e = φ_r − φ [deg];
* ``fin``: the applied fin σ(δ)δ and the commanded δ (dashed) [deg], scaled to the data; the
  ±limit lines are drawn when the fin comes within a quarter of the limit;
* ``disturbance``: the ESO's f̂ against the true lumped disturbance f, and f̂ − f [rad/s²];
* ``adaptation``: the change of the adaptive estimates η̂ [rad/s²] and γ̂ [-] from their initial
  values (relative scale: they move by parts per million on this vehicle);
* ``flight``: h [km], V [m/s], Mach, α [deg], q̄ [kPa].
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hsv_bag.runbag import RunData
from hsv_bringup.metrics import recorded_lumped_disturbance

DPI = 150
FIGURES = ('tracking', 'error', 'fin', 'disturbance', 'adaptation', 'flight')
ADAPTIVE_FIELDS = ('eta_hat_radps2', 'gamma_hat')
LIMIT_SHOWN_FRACTION = 0.75    # ±limit lines appear once |fin| exceeds this fraction of it


@dataclasses.dataclass(frozen=True)
class Plotted:
    """One run of a figure set: its label, data and fin limit."""

    label: str
    run: RunData
    fin_limit_deg: float = 30.0


def pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def colors_for(n: int) -> list[Any]:
    cycle = pyplot().rcParams['axes.prop_cycle'].by_key().get('color', ['C0'])
    return [cycle[i % len(cycle)] for i in range(n)]


def _series(d: dict[str, np.ndarray], key: str, n: int) -> np.ndarray:
    return d.get(key, np.full(n, np.nan))


def save_figure(fig: Any, path: Path, title: str) -> Path:
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    pyplot().close(fig)
    return path


def _subplots(nrows: int, height: float = 3.2) -> tuple[Any, list[Any]]:
    fig, axes = pyplot().subplots(nrows, 1, sharex=True, figsize=(9.0, 1.0 + height * nrows),
                                   squeeze=False)
    axes = list(axes[:, 0])
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis='y', useOffset=False)   # absolute values on the ticks
    axes[-1].set_xlabel('time t [s]')
    return fig, axes


def _legend(ax: Any) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize='small', loc='best')


def _note(ax: Any, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha='center', va='center', color='0.4',
            wrap=True)


def _missing(runs: Sequence[Plotted], what: dict[str, np.ndarray] | str, topic: str) -> str:
    return f'not recorded: {topic} ({", ".join(r.label for r in runs)})'


def plot_tracking(runs: Sequence[Plotted], colors: list[Any], out: Path) -> Path:
    fig, (ax,) = _subplots(1, 4.0)
    refs = [np.degrees(p.run.reference.get('phi_r_rad', np.full(len(p.run.t_s), np.nan)))
            for p in runs]
    same_ref = all(len(r) == len(refs[0]) and np.array_equal(r, refs[0], equal_nan=True)
                   for r in refs)
    if same_ref:
        ax.plot(runs[0].run.t_s, refs[0], color='k', ls='--', lw=1.2, label='reference φ_r')
    for p, col, ref in zip(runs, colors, refs):
        if not same_ref:
            ax.plot(p.run.t_s, ref, color=col, ls='--', lw=1.0, label=f'reference φ_r ({p.label})')
        pitch = p.run.true_state.get('pitch_rad', p.run.measured.get('pitch_rad'))
        ax.plot(p.run.t_s, np.degrees(pitch), color=col, lw=1.2, label=f'pitch φ: {p.label}')
    ax.set_ylabel('pitch [deg]')
    _legend(ax)
    return save_figure(fig, out, 'Pitch tracking')


def plot_error(runs: Sequence[Plotted], colors: list[Any], out: Path) -> Path:
    fig, (ax,) = _subplots(1, 4.0)
    for p, col in zip(runs, colors):
        n = len(p.run.t_s)
        e = _series(p.run.reference, 'phi_r_rad', n) - _series(p.run.true_state, 'pitch_rad', n)
        ax.plot(p.run.t_s, np.degrees(e), color=col, lw=1.0, label=p.label)
    ax.axhline(0.0, color='k', lw=0.6)
    ax.set_ylabel('tracking error e = φ_r − φ [deg]')
    if not any(p.run.true_state and p.run.reference for p in runs):
        _note(ax, _missing(runs, {}, 'hsv/true_state or hsv/reference'))
    _legend(ax)
    return save_figure(fig, out, 'Tracking error (true pitch)')


def plot_fin(runs: Sequence[Plotted], colors: list[Any], out: Path) -> Path:
    fig, (ax,) = _subplots(1, 4.0)
    peak = 0.0
    for p, col in zip(runs, colors):
        n = len(p.run.t_s)
        applied = np.degrees(p.run.measured.get('fin_applied_rad', np.full(n, np.nan)))
        cmd = np.degrees(p.run.fin_cmd_rad)
        ax.plot(p.run.t_s, applied, color=col, lw=1.1, label=f'applied σ(δ)δ: {p.label}')
        ax.plot(p.run.t_s, cmd, color=col, lw=0.8, ls='--', alpha=0.8,
                label=f'command δ: {p.label}')
        both = np.concatenate([applied, cmd])
        if np.isfinite(both).any():
            peak = max(peak, float(np.nanmax(np.abs(both))))
    for lim in sorted({p.fin_limit_deg for p in runs}):
        if peak >= LIMIT_SHOWN_FRACTION * lim:
            kw = dict(color='r', ls=':', lw=1.2)
            ax.axhline(lim, label=f'±limit {lim:g} deg', **kw)
            ax.axhline(-lim, **kw)
    ax.set_ylabel('fin deflection [deg]')
    ax.margins(y=0.1)
    _legend(ax)
    limits = ', '.join(f'±{p.fin_limit_deg:g}°' for p in runs[:1])
    return save_figure(fig, out, f'Fin: applied (solid) and commanded (dashed); limit {limits}')


def plot_disturbance(runs: Sequence[Plotted], colors: list[Any], out: Path) -> Path:
    fig, (ax, ax_err) = _subplots(2)
    for p, col in zip(runs, colors):
        n = len(p.run.t_s)
        f_hat = _series(p.run.estimate, 'f_hat_radps2', n)
        f = (recorded_lumped_disturbance(p.run.true_state, p.run.estimate)
             if p.run.true_state and p.run.estimate else np.full(n, np.nan))
        ax.plot(p.run.t_s, f_hat, color=col, lw=1.2, label=f'ESO f̂: {p.label}')
        ax.plot(p.run.t_s, f, color=col, lw=1.0, ls='--',
                label=f'true f = ω̇ − b0 δ: {p.label}')
        ax_err.plot(p.run.t_s, f_hat - f, color=col, lw=1.0, label=p.label)
    ax.set_ylabel('lumped disturbance [rad/s²]')
    ax_err.set_ylabel('estimation error f̂ − f [rad/s²]')
    ax_err.axhline(0.0, color='k', lw=0.6)
    if not any(p.run.estimate for p in runs):
        _note(ax, _missing(runs, {}, 'hsv/eso/estimate'))
    _legend(ax)
    _legend(ax_err)
    return save_figure(fig, out, 'ESO estimate f̂ against the true lumped disturbance f')


def plot_adaptation(runs: Sequence[Plotted], colors: list[Any], out: Path
                    ) -> tuple[Path, list[str]]:
    fig, (ax_eta, ax_gamma) = _subplots(2)
    shown = []
    for p, col in zip(runs, colors):
        if not all(k in p.run.internals for k in ADAPTIVE_FIELDS):
            continue
        shown.append(p.label)
        eta, gamma = p.run.internals['eta_hat_radps2'], p.run.internals['gamma_hat']
        ax_eta.plot(p.run.t_s, eta - eta[0], color=col, lw=1.2,
                    label=f'{p.label} (η̂(0) = {eta[0]:g})')
        ax_gamma.plot(p.run.t_s, 1e6 * (gamma / gamma[0] - 1.0), color=col, lw=1.2,
                      label=f'{p.label} (γ̂(0) = {gamma[0]:g})')
    ax_eta.set_ylabel('η̂ − η̂(0) [rad/s²]')
    ax_gamma.set_ylabel('γ̂ / γ̂(0) − 1 [ppm]')
    for ax in (ax_eta, ax_gamma):
        ax.ticklabel_format(axis='y', style='sci', scilimits=(-3, 3), useOffset=False)
    if not shown:
        why = ('no run has adaptive estimates (backstepping internals'
               + (': hsv/controller/internals not recorded' if not any(
                   p.run.internals for p in runs) else '') + ')')
        for ax in (ax_eta, ax_gamma):
            _note(ax, why)
    _legend(ax_eta)
    _legend(ax_gamma)
    return save_figure(fig, out, 'Adaptive estimates of the backstepping law, eq. (26): '
                       'change from '
                           'the initial values'), shown


FLIGHT_PANELS: tuple[tuple[str, str, Callable[[np.ndarray], np.ndarray]], ...] = (
    ('altitude_m', 'altitude h [km]', lambda v: v / 1e3),
    ('speed_mps', 'speed V [m/s]', lambda v: v),
    ('mach', 'Mach [-]', lambda v: v),
    ('alpha_rad', 'angle of attack α [deg]', np.degrees),
    ('dynamic_pressure_pa', 'dynamic pressure q̄ [kPa]', lambda v: v / 1e3),
)


def plot_flight(runs: Sequence[Plotted], colors: list[Any], out: Path) -> Path:
    fig, axes = _subplots(len(FLIGHT_PANELS), 2.0)
    for p, col in zip(runs, colors):
        n = len(p.run.t_s)
        for ax, (key, _ylabel, conv) in zip(axes, FLIGHT_PANELS):
            ax.plot(p.run.t_s, conv(_series(p.run.true_state, key, n)), color=col, lw=1.1,
                    label=p.label)
    for ax, (_key, ylabel, _conv) in zip(axes, FLIGHT_PANELS):
        ax.set_ylabel(ylabel)
    if not any(p.run.true_state for p in runs):
        _note(axes[0], _missing(runs, {}, 'hsv/true_state'))
    _legend(axes[0])
    return save_figure(fig, out, 'Flight condition')


def write_figures(runs: Sequence[Plotted], out_dir: Path) -> tuple[dict[str, Path], list[str]]:
    """Every figure into ``out_dir``; returns the paths and the runs with adaptive estimates."""
    out_dir.mkdir(parents=True, exist_ok=True)
    colors = colors_for(len(runs))
    figs = {'tracking': plot_tracking(runs, colors, out_dir / 'tracking.png'),
            'error': plot_error(runs, colors, out_dir / 'error.png'),
            'fin': plot_fin(runs, colors, out_dir / 'fin.png'),
            'disturbance': plot_disturbance(runs, colors, out_dir / 'disturbance.png')}
    figs['adaptation'], adaptive = plot_adaptation(runs, colors, out_dir / 'adaptation.png')
    figs['flight'] = plot_flight(runs, colors, out_dir / 'flight.png')
    return figs, adaptive


def plot_run_dir(run_dir: Path) -> list[Path]:
    """The figures of one run (its bag) into ``<run_dir>/figures``."""
    from hsv_bag.runbag import load_run
    from hsv_bringup.results import label, run_info_of

    run = load_run(run_dir / 'bag')
    info = run_info_of(run)
    figs, _ = write_figures([Plotted(label(run), run, float(info.get('fin_limit_deg', 30.0)))],
                            run_dir / 'figures')
    return list(figs.values())
