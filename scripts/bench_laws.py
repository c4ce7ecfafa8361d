"""Sections ``laws`` and ``interface`` of scripts/bench.py: prints numbers, asserts nothing.

``laws``: the compiled loop kernel alone (run_loop, no trace, as bench.py's loop section) in µs
a step for each shipped law and for ``pd_example``, the example package examples/pd_law
installed outside the repository the way a user installs it (``pip install --no-deps
--no-build-isolation --target DIR``, then DIR on the Python path); same scenario, same steps,
the laws measured round-robin, each one's ratio to backstepping taken within a round.

``interface``: what the law interface costs against the hard-wired loop it replaced (commit
:data:`HARDWIRED_COMMIT`, checked out as a detached ``git worktree`` in a temporary directory
and removed afterwards). The same campaign (scenario, dispersion, seed, draws, the laws
backstepping and adrc, threads) runs with the old code and with the current code, alternating,
each in a child python (the old one with PYTHONPATH = the worktree's ``src/<pkg>`` directories
first, checked through ``hsv_bringup.__file__``); then the loop kernel's µs a step old against
new, in children alike. The warm-up runs (the worktree compiles its own numba kernels the first
time) are not timed. Whether the two runs.csv hold the same values is printed. A ratio "same
round" pairs the two figures measured back to back; the interface's cost is 1 − the median of
those ratios.

Beside each wall-clock figure the CPU time is given (the kernel's thread; the campaign command's
user + system): on a shared machine it leaves out the time other processes held the cores.

Run as a script this file is the kernel probe those children run (one JSON line)::

    python scripts/bench_laws.py --probe backstepping,adrc --rounds 1
"""
from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
HARDWIRED_COMMIT = '086e2df'   # the hard-wired loop: the parent of the law interface's commit
SCENARIO = 'disturbed'         # bench.py's LOOP_SCENARIO (the campaigns' default scenario)
DISPERSION = 'paper'
SEED = 1
LAWS = ('backstepping', 'adrc', 'sliding_mode', 'pd_example')
CAMPAIGN_LAWS = ('backstepping', 'adrc')       # the laws the hard-wired loop has
KERNEL_CALLS = 10              # run_loop calls a figure (one call is ~7 ms: too short alone)
PD_PACKAGE = REPO / 'examples' / 'pd_law'
INTERFACE_TARGET = 0.05        # issue 19: the interface costs at most 5 % of the throughput
WORST_CASE_RUNS = 100          # the campaign whose worst draws seed the search (DE, 25 gens)
LARGE_RUNS = 5000              # 10 000 paired loops: the new code only, once
PER_CORE_TARGET = 0.9          # issue 20: campaign loops/s >= 0.9 of run_loop's x cores
KERNEL_TARGET = 0.64           # issue 20: loop kernel µs a step <= 0.64 of today's main
WALL_TARGET = 0.4              # issue 20: 2000 paired loops in <= 0.4 of today's wall time
PROBE_PREFIX = 'PROBE '


def kernel_us(specs: list[str], rounds: int, calls: int = KERNEL_CALLS) -> dict:
    """The loop kernel's µs a step of each law of ``specs`` on :data:`SCENARIO`, ``rounds``
    figures each (round-robin, each the mean of ``calls`` runs after an untimed warm one), and
    each law's status and samples done. Only API that the hard-wired loop has too."""
    import numpy as np

    import hsv_bringup
    from hsv_bringup import loop as L
    from hsv_bringup.scenario import load_scenario, node_configs

    s = load_scenario(SCENARIO)
    lps = {}
    for spec in specs:
        c = node_configs(s, spec)
        lps[spec] = L.compile_loop(c.plant, c.reference, c.eso, c.controller)
    no_env, no_tr = np.zeros(0), np.zeros((0, L.N_TRACE))
    done = {}
    for spec, lp in lps.items():                     # warm: compile or cache load
        ls, status = L.run_loop(lp, *_start(L, lp), lp.final_step, no_tr, no_env, 1)
        done[spec] = {'status': int(status), 'samples': int(ls.next_k),
                      'steps': int(lp.final_step) + 1}
    us = {spec: [] for spec in specs}
    cpu = {spec: [] for spec in specs}
    for _ in range(rounds):
        for spec, lp in lps.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            for _ in range(calls):
                L.run_loop(lp, *_start(L, lp), lp.final_step, no_tr, no_env, 1)
            per = 1e6 / (calls * (lp.final_step + 1))
            us[spec].append(per * (time.perf_counter() - t0))
            cpu[spec].append(per * (time.thread_time() - c0))
    return {'us': us, 'cpu_us': cpu, 'done': done, 'file': hsv_bringup.__file__}


