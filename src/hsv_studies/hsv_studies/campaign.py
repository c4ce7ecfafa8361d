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
import contextlib
import json
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hsv_msgs_py.config import ConfigError, parse_override
from hsv_msgs_py.status import EXIT_CONFIG, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from hsv_studies import table
from hsv_studies.chunks import Plan, run_chunk

PLAN_FILE = 'campaign.yaml'
CHUNK_DIR = 'chunks'
DEFAULT_CHUNK_RUNS = 100
ENVELOPE_PERIOD_S = 0.5
LAWS = ('backstepping', 'adrc')
# The options that define the plan, and their defaults. The parser's defaults are None so that
# --resume knows which of them were given (those must match campaign.yaml; the rest come from it).
PLAN_DEFAULTS = {'scenario': 'disturbed', 'set': [], 'controller': 'backstepping,adrc',
                 'runs': 1000, 'dispersion': 'paper', 'seed': 1}
# Connecting to the Dask scheduler (its handshake included): long enough for a scheduler started
# just before the campaign (about 2 s of start-up here) or across a cluster's network, short
# enough that a wrong address is said soon (Dask's client default is 30 s).
SCHEDULER_TIMEOUT_S = 5.0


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
    """Every chunk in this process, one after the other. Ctrl-C is KeyboardInterrupt, also when
    it lands while a compiled kernel calls back into Python (numba then raises SystemError
    "returned a result with an exception set", caused by the KeyboardInterrupt)."""
    key = plan.key()
    for runs in chunks:
        try:
            res = run_chunk(key, runs, threads)
        except SystemError as exc:
            if _caused_by_interrupt(exc):
                raise KeyboardInterrupt from None
            raise
        on_result(res)


def _caused_by_interrupt(exc: BaseException | None) -> bool:
    while exc is not None:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def connect(scheduler: str) -> Any:
    """A Dask client of the scheduler at ``scheduler`` (a context manager); CampaignError (one
    line, what to check) when none answers within SCHEDULER_TIMEOUT_S."""
    from distributed import Client
    try:
        return Client(scheduler, timeout=f'{SCHEDULER_TIMEOUT_S:g}s')
    except (OSError, ValueError) as exc:          # refused, timed out, no such host
        reason = ' '.join(str(exc).split()) or type(exc).__name__
        raise CampaignError(
            f'--scheduler {scheduler}: no Dask scheduler answered within '
            f'{SCHEDULER_TIMEOUT_S:g} s ({reason}): check the address and that a scheduler is '
            'running there (dask scheduler --host HOST --port PORT, docs/campaigns.md)') from None


def run_dask(plan: Plan, chunks: list[list[int]], on_result: Callable[[dict], None],
             client: Any, threads: int | None = 1) -> None:
    """Every chunk as a task on the cluster of ``client`` (:func:`connect`); results saved as
    they complete. A worker lost mid-task is rescheduled by Dask (the task is pure: same
    result anywhere)."""
    from distributed import as_completed

    key = plan.key()
    futures = [client.submit(run_chunk, key, runs, threads, pure=False) for runs in chunks]
    try:
        for fut in as_completed(futures):
            on_result(fut.result())
    finally:
        client.cancel(futures)


# -- a campaign, start to end -----------------------------------------------------------------
def _controllers(text: str) -> list[str]:
    return [c.strip() for c in text.split(',') if c.strip()]


def plan_of_args(args: argparse.Namespace) -> Plan:
    """The plan of a new campaign: the plan options given, the others at their defaults."""
    o = {k: d if getattr(args, k) is None else getattr(args, k) for k, d in PLAN_DEFAULTS.items()}
    return make_plan(o['scenario'], o['set'], _controllers(o['controller']), o['runs'],
                     o['dispersion'], o['seed'])


def _flat(data: Any, prefix: str = '') -> dict[str, Any]:
    """A scenario mapping as {dotted key: value} (the keys of --set)."""
    if not isinstance(data, dict):
        return {prefix: data}
    out: dict[str, Any] = {}
    for k, v in data.items():
        out.update(_flat(v, f'{prefix}.{k}' if prefix else str(k)))
    return out


def _under(key: str, prefix: str) -> bool:
    return key == prefix or key.startswith(prefix + '.')


