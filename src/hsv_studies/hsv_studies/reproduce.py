"""Reproduce the paper's comparison and write ``docs/results.md`` with its figures.

``scripts/reproduce.sh [--controller LAWS] [--out-dir docs] [--runs-dir runs/reproduce]
[--duration S] [--campaign-runs N] [--generations G]``

``--controller``: the laws compared, comma-separated law specs (a shipped name, an installed
package's, ``module.path:NAME``); default every shipped law (backstepping, adrc, sliding_mode).

1. Through the node graph (``hsv-run``), every law on the paper's two comparison sets
   (``nominal``; ``disturbed`` = scaled disturbance + mass ×1.2, inertia ×0.8 + abrupt
   reference changes) and on the second set with the paper-literal 2e3 N m amplitude.
2. With the offline runner (the same code; a test shows its bags equal the node graph's), the
   ±20 % mass/inertia corners with the scaled disturbance (every law), the ADRC baseline with
   the gains re-tuned for this vehicle (the GA table, and the constant gains ``hsv-tune`` found
   on the nonlinear loop) and the backstepping law's proof-consistent variant (when those laws
   are compared).
3. The headline robustness result: a paired campaign of ``--campaign-runs`` draws (1000) of the
   ``paper`` dispersion on ``disturbed`` with the worst-case search (:mod:`hsv_studies.campaign`).
4. ``compare`` on each set (tables and figures), then the report
   (:mod:`hsv_studies.reproduce_report`), whose every number and every comparative sentence is
   computed from this run's bags and campaign table.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hsv_bag.runbag import SCENARIO_KEY, load_run
from hsv_bringup.offline import simulate
from hsv_bringup.results import metrics_of
from hsv_bringup.scenario import load_scenario
from hsv_controller.registry import SHIPPED
from hsv_msgs_py.config import ConfigError
from hsv_msgs_py.status import command_error, console_entry
from hsv_studies.chunks import resolve_controllers
from hsv_studies.compare import compare_runs
from hsv_studies.reproduce_report import (
    CAMPAIGN_FIGURES,
    build_report,
    readme_blocks,
    replace_blocks,
)

GRAPH_SETS = {   # name: (scenario, overrides), run through the node graph
    'nominal': ('nominal', []),
    'disturbed': ('disturbed', []),
    'paper_literal': ('disturbed', ['name=paper_literal',
                                    'plant.disturbance_amplitude_nm=2000.0']),
}
CORNERS = [(m, j) for m in (0.8, 1.2) for j in (0.8, 1.2)]
VARIANTS = (('ADRC, gains re-tuned by GA for this vehicle', 'adrc',
             ['controller.adrc.gains=tuned']),
            ('ADRC, constant gains tuned by hsv-tune on the nonlinear loop', 'adrc',
             ['controller.adrc.gains=retuned']),
            ('backstepping, eq. (25) proof variant abs(χ̇1 − f̂)', 'backstepping',
             ['controller.backstepping.law=proof']))


def _say(text: str) -> None:
    print(f'reproduce: {text}', file=sys.stderr, flush=True)


# -- running ----------------------------------------------------------------------------------
def _run_graph(scenario: str, overrides: list[str], controller: str, out: Path,
               duration: float | None) -> Path:
    cmd = [sys.executable, '-m', 'hsv_bringup.run', '--quiet', '--controller', controller,
           '--scenario', scenario, '--out', str(out)]
    for o in overrides + ([] if duration is None else [f'duration_s={duration}']):
        cmd += ['--set', o]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(f'node-graph run failed ({" ".join(cmd)}):\n{proc.stderr}')
    line = [x for x in proc.stderr.splitlines() if 'node graph:' in x]
    _say(f'{out.name}: {line[0].split("node graph: ")[1] if line else "done"}')
    return out / 'bag'


def _run_offline(scenario: str, overrides: list[str], controller: str, out: Path,
                 duration: float | None) -> dict[str, Any]:
    extra = [] if duration is None else [f'duration_s={duration}']
    out.mkdir(parents=True, exist_ok=True)
    run = simulate(load_scenario(scenario, overrides + extra), controller, out / 'bag')
    return run.metrics.as_dict()


def _run_campaign(out: Path, laws: list[str], runs: int, generations: int,
                  duration: float | None) -> dict:
    from hsv_studies import campaign
    args = ['--scenario', 'disturbed', '--controller', ','.join(laws), '--runs',
            str(runs), '--dispersion', 'paper', '--seed', '1', '--out', str(out), '--quiet',
            '--worst-case', '--generations', str(generations)]
    if duration is not None:
        args += ['--set', f'duration_s={duration}']
    if campaign.main(args) != 0:
        raise RuntimeError('the campaign failed')
    summary = json.loads((out / 'summary.json').read_text())
    _say(f'campaign: {summary["timing"]["loops"]} loops in {summary["timing"]["wall_s"]:.1f} s')
    return summary


def _graph_sets(runs_dir: Path, out_dir: Path, laws: list[str], duration: float | None
                ) -> dict[str, Any]:
    bags = {(name, c): _run_graph(scenario, overrides, c, runs_dir / f'{name}-{c}', duration)
            for name, (scenario, overrides) in GRAPH_SETS.items() for c in laws}
    sets = {}
    for name in GRAPH_SETS:
        res = compare_runs([bags[name, c] for c in laws], out_dir / 'figures' / name,
                           warn=None)
        runs = {c: load_run(bags[name, c]) for c in laws}
        sets[name] = {'table': res['table'], 'duration_s': float(runs[laws[0]].t_s[-1]),
                      'metrics': {c: metrics_of(r).as_dict() for c, r in runs.items()},
                      'laws': {r['controller']: r['law'] for r in res['runs']},
                      'adaptation': _adaptation(bags[name, 'backstepping'])
                      if 'backstepping' in laws else None}
    return sets


def _offline_sets(runs_dir: Path, laws: list[str], duration: float | None
                  ) -> tuple[list[dict], list[dict]]:
    corners = [{'mass': m, 'inertia': j, 'controller': c, 'metrics': _run_offline(
        'disturbed', [f'name=corner_m{m}_j{j}', f'plant.mass_scale={m}',
                      f'plant.inertia_scale={j}'], c, runs_dir / f'corner_m{m}_j{j}-{c}',
        duration)} for m, j in CORNERS for c in laws]
    variants = []
    for label, c, overrides in VARIANTS:
        if c not in laws:
            continue
        for scenario in ('nominal', 'disturbed'):
            tag = f'{c}-{overrides[0].split("=")[1]}-{scenario}'
            variants.append({'label': label, 'scenario': scenario, 'metrics': _run_offline(
                scenario, overrides, c, runs_dir / tag, duration)})
    _say(f'offline: {len(corners)} corner runs, {len(variants)} variants')
    return corners, variants


def _adaptation(run_bag: Path) -> dict[str, float]:
    run = load_run(run_bag)
    eta, gamma = run.internals['eta_hat_radps2'], run.internals['gamma_hat']
    cfg = (yaml.safe_load(run.custom_data.get(SCENARIO_KEY, '')) or {}).get(
        'controller', {}).get('backstepping', {})
    gmax = float(cfg.get('gamma_hat_max', math.inf))
    at_max = np.nonzero(gamma >= gmax * (1 - 1e-12))[0]
    e2 = run.internals['e2_radps']
    return {'eta_final': float(eta[-1]), 'gamma_final': float(gamma[-1]),
            'e2_rms_radps': float(np.sqrt(np.mean(e2 ** 2))), 'gamma_max_bound': gmax,
            't_gamma_at_bound_s': float(run.t_s[at_max[0]]) if at_max.size else math.nan,
            'gamma_growth': float(gamma[-1] / gamma[0]), 'eta_growth': float(eta[-1] - eta[0])}


def build_parser() -> argparse.ArgumentParser:
    from hsv_msgs_py.status import ArgumentParser
    ap = ArgumentParser(prog='reproduce', description=__doc__.split('\n\n')[0])
    ap.add_argument('--controller', default=','.join(SHIPPED), metavar='LAWS',
                    help='comma-separated laws compared on the same sets and draws (default '
                         f'{",".join(SHIPPED)}; any law spec, e.g. module.path:NAME)')
    ap.add_argument('--out-dir', default='docs', help='where results.md and figures/ go')
    ap.add_argument('--runs-dir', default='runs/reproduce', help='where the run bags go')
    ap.add_argument('--duration', type=float, default=None, help='shorten every run (tests)')
    ap.add_argument('--campaign-runs', type=int, default=1000, help='paired draws (1000)')
    ap.add_argument('--generations', type=int, default=25,
                    help='generations of the worst-case search (25)')
    ap.add_argument('--readme', default=None, metavar='PATH',
                    help="also refresh the README's result blocks (reproduce.sh: README.md)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    laws = [c.strip() for c in args.controller.split(',') if c.strip()]
    try:
        resolve_controllers(laws)
    except ConfigError as exc:
        return command_error('reproduce', f'--controller {args.controller}: {exc}')
    out_dir, runs_dir = Path(args.out_dir), Path(args.runs_dir)
    if runs_dir.exists():
        shutil.rmtree(runs_dir)
    (out_dir / 'figures' / 'campaign').mkdir(parents=True, exist_ok=True)
    _say('node-graph runs')
    sets = _graph_sets(runs_dir, out_dir, laws, args.duration)
    corners, variants = _offline_sets(runs_dir, laws, args.duration)
    campaign = _run_campaign(runs_dir / 'campaign', laws, args.campaign_runs, args.generations,
                             args.duration)
    for f in CAMPAIGN_FIGURES:
        shutil.copy(runs_dir / 'campaign' / 'figures' / f'{f}.png',
                    out_dir / 'figures' / 'campaign' / f'{f}.png')
    cmd = 'scripts/reproduce.sh' + (f' --duration {args.duration:g}' if args.duration else '') \
        + (f' --campaign-runs {args.campaign_runs}' if args.campaign_runs != 1000 else '') \
        + (f' --controller {",".join(laws)}' if laws != list(SHIPPED) else '')
    described = sets['nominal']['laws']
    (out_dir / 'results.md').write_text(build_report(sets, corners, variants, campaign, cmd,
                                                     described))
    (out_dir / 'results.json').write_text(json.dumps(
        {'laws': described, 'sets': {k: v['metrics'] for k, v in sets.items()},
         'dispersion': corners,
         'variants': variants, 'adaptation': {k: v['adaptation'] for k, v in sets.items()},
         'campaign': {k: campaign[k] for k in ('runs', 'controllers', 'paired', 'worst_case',
                                               'timing') if k in campaign}},
        indent=2, allow_nan=True) + '\n')
    _say(f'wrote {out_dir / "results.md"}')
    if args.readme:
        readme = Path(args.readme)
        data = json.loads((out_dir / 'results.json').read_text())
        readme.write_text(replace_blocks(readme.read_text(), readme_blocks(data)))
        _say(f'refreshed the result blocks of {readme}')
    return 0


cli = console_entry(main)     # the console script; a closed pipe ends it quietly (status)

if __name__ == '__main__':
    cli()