def _start(L, lp) -> tuple:
    """run_loop's first arguments: (state, law arrays), or the hard-wired loop's (state,)."""
    return (L.loop_init(lp), L.law_work(lp)) if hasattr(L, 'law_work') else (L.loop_init(lp),)


def _stats(xs: list[float]) -> str:
    from bench import stats
    return stats(xs)


def _say(text: str = '') -> None:
    print(text, flush=True)


def _run(cmd: list[str], **kw) -> str:
    """``cmd``'s stdout; RuntimeError with the end of its stderr if it fails."""
    proc = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if proc.returncode != 0:
        tail = ' | '.join(proc.stderr.strip().splitlines()[-3:])
        raise RuntimeError(f'{" ".join(cmd[:4])} ... exit {proc.returncode}: {tail}')
    return proc.stdout


# -- laws -------------------------------------------------------------------------------------
def install_pd_law(target: Path) -> None:
    """examples/pd_law installed into ``target`` as a user does (from a copy of the package,
    so that the build leaves nothing in the repository)."""
    src = target.parent / 'pd_law_src'
    shutil.copytree(PD_PACKAGE, src, ignore=shutil.ignore_patterns(
        '__pycache__', 'build', '*.egg-info'))
    _run([sys.executable, '-m', 'pip', 'install', '--quiet', '--no-deps',
          '--no-build-isolation', '--target', str(target), str(src)])


def laws_section(n: int) -> None:
    tmp = Path(tempfile.mkdtemp(prefix='hsv-bench-laws-'))
    target = tmp / 'site'
    specs = list(LAWS)
    try:
        if PD_PACKAGE.is_dir():
            install_pd_law(target)
            sys.path.insert(0, str(target))
        else:
            specs.remove('pd_example')
        got = kernel_us(specs, n)
        if 'pd_example' in specs:
            from hsv_controller.registry import get_law
            pd_file = Path(sys.modules[get_law('pd_example').step.py_func.__module__].__file__)
            where = ('pip --target, a temporary directory outside the repo'
                     if pd_file.resolve().is_relative_to(target.resolve()) else
                     f'NOT the --target install: {pd_file}')
    finally:
        if str(target) in sys.path:
            sys.path.remove(str(target))
        shutil.rmtree(tmp, ignore_errors=True)
    us, cpu, done = got['us'], got['cpu_us'], got['done']
    steps = done[specs[0]]['steps']
    _say(f'\n## laws: the loop kernel alone (run_loop, no trace), {SCENARIO} scenario, {steps} '
         f'samples, each figure {KERNEL_CALLS} runs, the laws round-robin')
    if 'pd_example' not in specs:
        _say(f'  pd_example: {PD_PACKAGE.relative_to(REPO)} not found, not measured')
    _say("  (wall µs/step, then the thread's CPU µs/step: the CPU figure does not count the "
         'time another process had the core)')
    base, base_cpu = us['backstepping'], cpu['backstepping']
    for spec in specs:
        d = done[spec]
        ok = '' if d['status'] == 0 and d['samples'] == d['steps'] else \
            f'   (stopped: status {d["status"]} at sample {d["samples"]} of {d["steps"]})'
        loaded = f'   (loaded from {where})' if spec == 'pd_example' else ''
        _say(f'  {spec:<14} {_stats(us[spec])} µs/step, CPU {_stats(cpu[spec])} µs/step; ratio '
             f'to backstepping (same round) {_stats([a / b for a, b in zip(us[spec], base)])}, '
             f'CPU {_stats([a / b for a, b in zip(cpu[spec], base_cpu)])}{ok}{loaded}')


# -- interface --------------------------------------------------------------------------------
def old_env(tree: Path) -> dict[str, str]:
    """The environment of a child that imports the hard-wired loop's packages (the worktree's
    src/<pkg> first on the path; the venv's editable finders come after the path)."""
    dirs = [str(p) for p in sorted((tree / 'src').iterdir()) if (p / p.name).is_dir()]
    rest = os.environ.get('PYTHONPATH', '')
    return dict(os.environ, PYTHONPATH=os.pathsep.join(dirs + ([rest] if rest else [])))


