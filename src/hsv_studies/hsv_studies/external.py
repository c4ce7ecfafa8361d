"""Black-box controller nodes in campaigns: ``--external NAME='COMMAND'`` (ROS-free;
docs/campaigns.md, "External controllers").

Each draw k of the campaign is flown by NAME through the node graph with ``--controller none``,
COMMAND starting the user's node for that run in the run's own ROS domain
(:mod:`hsv_bringup.external_run`; the executors are :mod:`hsv_studies.external_exec`). The
draw's values are the plan's (``Plan.parsed.draw(seed, k)``, the ones every built-in law flies),
so NAME is paired with the laws of ``--controller`` on the same draws, and its rows join the
table, the statistics and the paired comparisons like a law's. This module holds the options
and their checks, ``external.yaml`` (the external controllers of a campaign, read by
``--resume``), the run directories ``runs/<NAME>/<k>/`` and the rows made from them.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import yaml

from hsv_bringup.external_run import RESULT_FILE, SCENARIO_FILE, read_result
from hsv_bringup.metrics import Metrics
from hsv_msgs_py.config import ConfigError
from hsv_studies import table
from hsv_studies.chunks import STATUS_CONFIG, Plan

__all__ = ['RESULT_FILE', 'SCENARIO_FILE', 'External', 'add_options', 'open_externals',
           'save_externals', 'load_externals', 'run_dir', 'missing', 'row_of', 'view_of',
           'with_external', 'joined',
           'summary_extra', 'markdown', 'resume_options']
EXTERNAL_FILE = 'external.yaml'
RUNS_DIR = 'runs'
TIMING_FILE = 'timing.json'       # runs/timing.json (a NAME has no '.': no clash)
STATUS_EXTERNAL_FAILED = -2       # the graph run failed (the reason is in `error`)
NAME_RE = re.compile(r'[A-Za-z][A-Za-z0-9_-]{0,63}')
NAME_ALLOWED = ('a letter, then letters, digits, _ or - (at most 64): a directory name and a '
                'column value')
# At most half of the shared domain pool (hsv_bringup.rosenv.DOMAIN_ID_RANGE, 100 ids): other
# runs and tests on this machine keep theirs.
GRAPH_JOBS_MAX = 50
FAILED_SHOWN = 20                 # failed runs listed in summary.md (all are in runs.csv)


@dataclasses.dataclass(frozen=True)
class External:
    name: str
    command: str


def add_options(ap: argparse.ArgumentParser) -> None:
    """The options of ``hsv-campaign`` for external controllers."""
    ap.add_argument('--external', action='append', default=None, metavar="NAME='COMMAND'",
                    help='also fly every draw through the node graph with COMMAND (a shell '
                         'command line) starting your controller node, named NAME in the '
                         'results (repeatable; docs/campaigns.md)')
    ap.add_argument('--graph-jobs', type=int, default=None, metavar='N',
                    help='node graphs at once for --external, one ROS domain each (default 1; '
                         'with --scheduler: at most N in flight, default all)')
    ap.add_argument('--run-timeout', type=float, default=None, metavar='S',
                    help='wall seconds one --external run may take (default: the ready '
                         'timeout + 2 x the duration + 10 s)')
    ap.add_argument('--ready-timeout', type=float, default=None, metavar='S',
                    help='wall seconds for your node to become ready (default 30)')


def parse_external(text: str) -> External:
    """``NAME=COMMAND`` (one-line ConfigError for anything else)."""
    name, eq, command = text.partition('=')
    name = name.strip()
    if not eq:
        raise ConfigError(f"--external {text!r} is not allowed: allowed NAME='COMMAND' (no '=' "
                          'in it)')
    if not NAME_RE.fullmatch(name):
        raise ConfigError(f'--external {text!r}: the name {name!r} is not allowed: allowed '
                          + NAME_ALLOWED)
    if not command.strip():
        raise ConfigError(f'--external {text!r}: the command is empty: allowed a shell command '
                          'line that starts your controller node')
    return External(name, command.strip())


def check_names(externals: tuple[External, ...], controllers: tuple[str, ...]) -> None:
    """No NAME twice, none equal to a law: a controller of the plan (its spec or its law's
    name), a registered law, or ``none``."""
    from hsv_controller.registry import get_law, law_names

    taken = {'none': '--controller none (the node graph without a controller)'}
    for c in controllers:
        taken.setdefault(c, f'--controller {c}')
        taken.setdefault(get_law(c).name, f'the law of --controller {c}')
    for n in law_names():
        taken.setdefault(n, f'the registered law {n}')
    seen: set[str] = set()
    for e in externals:
        if e.name in taken:
            raise ConfigError(f'--external {e.name}: the name clashes with {taken[e.name]}: '
                              'allowed a name that is not a law')
        if e.name in seen:
            raise ConfigError(f'--external {e.name} is given twice: allowed each name once')
        seen.add(e.name)


def _check_executor(args: argparse.Namespace, externals: tuple[External, ...]) -> None:
    from hsv_bringup.external_run import check_timeout

    given = [o for o, v in (('--graph-jobs', args.graph_jobs), ('--run-timeout',
             args.run_timeout), ('--ready-timeout', args.ready_timeout)) if v is not None]
    if given and not externals:
        raise ConfigError(f'{given[0]} is only for --external (node-graph runs of your '
                          'controller)')
    if args.graph_jobs is not None and not 1 <= args.graph_jobs <= GRAPH_JOBS_MAX:
        raise ConfigError(f'--graph-jobs {args.graph_jobs} is not allowed: allowed 1 .. '
                          f'{GRAPH_JOBS_MAX}')
    check_timeout(args.run_timeout, '--run-timeout')
    check_timeout(args.ready_timeout, '--ready-timeout')


def open_externals(args: argparse.Namespace, plan: Plan, out: Path) -> tuple[External, ...]:
    """The campaign's external controllers, checked (nothing written): those of
    ``--external``, or with ``--resume`` the campaign's (``external.yaml``; any given must
    equal them)."""
    from hsv_studies.campaign_plan import CampaignError

    given = tuple(parse_external(t) for t in args.external or ())
    if args.resume:
        stored = load_externals(out)
        if given and given != stored:
            have = ', '.join(f'{e.name}={e.command!r}' for e in stored) or 'none'
            raise CampaignError(f'--resume: --external differs from the campaign in {out}, '
                                f'which has {have}: leave --external out to continue it, or '
                                'give a new --out')
        given = stored
    check_names(given, plan.controllers)
    _check_executor(args, given)
    return given


def save_externals(out: Path, externals: tuple[External, ...]) -> None:
    if externals:
        (out / EXTERNAL_FILE).write_text(yaml.safe_dump(
            {'external': [dataclasses.asdict(e) for e in externals]}, sort_keys=False))


def load_externals(out: Path) -> tuple[External, ...]:
    path = out / EXTERNAL_FILE
    if not path.is_file():
        return ()
    return tuple(External(**e) for e in yaml.safe_load(path.read_text())['external'])


def run_dir(out: Path, name: str, k: int) -> Path:
    return out / RUNS_DIR / name / str(k)


def missing(plan: Plan, externals: tuple[External, ...], out: Path) -> list[tuple[str, int]]:
    """(NAME, k) of every external run without a result, in run order."""
    return [(e.name, k) for k in range(plan.runs) for e in externals
            if read_result(run_dir(out, e.name, k)) is None]


def row_of(plan: Plan, name: str, k: int, out: Path) -> dict[str, Any]:
    """The table's row of NAME on draw k: status 0 and the bag's metrics when the run is
    complete, else STATUS_EXTERNAL_FAILED (or STATUS_CONFIG: the draw gave no scenario) with
    the reason in ``error``."""
    draw = plan.parsed.draw(plan.seed, k)
    res = read_result(run_dir(out, name, k)) or {'outcome': 'failed', 'reason': 'not run'}
    if res['outcome'] == 'complete' and res.get('metrics'):
        m = res['metrics']
        metrics = Metrics(**{**m, 'outside_fit_box': tuple(m['outside_fit_box'])})
        return table.row_of(k, name, plan.seed, draw, 0, metrics, '')
    status = STATUS_CONFIG if res['outcome'] == 'invalid' else STATUS_EXTERNAL_FAILED
    return table.row_of(k, name, plan.seed, draw, status, None, res.get('reason') or 'failed')


class CampaignView:
    """The plan as the table and the statistics see it: the laws of ``--controller``, then the
    external controllers (a :class:`Plan` names laws only)."""

    def __init__(self, plan: Plan, externals: tuple[External, ...]) -> None:
        self._plan = plan
        self.controllers = (*plan.controllers, *(e.name for e in externals))
        self.external = {e.name: e.command for e in externals}

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._plan, attr)

    def to_mapping(self) -> dict[str, Any]:
        return {**self._plan.to_mapping(), 'controllers': list(self.controllers),
                'external': dict(self.external)}


def view_of(plan: Plan, out: Path) -> tuple[Any, tuple[External, ...]]:
    """(the plan, or its :class:`CampaignView` with the external controllers; those)."""
    externals = load_externals(out)
    return (CampaignView(plan, externals) if externals else plan), externals


def with_external(plan: Plan, externals: tuple[External, ...], k: int,
                  rows: list[dict[str, Any]], out: Path) -> list[dict[str, Any]]:
    """Run k's rows of the laws, then those of the external controllers (the table's order)."""
    return rows + [row_of(plan, e.name, k, out) for e in externals]


def joined(plan: Plan, rows: list[dict[str, Any]], out: Path) -> tuple[Any, list[dict]]:
    """(the plan or its :class:`CampaignView`, the built-in rows with the external ones),
    sorted by run then controller (the built-in laws first)."""
    view, externals = view_of(plan, out)
    if not externals:
        return plan, rows
    by_run: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        by_run.setdefault(r['run'], []).append(r)
    return view, [r for k in sorted(by_run)
                  for r in with_external(plan, externals, k, by_run[k], out)]


def summary_extra(out: Path) -> dict[str, Any]:
    """``summary.json``'s ``external``: each controller's command, runs, failures and where
    its runs are; the timing of the node-graph runs of this invocation."""
    externals = load_externals(out)
    if not externals:
        return {}
    d: dict[str, Any] = {}
    for e in externals:
        runs = sorted((p for p in (out / RUNS_DIR / e.name).iterdir() if p.name.isdigit()),
                      key=lambda p: int(p.name)) if (out / RUNS_DIR / e.name).is_dir() else []
        results = [(int(p.name), read_result(p) or {}) for p in runs]
        d[e.name] = {'command': e.command, 'runs_dir': f'{RUNS_DIR}/{e.name}',
                     'complete': sum(r.get('outcome') == 'complete' for _, r in results),
                     'failed': [{'run': k, 'reason': r.get('reason', 'not run')}
                                for k, r in results if r.get('outcome') != 'complete']}
    try:
        timing = json.loads((out / RUNS_DIR / TIMING_FILE).read_text())
    except (OSError, ValueError):
        timing = None
    return {'external': {'controllers': d, 'timing': timing}}


def markdown(s: dict[str, Any]) -> str:
    """The section of ``summary.md`` on the external controllers ('' without any)."""
    ext = s.get('external')
    if not ext:
        return ''
    lines = ['', '## External controllers (node graph, --controller none)', '',
             '| controller | command | complete | failed | runs |', '|---|---|---|---|---|']
    for name, d in ext['controllers'].items():
        lines.append(f"| {name} | `{d['command']}` | {d['complete']} | {len(d['failed'])} | "
                     f"{d['runs_dir']}/<k>/ |")
    failed = [(name, f) for name, d in ext['controllers'].items() for f in d['failed']]
    if failed:
        lines += ['', '| controller | run | why it failed |', '|---|---|---|']
        lines += [f"| {name} | #{f['run']} | {f['reason']} |" for name, f in
                  failed[:FAILED_SHOWN]]
        if len(failed) > FAILED_SHOWN:
            lines.append(f'| … | | {len(failed) - FAILED_SHOWN} more in runs.csv |')
    t = ext.get('timing')
    if t:
        lines += ['', f"Ran {t['runs']} node-graph runs in {t['wall_s']:.1f} s "
                  f"({t['runs_per_min']:.1f} runs/min, {t['executor']})."]
    return '\n'.join(lines) + '\n'


def resume_options(args: argparse.Namespace) -> list[str]:
    """The executor options of the external runs, repeated by the resume command."""
    out = []
    for option, value in (('--graph-jobs', args.graph_jobs), ('--run-timeout',
                          args.run_timeout), ('--ready-timeout', args.ready_timeout)):
        if value is not None:
            out += [option, f'{value:g}' if isinstance(value, float) else str(value)]
    return out