def _shown(flat: dict[str, Any], key: str) -> str:
    return f'{key} = {flat[key]!r}' if key in flat else f'{key} not set'


def _scenario_difference(stored: Plan, args: argparse.Namespace) -> tuple[str, str] | None:
    """(given, the plan's) at the first scenario key where --scenario and --set, as given with
    --resume, differ from the plan; None when they agree. Without --scenario the --set values
    are compared with the plan's scenario."""
    from hsv_bringup.scenario import scenario_mapping

    have, sets = _flat(stored.scenario), args.set or []
    if args.scenario is not None:
        want = _flat(scenario_mapping(args.scenario, sets)[0])
    else:
        want = dict(have)
        for text in sets:
            key, value = parse_override(text)
            want = {k: v for k, v in want.items() if not _under(k, key)}
            want.update(_flat(value, key))
    for key in dict.fromkeys([*have, *want]):
        if (key in have, have.get(key)) != (key in want, want.get(key)):
            option = next((t for t in sets if _under(key, t.partition('=')[0].strip())), None)
            if option is not None:
                return f'--set {option}', _shown(have, key)
            return (f'--scenario {args.scenario} ({_shown(want, key)})',
                    f'{_shown(have, key)} (--scenario {stored.scenario_source})')
    return None


def check_resume(stored: Plan, args: argparse.Namespace, out: Path) -> None:
    """``--resume`` continues the plan in ``out`` (campaign.yaml): a plan option given with it
    must equal the plan's, else CampaignError naming that option with both values."""
    from hsv_bringup.scenario import Scenario
    from hsv_studies.dispersion import load_dispersion

    found = None
    if args.runs is not None and args.runs != stored.runs:
        found = f'--runs {args.runs}', f'--runs {stored.runs}'
    elif args.seed is not None and args.seed != stored.seed:
        found = f'--seed {args.seed}', f'--seed {stored.seed}'
    elif (args.controller is not None
          and tuple(_controllers(args.controller)) != stored.controllers):
        found = f'--controller {args.controller}', f'--controller {",".join(stored.controllers)}'
    elif (args.dispersion is not None
          and load_dispersion(args.dispersion, Scenario).to_mapping() != stored.dispersion):
        found = (f'--dispersion {args.dispersion}',
                 f'the dispersion {stored.dispersion.get("name", "custom")!r}')
    elif args.scenario is not None or args.set:
        found = _scenario_difference(stored, args)
    if found:
        given, have = found
        raise CampaignError(f'--resume: {given} differs from the campaign in {out}, which has '
                            f'{have}: leave {given.split()[0]} out to continue it, or give a '
                            'new --out')


def open_campaign(args: argparse.Namespace) -> tuple[Plan, Path, set[int]]:
    """The plan, the directory and the runs done, from the options; checks only (nothing is
    written): a new campaign's ``--out`` must be new or empty, a resumed one must hold a plan
    that the options given agree with (:func:`check_resume`)."""
    if args.resume:
        out = Path(args.out)
        plan = load_plan(out)
        check_resume(plan, args, out)
        return plan, out, done_runs(out)
    plan = plan_of_args(args)
    out = Path(args.out or f'campaigns/{time.strftime("%Y%m%d-%H%M%S")}_'
                           f'{plan.base.name}_{plan.parsed.name}')
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise CampaignError(f'--out {out} exists and is not empty: give a new directory, or '
                            '--resume to continue the campaign there')
    return plan, out, set()


def _first_missing(path: Path) -> Path | None:
    """The topmost directory that creating ``path`` would create (None: it exists)."""
    if path.exists():
        return None
    while not path.parent.exists():
        path = path.parent
    return path