def check_code(env: dict[str, str], tree: Path, old: bool) -> None:
    """SystemExit unless a child with ``env`` imports the packages of the worktree (old) or
    of this repository (new)."""
    probe = ('import hsv_bringup, hsv_controller, hsv_studies, hsv_msgs_py; '
             'print(hsv_bringup.__file__, hsv_controller.__file__, hsv_studies.__file__, '
             'hsv_msgs_py.__file__)')
    files = _run([sys.executable, '-c', probe], env=env, cwd=tree.parent).split()
    root = tree if old else REPO / 'src'
    wrong = [f for f in files if not Path(f).resolve().is_relative_to(root.resolve())]
    if wrong:
        raise SystemExit(f'bench_laws.py: error: the {"old" if old else "new"} code imports '
                         f'{wrong[0]}, not a file under {root}')


def campaign(env: dict[str, str], out: Path, runs: int, threads: int,
             extra: tuple[str, ...] = ()) -> dict[str, float]:
    """One campaign command: its whole wall time, the engine's (summary.json timing), the CPU
    time (user + system) of the command, and with ``--worst-case`` in ``extra`` each law's
    search wall time (``worst_<law>_s``)."""
    cmd = [sys.executable, '-m', 'hsv_studies.campaign', '--scenario', SCENARIO,
           '--dispersion', DISPERSION, '--seed', str(SEED), '--runs', str(runs),
           '--controller', ','.join(CAMPAIGN_LAWS), '--threads', str(threads), '--quiet',
           '--no-figures', '--out', str(out), *extra]
    r0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    _run(cmd, env=env, cwd=out.parent)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    summary = json.loads((out / 'summary.json').read_text())
    timing = summary['timing']
    got = {'wall_s': wall, 'engine_s': timing['wall_s'], 'loops': timing['loops'],
           'cpu_s': r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime}
    for law, wc in (summary.get('worst_case') or {}).items():
        got[f'worst_{law}_s'] = wc['wall_s']
        got[f'worst_{law}_runs'] = wc['evaluations']
    return got


def probe(env: dict[str, str], cwd: Path, rounds: int = 1) -> dict:
    """:func:`kernel_us` of the campaign's laws in a child python with ``env``."""
    out = _run([sys.executable, str(Path(__file__).resolve()), '--probe',
                ','.join(CAMPAIGN_LAWS), '--rounds', str(rounds)], env=env, cwd=cwd)
    line = next(ln for ln in out.splitlines() if ln.startswith(PROBE_PREFIX))
    return json.loads(line[len(PROBE_PREFIX):])


def same_values(old_csv: Path, new_csv: Path) -> str:
    """Whether the two runs.csv hold the same text in every column they share."""
    def rows(p: Path) -> tuple[list[str], list[dict[str, str]]]:
        with open(p, newline='') as f:
            r = csv.DictReader(f)
            return list(r.fieldnames or []), list(r)
    (ho, ro), (hn, rn) = rows(old_csv), rows(new_csv)
    common = [c for c in ho if c in hn]
    extra = ([f'only old: {", ".join(c for c in ho if c not in hn)}'] if set(ho) - set(hn)
             else []) + ([f'only new: {", ".join(c for c in hn if c not in ho)}']
                         if set(hn) - set(ho) else [])
    if len(ro) != len(rn):
        return f'NOT equal: {len(ro)} rows old against {len(rn)} new'
    differ = {c: sum(a[c] != b[c] for a, b in zip(ro, rn)) for c in common}
    differ = {c: k for c, k in differ.items() if k}
    head = (f'{len(ro)} rows x {len(common)} shared columns '
            f'({"; ".join(extra) if extra else "same header"}): ')
    if not differ:
        return head + 'every value equal (text of the CSV, full precision)'
    return head + 'NOT equal: ' + ', '.join(f'{c} in {k} rows' for c, k in differ.items())


