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

Controllers are any laws, each named by its spec (a shipped name, an ``hsv.laws`` entry point,
``module.path:NAME``; docs/campaigns.md, "Controllers: any law"): the plan's controller list
(``Plan.controllers``) is resolved in one place, :func:`hsv_studies.chunks.resolve_controllers`,
wherever a plan is made or read (the command, ``--resume``, ``--rerun``, each Dask task), and
every engine (the batch chunks, the worst-case search, the re-runs, the figures) iterates over
that list. A controller flown by another engine (a black-box node through the node graph) joins
the same list and the same table rows.

This module is the command; the plan, the campaign directory and the checks of ``--resume`` are
:mod:`hsv_studies.campaign_plan`, the executors :mod:`hsv_studies.campaign_exec`.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hsv_msgs_py.config import ConfigError
from hsv_msgs_py.status import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    ArgumentParser,
    command_error,
    console_entry,
)
from hsv_studies import external, table
from hsv_studies.campaign_exec import caused_by_interrupt, check_workers, connect, execute
from hsv_studies.campaign_plan import (
    CHUNK_DIR,
    CampaignError,
    create_out,
    done_runs,
    load_plan,
    open_campaign,
    resume_command,
)
from hsv_studies.chunks import Plan

DEFAULT_CHUNK_RUNS = 100


def finish(plan: Plan, out: Path, wall_s: float, args: argparse.Namespace) -> str:
    """runs.csv streamed from the chunks (one chunk held at a time, --external's rows beside
    the laws'), then the summary, the worst-case search and the figures from the table's
    columns (:class:`hsv_studies.table.Columns`): memory stays flat in the number of draws
    but for the figures' envelope (runs x windows float32 a law)."""
    from hsv_studies import summary
    from hsv_studies.campaign_results import worst_cases, write_figures, write_table

    view, cols, env = write_table(plan, out, envelope=not args.no_figures)
    loops = sum(cols.count(c) for c in plan.controllers)
    extra: dict[str, Any] = {'timing': {
        'wall_s': wall_s, 'loops': loops, 'runs_per_s': loops / wall_s if wall_s else 0,
        'executor': f'Dask {args.scheduler}' if args.scheduler else 'in-process, all cores'}}
    if args.worst_case:
        extra['worst_case'] = worst_cases(plan, cols, out, args.generations, _say(args))
    figures = [] if args.no_figures else write_figures(plan, cols, env, out)
    s = summary.summarise(view, cols, extra | external.summary_extra(out))
    (out / 'summary.json').write_text(json.dumps(s, indent=2, allow_nan=True) + '\n')
    text = summary.markdown(s, figures) + external.markdown(s)
    (out / 'summary.md').write_text(text)
    return text


def _say(args: argparse.Namespace) -> Callable[[str], None]:
    def say(text: str) -> None:
        if not args.quiet:
            print(f'hsv-campaign: {text}', file=sys.stderr, flush=True)
    return say


