"""``hsv-tune``: tune any law's declared parameters on the nonlinear closed loop (ROS-free).

::

    hsv-tune --law NAME --params a,b --bounds lo:hi,lo:hi --out FILE
             [--scenario disturbed] [--set key=value ...] [--dispersion paper]
             [--draws 16] [--seed 1] [--maxiter 30] [--popsize 10] [--quiet]

``NAME`` is any controller spec (a shipped law, an ``hsv.laws`` entry point or
``module.path:NAME``); ``--params`` names real-valued fields of its parameter dataclass, and
each ``lo:hi`` bound must lie in the field's declared range (a negative bound is written
``--bounds=-1:1``). The objective, the draws and the optimiser's settings are those of
:mod:`hsv_studies.tune_objective` (docs/tuning.md). Every input is checked
before the first run: a bad one is one line on stderr, exit 2, nothing written.

The result file (YAML) holds the tuned values as scenario keys (``tuned:
{controller.<law>.<param>: value}``), the law's whole section at the optimum (``config``),
the objective and its terms at the start (the law's configuration before tuning: its
defaults with ``--set``) and at the optimum, the bounds, the draws, the optimiser's settings,
the command and its wall time. ``--set`` the tuned values to fly them; an ADRC result with
``gains: constant`` is also a gain table (:mod:`hsv_controller.gains`, option ``retuned``).
"""
from __future__ import annotations

import datetime
import math
import os
import shlex
import sys
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hsv_msgs_py.config import ConfigError, check_value, field_spec, flatten
from hsv_msgs_py.status import ArgumentParser, command_error, console_entry
from hsv_studies import tune_objective as O

PROG = 'hsv-tune'


def parse_params(law: Any, text: str) -> tuple[str, ...]:
    """The tuned field names of ``--params`` (each a real-valued field of the law's config,
    no repeats); ConfigError naming the bad one and what is allowed."""
    hints = typing.get_type_hints(law.config)
    real = [n for n, h in hints.items() if h is float]
    names = tuple(p.strip() for p in text.split(','))
    for p in names:
        if p not in hints:
            raise ConfigError(f'--params {p!r} is not a parameter of law {law.name}: allowed '
                              + ', '.join(real))
        if p not in real:
            raise ConfigError(f'--params {p!r} of law {law.name} is a {hints[p].__name__}, not '
                              'a real-valued parameter: allowed ' + ', '.join(real))
    if len(set(names)) != len(names):
        raise ConfigError(f'--params {text!r} names a parameter twice: allowed each of '
                          + ', '.join(real) + ' once')
    return names


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f'--bounds {what} {text!r} is not a number: allowed lo:hi with '
                          'numbers lo < hi') from None
    if not math.isfinite(value):
        raise ConfigError(f'--bounds {what} {text!r} is not finite: allowed lo:hi with finite '
                          'numbers lo < hi')
    return value


def parse_bounds(law: Any, params: Sequence[str], text: str) -> tuple[tuple[float, float], ...]:
    """``lo:hi`` per tuned parameter, in order; each inside the field's declared range."""
    parts = [b.strip() for b in text.split(',')]
    if len(parts) != len(params):
        raise ConfigError(f'--bounds {text!r} gives {len(parts)} bound(s) for {len(params)} '
                          f'parameter(s) {",".join(params)}: allowed one lo:hi per parameter')
    out = []
    for p, part in zip(params, parts):
        lo_text, sep, hi_text = part.partition(':')
        if not sep:
            raise ConfigError(f'--bounds {part!r} for {p} is not lo:hi: allowed two numbers '
                              'with a colon, e.g. 0.5:50')
        lo, hi = _number(lo_text, f'lo of {p}'), _number(hi_text, f'hi of {p}')
        if not lo < hi:
            raise ConfigError(f'--bounds {part!r} for {p}: allowed lo < hi')
        hint, spec = field_spec(law.config, p)
        for bound in (lo, hi):
            try:
                check_value(f'controller.{law.name}.{p}', hint, spec, bound)
            except ConfigError as exc:
                raise ConfigError(f'--bounds {part!r}: {exc}') from None
        out.append((lo, hi))
    return tuple(out)