def interface_section(n: int) -> None:
    import numba
    from bench import CAMPAIGN_RUNS
    threads = numba.config.NUMBA_NUM_THREADS
    runs = CAMPAIGN_RUNS
    tmp = Path(tempfile.mkdtemp(prefix='hsv-bench-interface-'))
    tree = tmp / 'hardwired'
    git = ['git', '-C', str(REPO)]
    try:
        subprocess.run([*git, 'worktree', 'add', '--detach', str(tree), HARDWIRED_COMMIT],
                       check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        err = getattr(exc, 'stderr', b'') or b''
        _say(f'\n## interface: skipped: no git worktree of {HARDWIRED_COMMIT} '
             f'({err.decode(errors="replace").strip() or exc})')
        shutil.rmtree(tmp, ignore_errors=True)
        return
    try:
        envs = {'old': old_env(tree), 'new': dict(os.environ)}
        for name, env in envs.items():
            check_code(env, tree, name == 'old')
        t0 = time.perf_counter()
        for name, env in envs.items():              # warm: the worktree's first compile
            campaign(env, tmp / f'warm-{name}', runs, threads)
            probe(env, tmp)
        warm_s = time.perf_counter() - t0
        camp: dict[str, list[dict[str, float]]] = {'old': [], 'new': []}
        kern: dict[str, dict[str, dict[str, list[float]]]] = {
            k: {m: {law: [] for law in CAMPAIGN_LAWS} for m in ('us', 'cpu_us')} for k in envs}
        for i in range(n):
            order = ('old', 'new') if i % 2 == 0 else ('new', 'old')
            for name in order:
                out = tmp / f'{name}-{i}'
                camp[name].append(campaign(envs[name], out, runs, threads))
                if i < n - 1:
                    shutil.rmtree(out)               # the last round's tables are compared
            for name in order:
                got = probe(envs[name], tmp)
                for m, law in itertools.product(('us', 'cpu_us'), CAMPAIGN_LAWS):
                    kern[name][m][law].extend(got[m][law])
        equal = same_values(tmp / f'old-{n - 1}' / 'runs.csv', tmp / f'new-{n - 1}' / 'runs.csv')
        worst: dict[str, list[dict[str, float]]] = {'old': [], 'new': []}
        for i in range(n):                         # the worst-case search (DE), both codes
            for name in (('old', 'new') if i % 2 == 0 else ('new', 'old')):
                out = tmp / f'worst-{name}-{i}'
                worst[name].append(campaign(envs[name], out, WORST_CASE_RUNS, threads,
                                            ('--worst-case',)))
                shutil.rmtree(out)
        big = campaign(envs['new'], tmp / 'big', LARGE_RUNS, threads)
    finally:
        subprocess.run([*git, 'worktree', 'remove', '--force', str(tree)], capture_output=True)
        subprocess.run([*git, 'worktree', 'prune'], capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    report_interface(runs, threads, warm_s, camp, kern, equal)
    report_speed(threads, camp, kern, worst, big)


def _pair(old: list[float], new: list[float], unit: str) -> tuple[str, float]:
    """'old …, new …; new / old (same round) …' of two lists of figures, and the median of
    the paired ratios."""
    ratios = [b / a for a, b in zip(old, new)]
    return (f'old {_stats(old)} {unit}, new {_stats(new)} {unit}; new / old (same round) '
            f'{_stats(ratios)}', statistics.median(ratios))


def report_interface(runs: int, threads: int, warm_s: float, camp: dict, kern: dict,
                     equal: str) -> None:
    loops = camp['new'][0]['loops']
    _say(f'\n## interface: law interface against the hard-wired loop (commit {HARDWIRED_COMMIT}, '
         f'a git worktree), the same campaign: {SCENARIO}, dispersion {DISPERSION}, seed {SEED}, '
         f'{runs} draws x {",".join(CAMPAIGN_LAWS)} = {loops} loops, --threads {threads}; old and '
         f'new alternating, each in its own python (warm-up, not timed: {warm_s:.0f} s)')
    for w, what in (('wall_s', 'whole command'), ('engine_s', 'engine (summary.json wall_s)')):
        text, ratio = _pair(*([loops / r[w] for r in camp[k]] for k in ('old', 'new')),
                            'loops/s')
        _say(f'  {what:<29} {text}; cost of the interface {100 * (1 - ratio):.1f} % of the '
             f'throughput (target <= {100 * INTERFACE_TARGET:.0f} %)')
    text, ratio = _pair(*([1e3 * r['cpu_s'] / loops for r in camp[k]] for k in ('old', 'new')),
                        'ms/loop')
    _say(f'  {"CPU of the whole command":<29} {text}: {100 * (ratio - 1):.1f} % more CPU a loop')
    for law in CAMPAIGN_LAWS:
        (wall, _), (cpu, _) = (_pair(kern['old'][m][law], kern['new'][m][law], 'µs/step')
                               for m in ('us', 'cpu_us'))
        _say(f'  loop kernel alone, {law:<12} {wall}')
        _say(f'  {"":<31} CPU {cpu}')
    _say(f'  runs.csv old against new (last round): {equal}')


def report_speed(threads: int, camp: dict, kern: dict, worst: dict, big: dict) -> None:
    """Issue 20's figures from the same rounds: the campaign's throughput per core against the
    loop kernel's, the kernel and the 2000-loop campaign against today's main (the worktree:
    the figures of the issue were measured on it), the kernel bound beside each campaign, the
    10 000-loop campaign's scaling and the worst-case search."""
    steps = _scenario_steps()
    loops = camp['new'][0]['loops']

    def kernel_loop_s(name: str, i: int) -> float:     # one loop of the campaign's mix [s]
        return statistics.mean(kern[name]['us'][law][i] for law in CAMPAIGN_LAWS) * 1e-6 * steps
    _say(f'\n## speed (issue 20) against today\'s main ({HARDWIRED_COMMIT}), same rounds, '
         f'{threads} cores')
    for name in ('old', 'new'):
        bound = [loops * kernel_loop_s(name, i) / threads for i in range(len(camp[name]))]
        per_core = [b / r['engine_s'] for b, r in zip(bound, camp[name])]
        per_core_whole = [b / r['wall_s'] for b, r in zip(bound, camp[name])]
        cpu = [statistics.mean(kern[name]['cpu_us'][law][i] for law in CAMPAIGN_LAWS) * 1e-6
               * steps * loops / r['cpu_s'] for i, r in enumerate(camp[name])]
        _say(f'  {name}: {loops} paired loops, engine {_stats([r["engine_s"] for r in camp[name]])}'
             f' s, whole command {_stats([r["wall_s"] for r in camp[name]])} s; kernel bound '
             f'(loops x µs a step x steps / cores) {_stats(bound)} s; campaign loops/s against '
             f'run_loop\'s x {threads} cores: engine {_stats(per_core)}, whole command '
             f'{_stats(per_core_whole)} (target >= {PER_CORE_TARGET:g}); in CPU time (the '
             f'kernel\'s CPU a loop over the whole command\'s, robust to a shared machine) '
             f'{_stats(cpu)}')
    text, _ = _pair([r['wall_s'] for r in camp['old']], [r['wall_s'] for r in camp['new']], 's')
    _say(f'  {loops} paired loops, whole command: {text} (target <= {WALL_TARGET:g})')
    for law in CAMPAIGN_LAWS:
        text, _ = _pair(kern['old']['cpu_us'][law], kern['new']['cpu_us'][law], 'µs/step')
        _say(f'  loop kernel CPU, {law:<12} {text} (target <= {KERNEL_TARGET:g})')
    small = statistics.median(r['engine_s'] for r in camp['new'])
    big_bound = big['loops'] * statistics.mean(
        min(kern['new']['us'][law]) for law in CAMPAIGN_LAWS) * 1e-6 * steps / threads
    _say(f'  new: {big["loops"]} paired loops (once): engine {big["engine_s"]:.1f} s, whole '
         f'{big["wall_s"]:.1f} s; kernel bound {big_bound:.1f} s; engine / ({big["loops"]} / '
         f'{loops} x the {loops}-loop engine median) = '
         f'{big["engine_s"] / (big["loops"] / loops * small):.3f} (1: linear)')
    for law in CAMPAIGN_LAWS:
        key = f'worst_{law}_s'
        text, _ = _pair([r[key] for r in worst['old']], [r[key] for r in worst['new']], 's')
        _say(f'  worst-case search {law} ({worst["new"][0][f"worst_{law}_runs"]} runs, DE): '
             f'{text}')


def _scenario_steps() -> int:
    """Samples of a run of the bench's scenario."""
    from bench import steps_of

    from hsv_bringup.scenario import load_scenario
    return steps_of(load_scenario(SCENARIO))


def main() -> int:
    ap = argparse.ArgumentParser(description='the loop-kernel probe of scripts/bench_laws.py')
    ap.add_argument('--probe', required=True, help='comma-separated law specs')
    ap.add_argument('--rounds', type=int, default=1)
    args = ap.parse_args()
    got = kernel_us(args.probe.split(','), args.rounds)
    print(PROBE_PREFIX + json.dumps(got), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
