"""Compare run bags: a metrics table (Markdown, JSON) and overlay figures on shared time axes.

``hsv-compare BAG [BAG ...] [--out DIR]``

``BAG`` is a bag directory or a run directory holding ``bag/``. Writes into ``DIR`` (default
``./compare-<YYYYmmdd-HHMMSS>``):

* ``metrics.md``, ``metrics.json``: per run its label (scenario/controller/source), scenario,
  controller, law variant, source and the metrics of :mod:`hsv_bringup.metrics`, the best value
  per column marked (``*`` in the table, ``best`` in the JSON);
* ``tracking.png`` pitch reference and responses [deg], ``error.png`` tracking error [deg],
  ``fin.png`` applied fin deflection with the ±limit lines [deg], ``disturbance.png`` ESO f̂
  against the true lumped disturbance f and f̂ − f [rad/s²], ``adaptation.png`` the adaptive
  estimates η̂ [rad/s²] and γ̂ [-] of the runs that have them (backstepping), ``flight.png`` the
  flight condition (h [km], V [m/s], Mach, α [deg], q̄ [kPa]).

Runs of different scenarios or time spans are compared over the span they all cover, with a
warning on stderr. The table goes to stdout. A path that is not a readable run bag gives a
one-line error and exit code 2. ROS-free (rosbags, numpy, matplotlib with the Agg backend).
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from hsv_bringup.bag import BagError, RunData, load_run
from hsv_bringup.inspect import one_line, resolve_bag
from hsv_bringup.metrics import COLUMNS, Metrics, format_table
from hsv_bringup.results import label, metrics_of, run_info_of

EXIT_OK = 0
EXIT_ERROR = 2
DPI = 150
FIGURES = ('tracking', 'error', 'fin', 'disturbance', 'adaptation', 'flight')
ADAPTIVE_FIELDS = ('eta_hat_radps2', 'gamma_hat')
# Two spans are "the same" within this (stamps are exact integer ns, seconds are float).
SPAN_TOL_S = 1e-9


def _warn(message: str) -> None:
    print(f'hsv-compare: warning: {message}', file=sys.stderr, flush=True)


@dataclasses.dataclass(frozen=True)
class Compared:
    """One run of a comparison, cropped to the common span."""

    label: str
    bag: Path
    info: dict[str, Any]
    run: RunData
    metrics: Metrics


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


def _unique_labels(runs: list[RunData], bags: list[Path]) -> list[str]:
    labels = [label(r) for r in runs]
    for i, lab in enumerate(labels):
        if labels.count(lab) > 1:
            labels[i] = f'{lab} [{bags[i].parent.name if bags[i].name == "bag" else bags[i].name}]'
    for i, lab in enumerate(labels):       # still equal (same dir names): number them
        if labels.count(lab) > 1:
            labels[i] = f'{lab} #{i + 1}'
    return labels


def load_runs(bag_paths: Sequence[Path | str]) -> tuple[list[Compared], tuple[float, float],
                                                        list[str]]:
    """Load, label and crop the runs to their common span; returns (runs, span, warnings)."""
    if not bag_paths:
        raise BagError('no bag given')
    bags = [resolve_bag(p) for p in bag_paths]
    runs = [load_run(b) for b in bags]
    labels = _unique_labels(runs, bags)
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
    for lab, bag, run in zip(labels, bags, runs):
        c = crop(run, t0, t1)
        out.append(Compared(lab, bag, run_info_of(run), c, metrics_of(c)))
    return out, (t0, t1), warnings


# --------------------------------------------------------------------------------------------
# Tables


def _finite_or_none(v: Any) -> Any:
    return v if not isinstance(v, float) or math.isfinite(v) else None


def best_of(runs: list[Compared]) -> dict[str, list[str]]:
    """Labels of the best run(s) per metrics column (NaN never wins)."""
    best: dict[str, list[str]] = {}
    for key, _lab, sense in COLUMNS:
        vals = [(getattr(c.metrics, key), c.label) for c in runs]
        finite = [v for v, _ in vals if math.isfinite(v)]
        if not finite:
            best[key] = []
            continue
        target = min(finite) if sense == 'min' else max(finite)
        best[key] = [lab for v, lab in vals if v == target]
    return best


def runs_table(runs: list[Compared]) -> str:
    rows = ['| run | scenario | controller | law | source | bag |', '|---|---|---|---|---|---|']
    for c in runs:
        i = c.info
        rows.append(f"| {c.label} | {i.get('scenario', '?')} | {i.get('controller', '?')} | "
                    f"{i.get('law', '?')} | {i.get('source', '?')} | `{c.bag}` |")
    return '\n'.join(rows)


def _markdown(runs: list[Compared], span: tuple[float, float], warnings: list[str],
              table: str) -> str:
    lines = ['# Run comparison', '',
             f'Compared over t = {span[0]:g} .. {span[1]:g} s (simulated time).', '',
             runs_table(runs), '',
             'Metrics (best value per column marked `*`; definitions in hsv_bringup.metrics):',
             '', table, '']
    if warnings:
        lines += ['Warnings:', ''] + [f'- {w}' for w in warnings] + ['']
    lines += ['Figures: ' + ', '.join(f'[{n}.png]({n}.png)' for n in FIGURES), '']
    return '\n'.join(lines)


def _json(runs: list[Compared], span: tuple[float, float], warnings: list[str],
          figures: dict[str, Path]) -> dict[str, Any]:
    return {
        'span_s': list(span),
        'warnings': warnings,
        'columns': [{'key': k, 'label': lab, 'best': sense} for k, lab, sense in COLUMNS],
        'runs': [{'label': c.label, 'scenario': c.info.get('scenario'),
                  'controller': c.info.get('controller'), 'law': c.info.get('law'),
                  'source': c.info.get('source'), 'bag': str(c.bag), 'run_info': c.info,
                  'metrics': {k: _finite_or_none(v) for k, v in c.metrics.as_dict().items()}}
                 for c in runs],
        'best': best_of(runs),
        'figures': {k: str(v) for k, v in figures.items()},
    }


# --------------------------------------------------------------------------------------------
# Figures


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _colors(n: int) -> list[Any]:
    plt = _pyplot()
    cycle = plt.rcParams['axes.prop_cycle'].by_key().get('color', ['C0'])
    return [cycle[i % len(cycle)] for i in range(n)]


def _series(d: dict[str, np.ndarray], key: str, n: int) -> np.ndarray:
    return d.get(key, np.full(n, np.nan))


def _save(fig: Any, path: Path, title: str) -> Path:
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    _pyplot().close(fig)
    return path


def _subplots(nrows: int, height: float = 3.2) -> tuple[Any, list[Any]]:
    plt = _pyplot()
    fig, axes = plt.subplots(nrows, 1, sharex=True, figsize=(9.0, 1.0 + height * nrows),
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


def plot_tracking(runs: list[Compared], colors: list[Any], out: Path) -> Path:
    fig, (ax,) = _subplots(1, 4.0)
    refs = [np.degrees(c.run.reference.get('phi_r_rad', np.full(len(c.run.t_s), np.nan)))
            for c in runs]
    same_ref = all(len(r) == len(refs[0]) and np.array_equal(r, refs[0], equal_nan=True)
                   for r in refs)
    if same_ref:
        ax.plot(runs[0].run.t_s, refs[0], color='k', ls='--', lw=1.2, label='reference φ_r')
    for c, col, ref in zip(runs, colors, refs):
        if not same_ref:
            ax.plot(c.run.t_s, ref, color=col, ls='--', lw=1.0, label=f'reference φ_r ({c.label})')
        ax.plot(c.run.t_s, np.degrees(_series(c.run.true_state, 'pitch_rad', len(c.run.t_s))),
                color=col, lw=1.2, label=f'pitch φ: {c.label}')
    ax.set_ylabel('pitch [deg]')
    _legend(ax)
    return _save(fig, out, 'Pitch tracking')


def plot_error(runs: list[Compared], colors: list[Any], out: Path) -> Path:
    fig, (ax,) = _subplots(1, 4.0)
    for c, col in zip(runs, colors):
        n = len(c.run.t_s)
        e = _series(c.run.reference, 'phi_r_rad', n) - _series(c.run.true_state, 'pitch_rad', n)
        ax.plot(c.run.t_s, np.degrees(e), color=col, lw=1.0, label=c.label)
    ax.axhline(0.0, color='k', lw=0.6)
    ax.set_ylabel('tracking error e = φ_r − φ [deg]')
    _legend(ax)
    return _save(fig, out, 'Tracking error')


def plot_fin(runs: list[Compared], colors: list[Any], out: Path) -> Path:
    fig, (ax,) = _subplots(1, 4.0)
    for c, col in zip(runs, colors):
        n = len(c.run.t_s)
        ax.plot(c.run.t_s, np.degrees(_series(c.run.true_state, 'fin_applied_rad', n)),
                color=col, lw=1.0, label=f'applied fin δ: {c.label}')
    limits = sorted({float(c.info.get('fin_limit_deg', 30.0)) for c in runs})
    for lim in limits:
        kw = dict(color='r', ls=':', lw=1.2)
        ax.axhline(lim, label=f'±limit {lim:g} deg', **kw)
        ax.axhline(-lim, **kw)
    ax.set_ylabel('fin deflection δ [deg]')
    _legend(ax)
    return _save(fig, out, 'Fin deflection (applied, saturated)')


def plot_disturbance(runs: list[Compared], colors: list[Any], out: Path) -> Path:
    fig, (ax, ax_err) = _subplots(2)
    for c, col in zip(runs, colors):
        n = len(c.run.t_s)
        f_hat = _series(c.run.estimate, 'f_hat_radps2', n)
        f = _series(c.run.true_state, 'lumped_disturbance_radps2', n)
        ax.plot(c.run.t_s, f_hat, color=col, lw=1.2, label=f'ESO f̂: {c.label}')
        ax.plot(c.run.t_s, f, color=col, lw=1.0, ls='--', label=f'true f: {c.label}')
        ax_err.plot(c.run.t_s, f_hat - f, color=col, lw=1.0, label=c.label)
    ax.set_ylabel('lumped disturbance [rad/s²]')
    ax_err.set_ylabel('estimation error f̂ − f [rad/s²]')
    ax_err.axhline(0.0, color='k', lw=0.6)
    _legend(ax)
    _legend(ax_err)
    return _save(fig, out, 'ESO estimate f̂ against the true lumped disturbance f')


def plot_adaptation(runs: list[Compared], colors: list[Any], out: Path) -> tuple[Path, list[str]]:
    fig, (ax_eta, ax_gamma) = _subplots(2)
    shown = []
    for c, col in zip(runs, colors):
        if not all(k in c.run.internals for k in ADAPTIVE_FIELDS):
            continue
        shown.append(c.label)
        ax_eta.plot(c.run.t_s, c.run.internals['eta_hat_radps2'], color=col, lw=1.2,
                    label=c.label)
        ax_gamma.plot(c.run.t_s, c.run.internals['gamma_hat'], color=col, lw=1.2,
                      label=c.label)
    ax_eta.set_ylabel('η̂ [rad/s²]')
    ax_gamma.set_ylabel('γ̂ [-]')
    if not shown:
        for ax in (ax_eta, ax_gamma):
            ax.text(0.5, 0.5, 'no run has adaptive estimates (backstepping internals)',
                    transform=ax.transAxes, ha='center', va='center', color='0.4')
    _legend(ax_eta)
    _legend(ax_gamma)
    return _save(fig, out, 'Adaptive estimates of the backstepping law, eq. (26)'), shown


FLIGHT_PANELS: tuple[tuple[str, str, Callable[[np.ndarray], np.ndarray]], ...] = (
    ('altitude_m', 'altitude h [km]', lambda v: v / 1e3),
    ('speed_mps', 'speed V [m/s]', lambda v: v),
    ('mach', 'Mach [-]', lambda v: v),
    ('alpha_rad', 'angle of attack α [deg]', np.degrees),
    ('dynamic_pressure_pa', 'dynamic pressure q̄ [kPa]', lambda v: v / 1e3),
)


def plot_flight(runs: list[Compared], colors: list[Any], out: Path) -> Path:
    fig, axes = _subplots(len(FLIGHT_PANELS), 2.0)
    for c, col in zip(runs, colors):
        n = len(c.run.t_s)
        for ax, (key, _ylabel, conv) in zip(axes, FLIGHT_PANELS):
            ax.plot(c.run.t_s, conv(_series(c.run.true_state, key, n)), color=col, lw=1.1,
                    label=c.label)
    for ax, (_key, ylabel, _conv) in zip(axes, FLIGHT_PANELS):
        ax.set_ylabel(ylabel)
    _legend(axes[0])
    return _save(fig, out, 'Flight condition')


def write_figures(runs: list[Compared], out_dir: Path) -> tuple[dict[str, Path], list[str]]:
    colors = _colors(len(runs))
    figs = {'tracking': plot_tracking(runs, colors, out_dir / 'tracking.png'),
            'error': plot_error(runs, colors, out_dir / 'error.png'),
            'fin': plot_fin(runs, colors, out_dir / 'fin.png'),
            'disturbance': plot_disturbance(runs, colors, out_dir / 'disturbance.png')}
    figs['adaptation'], adaptive = plot_adaptation(runs, colors, out_dir / 'adaptation.png')
    figs['flight'] = plot_flight(runs, colors, out_dir / 'flight.png')
    return figs, adaptive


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
    table = format_table([(c.label, c.metrics) for c in runs])
    figures, adaptive = write_figures(runs, out)
    result = _json(runs, span, warnings, figures)
    (out / 'metrics.json').write_text(
        json.dumps(result, indent=2, allow_nan=False, ensure_ascii=False) + '\n')
    (out / 'metrics.md').write_text(_markdown(runs, span, warnings, table))
    return result | {'table': table, 'out_dir': str(out), 'adaptation_runs': adaptive}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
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
    except (BagError, ValueError, OSError) as exc:   # ValueError: malformed loop data
        print(f'hsv-compare: error: {one_line(exc)}', file=sys.stderr)
        return EXIT_ERROR
    try:
        print(result['table'], flush=True)
    except BrokenPipeError:              # `compare.sh ... | head`
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    print(f'hsv-compare: wrote metrics.md, metrics.json and '
          f'{", ".join(n + ".png" for n in FIGURES)} to {out}', file=sys.stderr)
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