def _parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog=PROG,
        description='Tune a law\'s parameters by differential evolution on the nonlinear '
                    'closed loop, many dispersed draws per candidate (docs/tuning.md).')
    parser.add_argument('--law', required=True,
                        help='controller spec: a registered law or module.path:NAME')
    parser.add_argument('--params', required=True,
                        help='comma-separated real-valued parameters of the law, e.g. '
                             'lambda_ps,k_radps2')
    parser.add_argument('--bounds', required=True,
                        help='lo:hi per parameter, comma-separated, inside each parameter\'s '
                             'declared range (negative: --bounds=-1:1)')
    parser.add_argument('--out', required=True, help='result YAML (overwritten)')
    parser.add_argument('--scenario', default='disturbed', help='base scenario (name or path; '
                        'default disturbed)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='scenario override (repeatable), e.g. controller.adrc.gains=constant')
    parser.add_argument('--dispersion', default='paper',
                        help='dispersion of the draws (name or path; default paper)')
    parser.add_argument('--draws', type=int, default=O.DRAWS,
                        help=f'dispersed runs per candidate (default {O.DRAWS})')
    parser.add_argument('--seed', type=int, default=1,
                        help='seed of the draws and of the optimiser (default 1)')
    parser.add_argument('--maxiter', type=int, default=O.MAXITER,
                        help=f'generations (default {O.MAXITER})')
    parser.add_argument('--popsize', type=int, default=O.POPSIZE,
                        help=f'population members per parameter (default {O.POPSIZE})')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return parser


def _problem(args: Any) -> O.Problem:
    """The validated problem of the command line (raises ConfigError, one line)."""
    from hsv_bringup.scenario import Scenario, scenario_mapping
    from hsv_controller.registry import get_law
    from hsv_studies.chunks import Plan, loop_params
    from hsv_studies.dispersion import load_dispersion

    law = get_law(args.law)                    # LawError (a ConfigError): one line
    params = parse_params(law, args.params)
    bounds = parse_bounds(law, params, args.bounds)
    for name, v, lo in (('--draws', args.draws, 1), ('--maxiter', args.maxiter, 1),
                        ('--popsize', args.popsize, 1), ('--seed', args.seed, 0)):
        if v < lo or v >= 2 ** 63:
            raise ConfigError(f'{name} {v} is not allowed: allowed a whole number >= {lo}')
    out = Path(args.out)
    if out.is_dir() or not out.parent.is_dir():
        raise ConfigError(f'--out {args.out} is not allowed: allowed a file in an existing '
                          'directory')
    data, where = scenario_mapping(args.scenario, args.set)
    disp = load_dispersion(args.dispersion, Scenario)
    plan = Plan(data, where, disp.to_mapping(), (args.law,), args.draws, args.seed, 0.5)
    _ = plan.base
    problem = O.make_problem(plan, law, params, bounds, args.draws)
    middle = [(lo + hi) / 2 for lo, hi in bounds]
    try:
        loop_params(plan, {**problem.draws[0], **O.candidate_values(problem, middle)}, args.law)
    except ValueError as exc:                  # e.g. a drawn vehicle without trim
        raise ConfigError(f'draw 0 of {disp.name} with the bounds\' midpoint: {exc}') from None
    return problem


def law_config(problem: O.Problem, x: Sequence[float] | None) -> Any:
    """The law's configuration of the scenario with candidate ``x`` set (None: as given)."""
    from hsv_bringup.scenario import scenario_of
    values = None if x is None else O.candidate_values(problem, x)
    s = scenario_of(problem.plan.scenario, problem.plan.scenario_source, values)
    return s.controller.get(problem.law.name)


def result_mapping(problem: O.Problem, found: O.Search, popsize: int, start: dict[str, Any],
                   best: dict[str, Any], command: str, date: str) -> dict[str, Any]:
    """The result file's content (see the module docstring)."""
    cfg = law_config(problem, found.x)
    plan = problem.plan
    return {
        'law': problem.law.name, 'spec': problem.spec,
        'tuned': O.candidate_values(problem, found.x),
        'config': flatten(cfg, f'controller.{problem.law.name}.'),
        'objective': {
            'definition': 'mean over draws of J_run = rms_err_deg + sat_weight_deg * sat_duty'
                          ' + fin_rate_weight_s * fin_tv_deg / duration_s; a failed run '
                          'scores breakdown_deg * (2 - done / samples) (hsv_studies.'
                          'tune_objective)',
            'sat_weight_deg': O.SAT_WEIGHT_DEG, 'fin_rate_weight_s': O.FIN_RATE_WEIGHT_S,
            'breakdown_deg': O.BREAKDOWN_DEG, 'start': start, 'tuned': best},
        'bounds': {k: list(b) for k, b in zip(problem.keys, problem.bounds)},
        'draws': {'scenario': plan.scenario_source, 'dispersion': plan.dispersion.get('name'),
                  'seed': plan.seed, 'draws': len(problem.draws),
                  'rule': 'runs 0..draws-1 of the dispersion with this seed (as a campaign)'},
        'optimizer': {'method': 'scipy.optimize.differential_evolution', 'rng': plan.seed,
                      'maxiter': found.generations, 'popsize': popsize, 'tol': 0.0,
                      'polish': False, 'updating': 'deferred', 'vectorized': True,
                      'workers': 1, 'init': 'latinhypercube', 'candidates': found.candidates,
                      'runs': found.runs},
        'command': command, 'date': date, 'elapsed_s': round(found.wall_s, 1),
    }


def write_result(path: Path, mapping: dict[str, Any]) -> None:
    """The YAML, written whole or not at all (a temporary file renamed)."""
    import yaml
    header = (f'# {PROG} result: {mapping["law"]} parameters tuned by differential evolution on '
              'the nonlinear closed loop\n'
              f'# (docs/tuning.md). Made by: {mapping["command"]}\n')
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(header + yaml.safe_dump(mapping, sort_keys=False, width=100),
                   encoding='utf-8')
    os.replace(tmp, path)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        problem = _problem(args)
    except ConfigError as exc:
        return command_error(PROG, exc)
    say = (lambda _m: None) if args.quiet else (lambda m: print(m, flush=True))
    keys = problem.keys
    start_cfg = law_config(problem, None)
    x_start = [float(getattr(start_cfg, p)) for p in problem.params]
    start = O.summary(problem, x_start)
    say(f'{PROG}: {problem.law.name}, {len(keys)} parameter(s), {len(problem.draws)} draws of '
        f'{problem.plan.parsed.name} on {problem.plan.base.name}; start objective '
        f'{start["objective"]:.6g}')
    found = O.search(problem, args.seed, args.maxiter, args.popsize, say)
    best = O.summary(problem, found.x)
    date = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')
    mapping = result_mapping(problem, found, args.popsize, start, best,
                             shlex.join([PROG, *argv]), date)
    write_result(Path(args.out), mapping)
    for k, v in mapping['tuned'].items():
        say(f'{k} = {v!r}')
    print(f'objective {start["objective"]:.6g} -> {best["objective"]:.6g} (RMS e '
          f'{start["rms_err_deg"]:.5g} -> {best["rms_err_deg"]:.5g} deg), {found.runs} runs in '
          f'{found.wall_s:.1f} s; wrote {args.out}')
    return 0


cli = console_entry(main)     # the console script; a closed pipe ends it quietly (status)

if __name__ == '__main__':
    cli()