def create_out(out: Path, plan: Plan) -> None:
    """The new campaign's directory: the plan and ``chunks/``. A failure or Ctrl-C on the way
    removes what it made (an empty ``--out`` is left empty): nothing is left half made."""
    top = _first_missing(out)
    try:
        (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
        save_plan(plan, out)
    except BaseException as exc:
        if top is not None:
            shutil.rmtree(top, ignore_errors=True)
        else:
            shutil.rmtree(out / CHUNK_DIR, ignore_errors=True)
            (out / PLAN_FILE).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise CampaignError(f'cannot create --out {out}: {exc.strerror or exc}') from None
        raise


def resume_command(out: Path, args: argparse.Namespace) -> str:
    """What continues this campaign: the plan is in campaign.yaml; the options that shape
    the rest (the executor, the worst-case search, figures) are repeated."""
    cmd = ['scripts/campaign.sh', '--resume', '--out', str(out)]
    if args.scheduler:
        cmd += ['--scheduler', args.scheduler]
    if args.worst_case:
        cmd += ['--worst-case', '--generations', str(args.generations)]
    if args.no_figures:
        cmd.append('--no-figures')
    return shlex.join(cmd)


def execute(plan: Plan, out: Path, done: set[int], args: argparse.Namespace,
            client: Any = None) -> float:
    """Run what is missing, on the Dask cluster of ``client`` or in this process; returns the
    wall time. KeyboardInterrupt propagates (the chunks finished so far are on disk)."""
    todo = [k for k in range(plan.runs) if k not in done]
    chunks = split(todo, args.chunk_runs)
    progress = Progress(plan.runs, len(done), len(plan.controllers), args.quiet)
    t0 = time.perf_counter()

    def on_result(res: dict[str, Any]) -> None:
        save_chunk(out, res)
        progress.update(len(res['runs']))
    try:
        if client is not None:
            run_dask(plan, chunks, on_result, client, args.threads or 1)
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
    from hsv_msgs_py.status import ArgumentParser
    ap = ArgumentParser(prog='hsv-campaign', description=__doc__.split('\n\n')[0],
                        epilog='With --resume the plan (--scenario, --set, --controller, '
                               '--runs, --dispersion, --seed) is the one in --out; any of '
                               'them given must equal it.')
    # Plan options: default None (PLAN_DEFAULTS), so --resume sees which were given.
    ap.add_argument('--scenario', default=None,
                    help='shipped name or YAML path (default disturbed)')
    ap.add_argument('--set', action='append', default=None, metavar='KEY=VALUE',
                    help='override a base-scenario value (repeatable)')
    ap.add_argument('--controller', default=None,
                    help='comma-separated laws, all flown on the same draws (default '
                         'backstepping,adrc)')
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
        print(f'hsv-campaign: error: {exc}', file=sys.stderr)
        return EXIT_CONFIG
    with contextlib.ExitStack() as stack:
        try:
            plan, out, done = open_campaign(args)
            client = stack.enter_context(connect(args.scheduler)) if args.scheduler else None
            if not args.resume:
                create_out(out, plan)
        except (ConfigError, CampaignError, ValueError, OSError) as exc:
            print(f'hsv-campaign: error: {exc}', file=sys.stderr)
            return EXIT_CONFIG
        except (KeyboardInterrupt, SystemError) as exc:     # SystemError: see run_embedded
            if not _caused_by_interrupt(exc):
                raise
            print('hsv-campaign: interrupted before the first run: nothing written',
                  file=sys.stderr)
            return EXIT_INTERRUPTED
        try:
            wall = execute(plan, out, done, args, client)
        except KeyboardInterrupt:
            print(f'hsv-campaign: interrupted: {_kept(plan, out)}; continue with: '
                  f'{resume_command(out, args)}', file=sys.stderr)
            return EXIT_INTERRUPTED
        except OSError as exc:
            print(f'hsv-campaign: error: {exc}; {_kept(plan, out)}; continue with: '
                  f'{resume_command(out, args)}', file=sys.stderr)
            return EXIT_FAILED
    text = finish(plan, out, wall, args)
    if not args.quiet:
        print(text)
    print(f'hsv-campaign: wrote {out / "runs.csv"}, {out / "summary.md"}', file=sys.stderr)
    return EXIT_OK


def _kept(plan: Plan, out: Path) -> str:
    return f'{len(done_runs(out))} of {plan.runs} runs kept in {out / CHUNK_DIR}'



def cli() -> None:
    """The console entry point: :func:`main`, then exit without the interpreter's teardown."""
    from hsv_msgs_py.status import exit_now
    exit_now(main())


if __name__ == '__main__':
    cli()
