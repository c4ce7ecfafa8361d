"""A campaign's plan and its directory (ROS-free): the validated plan (:func:`make_plan`) and
``campaign.yaml``, the chunks kept in ``chunks/`` as they arrive, and the checks that open a
campaign before anything is written: a new ``--out`` must be new or empty, and ``--resume``
continues the plan stored there, any plan option given with it being equal to the plan's
(:func:`check_resume`, which names the first option that differs with both values).
"""
from __future__ import annotations

import argparse
import json
import shlex
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hsv_msgs_py.config import ConfigError, flatten_mapping, parse_override
from hsv_studies.chunks import Plan

PLAN_FILE = 'campaign.yaml'
CHUNK_DIR = 'chunks'
ENVELOPE_PERIOD_S = 0.5
# The options that define the plan, and their defaults. The parser's defaults are None so that
# --resume knows which of them were given (those must match campaign.yaml; the rest come from it).
# The default controllers are the paper's comparison; --controller takes any law spec.
PLAN_DEFAULTS = {'scenario': 'disturbed', 'set': [], 'controller': 'backstepping,adrc',
                 'runs': 1000, 'dispersion': 'paper', 'seed': 1}

class CampaignError(ValueError):
    """A campaign cannot start or continue (one line)."""


# -- the plan ---------------------------------------------------------------------------------
def make_plan(scenario: str, overrides: list[str], controllers: list[str], runs: int,
              dispersion: str, seed: int, envelope_period_s: float = ENVELOPE_PERIOD_S) -> Plan:
    """A validated plan: every controller (a law spec, resolved first, so that the sections
    ``controller.<law>.*`` of a ``module.path:NAME`` law are known to the scenario and the
    dispersion), every key, distribution and bound, and run 0 of each controller, are checked
    before any run starts (raises ConfigError, one line)."""
    from hsv_bringup.scenario import Scenario, scenario_mapping
    from hsv_studies.chunks import loop_params, resolve_controllers
    from hsv_studies.dispersion import load_dispersion

    try:
        resolve_controllers(controllers)
    except ConfigError as exc:
        raise ConfigError(f'--controller {",".join(controllers) or repr("")}: {exc}') from None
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
    """The plan in ``out``; its controllers are resolved first (a ``module.path:NAME`` law
    must be importable here as where the campaign ran)."""
    path = out / PLAN_FILE
    if not path.is_file():
        raise CampaignError(f'{out} holds no campaign ({PLAN_FILE} missing)')
    try:
        return Plan.from_mapping(yaml.safe_load(path.read_text()))
    except ConfigError as exc:
        raise CampaignError(f'{path}: {exc}') from None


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


def chunk_paths(out: Path) -> list[Path]:
    """The chunk files of the campaign in ``out``, in name order (run order)."""
    return [p for p in sorted((out / CHUNK_DIR).glob('runs-*-*.npz'))
            if not p.name.endswith('.tmp.npz')]


def read_chunk(path: Path) -> dict[str, Any]:
    """One chunk file (the format of :func:`save_chunk`)."""
    with np.load(path) as z:
        meta = json.loads(str(z['meta']))
        return {'runs': z['runs'], 'acc': z['acc'], 'status': z['status'], 'done': z['done'],
                'env': z['env'], 'draws': meta['draws'],
                'errors': {tuple(int(x) for x in k.split(',')): v
                           for k, v in meta['errors'].items()}}


def load_chunks(out: Path) -> list[dict[str, Any]]:
    """Every chunk of the campaign in ``out`` (all in memory: for small campaigns and tests;
    the campaign's end streams them, :mod:`hsv_studies.campaign_results`)."""
    return [read_chunk(p) for p in chunk_paths(out)]


def done_runs(out: Path) -> set[int]:
    """The runs kept in ``out``'s chunks (only their run indices are read)."""
    done: set[int] = set()
    if (out / CHUNK_DIR).is_dir():
        for path in chunk_paths(out):
            with np.load(path) as z:
                done.update(int(k) for k in z['runs'])
    return done


# -- opening a campaign ----------------------------------------------------------------------
def _controllers(text: str) -> list[str]:
    return [c.strip() for c in text.split(',') if c.strip()]


def plan_of_args(args: argparse.Namespace) -> Plan:
    """The plan of a new campaign: the plan options given, the others at their defaults."""
    o = {k: d if getattr(args, k) is None else getattr(args, k) for k, d in PLAN_DEFAULTS.items()}
    return make_plan(o['scenario'], o['set'], _controllers(o['controller']), o['runs'],
                     o['dispersion'], o['seed'])


def _under(key: str, prefix: str) -> bool:
    return key == prefix or key.startswith(prefix + '.')


def _shown(flat: dict[str, Any], key: str) -> str:
    return f'{key} = {flat[key]!r}' if key in flat else f'{key} not set'


def _scenario_difference(stored: Plan, args: argparse.Namespace) -> tuple[str, str] | None:
    """(given, the plan's) at the first scenario key where --scenario and --set, as given with
    --resume, differ from the plan; None when they agree. Without --scenario the --set values
    are compared with the plan's scenario."""
    from hsv_bringup.scenario import scenario_mapping

    have, sets = flatten_mapping(stored.scenario), args.set or []
    if args.scenario is not None:
        want = flatten_mapping(scenario_mapping(args.scenario, sets)[0])
    else:
        want = dict(have)
        for text in sets:
            key, value = parse_override(text)
            want = {k: v for k, v in want.items() if not _under(k, key)}
            want.update(flatten_mapping({key: value}))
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
    from hsv_studies.external import resume_options
    cmd += resume_options(args)              # --external's executor options
    return shlex.join(cmd)