def rerun(args: argparse.Namespace) -> int:
    """``--rerun K``: run K of the campaign in ``--out`` as run directories, one per controller,
    beside the campaign (``reruns/<K>-<controller>[-graph]``); its metrics against the row
    (and, offline, the reason a failed row's loop stopped against the re-run's)."""
    from hsv_studies.campaign_results import (
        GraphRunFailed,
        compare_row,
        rerun_graph,
        rerun_offline,
    )

    out = Path(args.out)
    plan = load_plan(out)
    if not 0 <= args.rerun < plan.runs:
        raise CampaignError(f'--rerun {args.rerun} is not allowed: allowed 0 .. {plan.runs - 1}')
    rows = {(r['run'], r['controller']): r for r in table.read_rows(out / 'runs.csv')}
    values = plan.parsed.draw(plan.seed, args.rerun)
    code = 0
    for c in plan.controllers:
        row = rows[args.rerun, c]
        d = out / 'reruns' / f'{args.rerun}-{c}{"-graph" if args.graph else ""}'
        if d.exists():
            raise CampaignError(f'{d} exists: nothing is overwritten; remove it to re-run')
        if args.graph:
            try:
                diff = compare_row(row, rerun_graph(plan, values, c, d))
            except GraphRunFailed as exc:
                if row['status'] == 0:
                    raise CampaignError(str(exc)) from None
                print(f'hsv-campaign: run {args.rerun} {c}: {d}: the node graph stopped as the '
                      f'campaign row did (row: {row["error"]}; node graph: '
                      f'{str(exc).split(": ", 1)[1]})', file=sys.stderr)
                continue
        else:
            run = rerun_offline(plan, values, c, d)
            diff = compare_row(row, run.metrics.as_dict())
            if row['status'] > 0 and row['error'] != (run.failure or ''):
                diff.append(f'error: row {row["error"]!r}, re-run {run.failure!r}')
        verdict = 'equal the campaign row exactly' if not diff else 'DIFFER: ' + '; '.join(diff)
        if not diff and row['status'] > 0:
            verdict += f' (both stopped: {row["error"]})'
        print(f'hsv-campaign: run {args.rerun} {c}: {d}: metrics {verdict}', file=sys.stderr)
        code = code or (1 if diff else 0)
    return code


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(prog='hsv-campaign', description=__doc__.split('\n\n')[0],
                        epilog='With --resume the plan (--scenario, --set, --controller, '
                               '--runs, --dispersion, --seed) is the one in --out; any of '
                               'them given must equal it.')
    # Plan options: default None (PLAN_DEFAULTS), so --resume sees which were given.
    ap.add_argument('--scenario', default=None,
                    help='shipped name or YAML path (default disturbed)')
    ap.add_argument('--set', action='append', default=None, metavar='KEY=VALUE',
                    help='override a base-scenario value (repeatable)')
    ap.add_argument('--controller', default=None, metavar='LAWS',
                    help='comma-separated laws, all flown on the same draws: shipped names '
                         '(backstepping, adrc, sliding_mode), installed ones, or '
                         'module.path:NAME (default backstepping,adrc)')
    ap.add_argument('--runs', type=int, default=None, help='number of draws (default 1000)')
    ap.add_argument('--dispersion', default=None,
                    help='paper | wide | a YAML path (default paper)')
    ap.add_argument('--seed', type=int, default=None, help='campaign seed (default 1)')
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
    external.add_options(ap)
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
    """The command; returns its exit code. Every check, the scheduler's connection included,
    comes before anything is written: a campaign that cannot start leaves no directory."""
    args = build_parser().parse_args(argv)
    try:
        _check_args(args)
        if args.rerun is not None:
            return rerun(args)
    except (ConfigError, CampaignError, ValueError, OSError) as exc:
        return command_error('hsv-campaign', exc)
    with contextlib.ExitStack() as stack:
        try:
            plan, out, done = open_campaign(args)
            externals = external.open_externals(args, plan, out)
            client = stack.enter_context(connect(args.scheduler)) if args.scheduler else None
            if client is not None:
                check_workers(client, plan, args.scheduler)
            if not args.resume:
                create_out(out, plan)
                external.save_externals(out, externals)
        except (ConfigError, CampaignError, ValueError, OSError) as exc:
            return command_error('hsv-campaign', exc)
        except (KeyboardInterrupt, SystemError) as exc:     # SystemError: see run_embedded
            if not caused_by_interrupt(exc):
                raise
            print('hsv-campaign: interrupted before the first run: nothing written',
                  file=sys.stderr)
            return EXIT_INTERRUPTED
        try:
            wall = execute(plan, out, done, args, client)
            if externals:
                from hsv_studies.external_exec import execute as execute_external
                execute_external(plan, out, externals, args, client)
        except KeyboardInterrupt:
            print(f'hsv-campaign: interrupted: {_kept(plan, out)}; continue with: '
                  f'{resume_command(out, args)}', file=sys.stderr)
            return EXIT_INTERRUPTED
        except (OSError, CampaignError) as exc:
            return command_error('hsv-campaign', f'{exc}; {_kept(plan, out)}; continue with: '
                                 f'{resume_command(out, args)}', EXIT_FAILED)
    text = finish(plan, out, wall, args)
    if not args.quiet:
        print(text)
    print(f'hsv-campaign: wrote {out / "runs.csv"}, {out / "summary.md"}', file=sys.stderr)
    return EXIT_OK


def _kept(plan: Plan, out: Path) -> str:
    return f'{len(done_runs(out))} of {plan.runs} runs kept in {out / CHUNK_DIR}'


cli = console_entry(main)


if __name__ == '__main__':
    cli()
