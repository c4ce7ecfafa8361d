"""Dispersion campaigns: many paired Monte Carlo runs on the compiled loop (``hsv-campaign``).

``scripts/campaign.sh --scenario disturbed --controller backstepping,adrc --runs 1000
--dispersion paper --seed 1 --out campaigns/x [--worst-case] [--scheduler tcp://HOST:PORT]``

Each run draws the dispersed keys from its own seed (:mod:`hsv_studies.dispersion`), and every
controller flies the same draws. Runs go in chunks to an executor: in this process over all
cores (numba.prange, the default) or to a Dask distributed cluster (``--scheduler``); a chunk's
results depend only on its runs, so the table is the same bit for bit whatever the executor,
the chunk size or the number of cores. Completed chunks are kept in ``chunks/`` as they arrive:
Ctrl-C keeps them and ``--resume`` runs only what is missing. At the end: ``runs.csv``
(:mod:`hsv_studies.table`), ``summary.md``/``summary.json`` (:mod:`hsv_studies.summary`),
``figures/`` and optionally the worst-case search (:mod:`hsv_studies.worst_case`), re-run in
full. ``--rerun K`` turns run K into an ordinary run directory with a full bag (offline, or
``--graph`` through the node graph) whose metrics equal the table's rows exactly.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hsv_msgs_py.config import ConfigError
from hsv_studies import table
from hsv_studies.chunks import Plan, run_chunk

PLAN_FILE = 'campaign.yaml'
CHUNK_DIR = 'chunks'
DEFAULT_CHUNK_RUNS = 100
ENVELOPE_PERIOD_S = 0.5
LAWS = ('backstepping', 'adrc')


class CampaignError(ValueError):
    """A campaign cannot start or continue (one line)."""


# -- the plan ---------------------------------------------------------------------------------
def make_plan(scenario: str, overrides: list[str], controllers: list[str], runs: int,
              dispersion: str, seed: int, envelope_period_s: float = ENVELOPE_PERIOD_S) -> Plan:
    """A validated plan: every key, distribution and bound, and run 0 of each controller, are
    checked before any run starts (raises ConfigError, one line)."""
    from hsv_bringup.scenario import Scenario, scenario_mapping
    from hsv_studies.chunks import loop_params
    from hsv_studies.dispersion import load_dispersion

    bad = [c for c in controllers if c not in LAWS]
    if bad or not controllers:
        raise ConfigError(f'--controller {",".join(controllers)!r} is not allowed: allowed a '
                          'comma-separated list of ' + ', '.join(LAWS))
    if runs < 1:
        raise ConfigError(f'--runs {runs} is not allowed: allowed a whole number >= 1')
    if not 0 <= seed < 2 ** 63:
        raise ConfigError(f'--seed {seed} is not allowed: allowed 0 .. 2^63 - 1')
    data, where = scenario_mapping(scenario, overrides)
    disp = load_dispersion(dispersion, Scenario)
    plan = Plan(data, where, disp.to_mapping(), tuple(controllers), runs, seed,
                envelope_period_s)
    _ = plan.base                                    # the base scenario is valid
    for c in controllers:
        loop_params(plan, plan.parsed.draw(seed, 0), c)   # and a drawn one for each law
    return plan


def save_plan(plan: Plan, out: Path) -> None:
    (out / PLAN_FILE).write_text(yaml.safe_dump(plan.to_mapping(), sort_keys=False))


def load_plan(out: Path) -> Plan:
    path = out / PLAN_FILE
    if not path.is_file():
        raise CampaignError(f'{out} holds no campaign ({PLAN_FILE} missing)')
    return Plan.from_mapping(yaml.safe_load(path.read_text()))


# -- chunks on disk ---------------------------------------------------------------------------
def _chunk_path(out: Path, runs: np.ndarray) -> Path:
    return out / CHUNK_DIR / f'runs-{int(runs[0]):07d}-{int(runs[-1]):07d}.npz'


def save_chunk(out: Path, res: dict[str, Any]) -> None:
    path = _chunk_path(out, res['runs'])
    tmp = path.with_suffix('.tmp.npz')
    errors = {f'{c},{i}': m for (c, i), m in res['errors'].items()}
    np.savez(tmp, runs=res['runs'], acc=res['acc'], status=res['status'], done=res['done'],
             env=res['env'], meta=np.array(json.dumps({'draws': res['draws'], 'errors': errors})))
    tmp.replace(path)


def load_chunks(out: Path) -> list[dict[str, Any]]:
    chunks = []
    for path in sorted((out / CHUNK_DIR).glob('runs-*-*.npz')):
        if path.name.endswith('.tmp.npz'):
            continue
        with np.load(path) as z:
            meta = json.loads(str(z['meta']))
            chunks.append({'runs': z['runs'], 'acc': z['acc'], 'status': z['status'],
                           'done': z['done'], 'env': z['env'], 'draws': meta['draws'],
                           'errors': {tuple(int(x) for x in k.split(',')): v
                                      for k, v in meta['errors'].items()}})
    return chunks


def done_runs(out: Path) -> set[int]:
    return {int(k) for c in load_chunks(out) for k in c['runs']} if (out / CHUNK_DIR).is_dir() \
        else set()


def split(runs: list[int], size: int) -> list[list[int]]:
    return [runs[i:i + size] for i in range(0, len(runs), size)]


# -- executors --------------------------------------------------------------------------------
class Progress:
    """One status line on stderr: runs done, runs/s, ETA (redrawn in a terminal)."""

    def __init__(self, total: int, already: int, loops_per_run: int, quiet: bool) -> None:
        self.total, self.done, self.start_done = total, already, already
        self.loops_per_run, self.quiet = loops_per_run, quiet
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self.last_print = 0.0

    def update(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if self.quiet or (not self.tty and now - self.last_print < 2.0
                          and self.done < self.total):
            return
        self.last_print = now
        rate = (self.done - self.start_done) / max(now - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float('inf')
        bar = '#' * int(30 * self.done / self.total)
        start = '\r' if self.tty else ''
        print(f'{start}campaign: [{bar:<30}] {self.done}/{self.total} runs '
              f'{rate:7.1f} runs/s ({rate * self.loops_per_run:.0f} loops/s)  ETA {eta:5.1f} s',
              end='' if self.tty else '\n', file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.tty and not self.quiet:
            print(file=sys.stderr)


def run_embedded(plan: Plan, chunks: Iterable[list[int]], on_result: Callable[[dict], None],
                 threads: int | None = None) -> None:
    key = plan.key()
    for runs in chunks:
        on_result(run_chunk(key, runs, threads))


def run_dask(plan: Plan, chunks: list[list[int]], on_result: Callable[[dict], None],
             scheduler: str, threads: int | None = 1) -> None:
    """Every chunk as a task on an existing Dask cluster; results saved as they complete. A
    worker lost mid-task is rescheduled by Dask (the task is pure: same result anywhere)."""
    from distributed import Client, as_completed

    key = plan.key()
    with Client(scheduler, timeout='10s') as client:
        futures = [client.submit(run_chunk, key, runs, threads, pure=False) for runs in chunks]
        try:
            for fut in as_completed(futures):
                on_result(fut.result())
        finally:
            client.cancel(futures)


# -- a campaign, start to end -----------------------------------------------------------------
def prepare_out(out: Path, plan: Plan, resume: bool) -> set[int]:
    """Create ``out`` (new or empty) or, with resume, check it holds the same plan; returns
    the runs already done."""
    if resume:
        stored = load_plan(out)
        if stored.key() != plan.key():
            diff = [k for k, v in plan.to_mapping().items() if stored.to_mapping().get(k) != v]
            raise CampaignError(f'--resume: {out} holds a different campaign ({", ".join(diff)} '
                                'differ); give the same options, or a new --out')
        return done_runs(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise CampaignError(f'--out {out} exists and is not empty: give a new directory, or '
                            '--resume to continue the campaign there')
    try:
        (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CampaignError(f'cannot create --out {out}: {exc.strerror}') from None
    save_plan(plan, out)
    return set()


def execute(plan: Plan, out: Path, done: set[int], args: argparse.Namespace) -> float:
    """Run what is missing; returns the wall time. KeyboardInterrupt propagates (the chunks
    finished so far are on disk)."""
    todo = [k for k in range(plan.runs) if k not in done]
    chunks = split(todo, args.chunk_runs)
    progress = Progress(plan.runs, len(done), len(plan.controllers), args.quiet)
    t0 = time.perf_counter()

    def on_result(res: dict[str, Any]) -> None:
        save_chunk(out, res)
        progress.update(len(res['runs']))
    try:
        if args.scheduler:
            run_dask(plan, chunks, on_result, args.scheduler, args.threads or 1)
        else:
            run_embedded(plan, chunks, on_result, args.threads)
    finally:
        progress.close()
    return time.perf_counter() - t0


def finish(plan: Plan, out: Path, wall_s: float, args: argparse.Namespace) -> str:
    from hsv_studies import summary
    from hsv_studies.campaign_results import assemble, worst_cases, write_figures

    rows, env = assemble(plan, load_chunks(out))
    table.write_rows(out / 'runs.csv', plan.parsed.keys, rows)
    extra: dict[str, Any] = {'timing': {
        'wall_s': wall_s, 'loops': len(rows), 'runs_per_s': len(rows) / wall_s if wall_s else 0,
        'executor': f'Dask {args.scheduler}' if args.scheduler else 'in-process, all cores'}}
    if args.worst_case:
        extra['worst_case'] = worst_cases(plan, rows, out, args.generations, _say(args))
    figures = [] if args.no_figures else write_figures(plan, rows, env, out)
    s = summary.summarise(plan, rows, extra)
    (out / 'summary.json').write_text(json.dumps(s, indent=2, allow_nan=True) + '\n')
    text = summary.markdown(s, figures)
    (out / 'summary.md').write_text(text)
    return text


def _say(args: argparse.Namespace) -> Callable[[str], None]:
    def say(text: str) -> None:
        if not args.quiet:
            print(f'hsv-campaign: {text}', file=sys.stderr, flush=True)
    return say


def rerun(args: argparse.Namespace) -> int:
    """``--rerun K``: run K of the campaign in ``--out`` as run directories, one per controller,
    beside the campaign (``reruns/<K>-<controller>[-graph]``); its metrics against the row."""
    from hsv_studies.campaign_results import compare_row, rerun_graph, rerun_offline

    out = Path(args.out)
    plan = load_plan(out)
    if not 0 <= args.rerun < plan.runs:
        raise CampaignError(f'--rerun {args.rerun} is not allowed: allowed 0 .. {plan.runs - 1}')
    rows = {(r['run'], r['controller']): r for r in table.read_rows(out / 'runs.csv')}
    values = plan.parsed.draw(plan.seed, args.rerun)
    code = 0
    for c in plan.controllers:
        d = out / 'reruns' / f'{args.rerun}-{c}{"-graph" if args.graph else ""}'
        if d.exists():
            raise CampaignError(f'{d} exists: nothing is overwritten; remove it to re-run')
        m = (rerun_graph(plan, values, c, d) if args.graph else
             rerun_offline(plan, values, c, d).metrics.as_dict())
        diff = compare_row(rows[args.rerun, c], m)
        verdict = 'equal the campaign row exactly' if not diff else 'DIFFER: ' + '; '.join(diff)
        print(f'hsv-campaign: run {args.rerun} {c}: {d}: metrics {verdict}', file=sys.stderr)
        code = code or (1 if diff else 0)
    return code


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='hsv-campaign', description=__doc__.split('\n\n')[0])
    ap.add_argument('--scenario', default='disturbed', help='shipped name or YAML path')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                    help='override a base-scenario value (repeatable)')
    ap.add_argument('--controller', default='backstepping,adrc',
                    help='comma-separated laws, all flown on the same draws')
    ap.add_argument('--runs', type=int, default=1000, help='number of draws (default 1000)')
    ap.add_argument('--dispersion', default='paper', help='paper | wide | a YAML path')
    ap.add_argument('--seed', type=int, default=1, help='campaign seed (default 1)')
    ap.add_argument('--out', default=None, metavar='DIR', help='campaign directory (new)')
    ap.add_argument('--chunk-runs', type=int, default=DEFAULT_CHUNK_RUNS, metavar='N',
                    help=f'draws per chunk (default {DEFAULT_CHUNK_RUNS})')
    ap.add_argument('--threads', type=int, default=None, metavar='N',
                    help='threads per chunk (default: all cores; 1 on Dask workers)')
    ap.add_argument('--scheduler', default=None, metavar='tcp://HOST:PORT',
                    help='run the chunks on this Dask distributed scheduler')
    ap.add_argument('--resume', action='store_true', help='continue the campaign in --out')
    ap.add_argument('--worst-case', action='store_true',
                    help='also search the dispersion box for each law\'s worst case')
    ap.add_argument('--generations', type=int, default=25, metavar='N',
                    help='generations of the worst-case search (default 25)')
    ap.add_argument('--rerun', type=int, default=None, metavar='K',
                    help='re-run draw K of the campaign in --out as full run directories')
    ap.add_argument('--graph', action='store_true', help='with --rerun: through the node graph')
    ap.add_argument('--no-figures', action='store_true', help='skip the figures')
    ap.add_argument('--quiet', action='store_true', help='no progress line')
    return ap


def _check_args(args: argparse.Namespace) -> None:
    if args.chunk_runs < 1:
        raise ConfigError(f'--chunk-runs {args.chunk_runs} is not allowed: allowed >= 1')
    if args.threads is not None and args.threads < 1:
        raise ConfigError(f'--threads {args.threads} is not allowed: allowed >= 1')
    if args.generations < 1:
        raise ConfigError(f'--generations {args.generations} is not allowed: allowed >= 1')
    if args.scheduler is not None and not args.scheduler.startswith(('tcp://', 'tls://')):
        raise ConfigError(f'--scheduler {args.scheduler!r} is not allowed: allowed an address '
                          'tcp://HOST:PORT (or tls://) of a running Dask scheduler')
    if (args.rerun is not None or args.resume) and args.out is None:
        raise ConfigError('--rerun and --resume need --out, the campaign directory')


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        _check_args(args)
        if args.rerun is not None:
            return rerun(args)
        controllers = [c.strip() for c in args.controller.split(',') if c.strip()]
        plan = make_plan(args.scenario, args.set, controllers, args.runs, args.dispersion,
                         args.seed)
        out = Path(args.out or f'campaigns/{time.strftime("%Y%m%d-%H%M%S")}_'
                               f'{plan.base.name}_{plan.parsed.name}')
        done = prepare_out(out, plan, args.resume)
    except (ConfigError, CampaignError, ValueError, OSError) as exc:
        print(f'hsv-campaign: error: {exc}', file=sys.stderr)
        return 2
    try:
        wall = execute(plan, out, done, args)
    except KeyboardInterrupt:
        kept = len(done_runs(out))
        print(f'hsv-campaign: interrupted: {kept} of {plan.runs} runs kept in {out / CHUNK_DIR};'
              f' continue with: scripts/campaign.sh --resume --out {out} (same options)',
              file=sys.stderr)
        return 130
    except OSError as exc:
        print(f'hsv-campaign: error: {exc}', file=sys.stderr)
        return 1
    text = finish(plan, out, wall, args)
    if not args.quiet:
        print(text)
    print(f'hsv-campaign: wrote {out / "runs.csv"}, {out / "summary.md"}', file=sys.stderr)
    return 0



def cli() -> None:
    """The console entry point: :func:`main`, then exit without the interpreter's teardown."""
    from hsv_msgs_py.status import exit_now
    exit_now(main())


if __name__ == '__main__':
    cli()
