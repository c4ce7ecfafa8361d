"""Where a campaign's external runs go (ROS-free: every node-graph run is its own process).

Each run of NAME on draw k is ``python -m hsv_bringup.external_run runs/<NAME>/<k>`` (the draw's
scenario written there first), which reserves a ROS domain of its own in the machine's shared
pool (:func:`hsv_bringup.rosenv.allocate_domain_id`: the flocks that hsv-run, the tests and
``scripts/ros_env.sh`` take, so parallel graphs never share a domain with each other or with
anything else on the machine) and writes its outcome to ``external.json``:

* on this machine (:func:`run_local`): up to ``--graph-jobs`` runs at once, each process in a
  session of its own, output in ``runs/<NAME>/<k>/run.log``; on Ctrl-C each running one gets
  SIGINT and stops its graph (every node and your node's process group), then SIGKILL after
  STOP_WAIT_S; a run process whose campaign dies gets SIGTERM (PR_SET_PDEATHSIG);
* on Dask workers (:func:`run_dask`, ``--scheduler``): each run a task that runs the same
  process in a temporary directory of the worker (its domains are the worker machine's) and
  returns the run directory's files, written to ``runs/<NAME>/<k>/`` here.

A run directory without ``external.json`` (interrupted) is removed and run again by
``--resume``; a failed run is a result (its row says why) and is kept.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hsv_bringup.external_run import RESULT_FILE, SCENARIO_FILE, read_result
from hsv_msgs_py.config import ConfigError
from hsv_msgs_py.status import EXIT_INTERRUPTED, one_line
from hsv_studies.campaign_plan import CampaignError
from hsv_studies.chunks import Plan, run_scenario
from hsv_studies.external import RUNS_DIR, TIMING_FILE, External, missing, run_dir

RUN_MODULE = 'hsv_bringup.external_run'
RUN_LOG = 'run.log'
POLL_S = 0.1
# An interrupted run process stops its graph: each node and your node's group SIGINT, SIGTERM,
# SIGKILL (at most 5 + 3 + 2 s, hsv_bringup.supervisor), then it exits; beyond that it is killed.
STOP_WAIT_S = 20.0
_PR_SET_PDEATHSIG = 1


def run_argv(run_path: Path, e: External, args: argparse.Namespace) -> list[str]:
    argv = [sys.executable, '-m', RUN_MODULE, str(run_path), '--command', e.command,
            '--name', e.name]
    for option, value in (('--ready-timeout', args.ready_timeout),
                          ('--run-timeout', args.run_timeout)):
        if value is not None:
            argv += [option, repr(float(value))]
    return argv


def scenario_yaml(plan: Plan, k: int) -> str | Exception:
    """The resolved scenario of draw k (the plan's draw: the one every law flies), or why the
    draw gives none."""
    try:
        return run_scenario(plan, plan.parsed.draw(plan.seed, k)).to_yaml()
    except (ConfigError, ValueError) as exc:
        return exc


def fresh_dir(out: Path, name: str, k: int) -> Path:
    d = run_dir(out, name, k)
    if d.exists():                       # an interrupted attempt: it holds no result
        shutil.rmtree(d)
    d.mkdir(parents=True)
    return d


def write_invalid(d: Path, e: External, exc: Exception) -> None:
    (d / RESULT_FILE).write_text(json.dumps(
        {'outcome': 'invalid', 'reason': one_line(exc), 'controller': e.name,
         'command': e.command}, indent=2) + '\n')


def _run_failed(d: Path, e: External, k: int, code: int) -> None:
    """A run process that wrote no result: interrupted (KeyboardInterrupt) or an error."""
    if code == EXIT_INTERRUPTED or code == -signal.SIGINT:
        raise KeyboardInterrupt
    try:
        last = (d / RUN_LOG).read_text(errors='replace').strip().splitlines()[-1]
    except (OSError, IndexError):
        last = 'no output'
    raise CampaignError(f'the node-graph run of {e.name} on draw {k} wrote no result '
                        f'(exit {code}): {last} (see {d / RUN_LOG})')


def pool(jobs: list[Any], start: Callable[[Any], Any], done: Callable[[Any], bool],
         finish: Callable[[Any, Any], None], stop: Callable[[list[Any]], None],
         limit: int) -> None:
    """Up to ``limit`` jobs at once: ``start(job)`` gives a handle, ``done(handle)`` says when
    it ended, ``finish(job, handle)`` takes its result; ``stop(handles)`` for those still
    running when anything (Ctrl-C included) ends the loop early."""
    queue, running = list(jobs), {}
    try:
        while queue or running:
            while queue and len(running) < limit:
                job = queue.pop(0)
                running[job] = start(job)
            ended = [job for job, h in running.items() if done(h)]
            for job in ended:
                finish(job, running.pop(job))
            if not ended:
                time.sleep(POLL_S)
    finally:
        if running:
            stop(list(running.values()))


def _pdeathsig_setup() -> Callable[[], None]:
    import ctypes
    libc = ctypes.CDLL('libc.so.6', use_errno=True)   # loaded here, not in the child

    def child() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    return child


def stop_processes(procs: list[subprocess.Popen]) -> None:
    """SIGINT to each run process's group, then SIGKILL to those left after STOP_WAIT_S."""
    live = [p for p in procs if p is not None and p.poll() is None]
    for p in live:
        _killpg(p.pid, signal.SIGINT)
    deadline = time.monotonic() + STOP_WAIT_S
    while any(p.poll() is None for p in live) and time.monotonic() < deadline:
        time.sleep(POLL_S)
    for p in live:
        if p.poll() is None:
            _killpg(p.pid, signal.SIGKILL)
            p.wait()


def _killpg(pid: int, sig: signal.Signals) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def run_local(plan: Plan, out: Path, jobs: list[tuple[External, int]], args: argparse.Namespace,
              on_done: Callable[[External, int], None]) -> None:
    child_setup = _pdeathsig_setup()

    def start(job: tuple[External, int]) -> subprocess.Popen | None:
        e, k = job
        d = fresh_dir(out, e.name, k)
        text = scenario_yaml(plan, k)
        if isinstance(text, Exception):
            write_invalid(d, e, text)
            return None
        (d / SCENARIO_FILE).write_text(text)
        with (d / RUN_LOG).open('wb') as log:
            return subprocess.Popen(run_argv(d, e, args), stdin=subprocess.DEVNULL, stdout=log,
                                    stderr=subprocess.STDOUT, start_new_session=True,
                                    preexec_fn=child_setup)

    def finish(job: tuple[External, int], proc: subprocess.Popen | None) -> None:
        e, k = job
        d = run_dir(out, e.name, k)
        if read_result(d) is None:
            _run_failed(d, e, k, proc.returncode if proc is not None else 1)
        on_done(e, k)

    pool(jobs, start, lambda p: p is None or p.poll() is not None, finish, stop_processes,
         args.graph_jobs or 1)


def remote_run(argv_tail: list[str], text: str, cwd: str) -> dict[str, Any]:
    """A Dask task: one external run in a temporary directory of the worker; returns its exit
    code and its files ({relative path: bytes})."""
    with tempfile.TemporaryDirectory(prefix='hsv-external-') as tmp:
        d = Path(tmp) / 'run'
        d.mkdir()
        (d / SCENARIO_FILE).write_text(text)
        with (d / RUN_LOG).open('wb') as log:
            proc = subprocess.run([sys.executable, '-m', RUN_MODULE, str(d), *argv_tail],
                                  stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                  cwd=cwd if os.path.isdir(cwd) else tmp, start_new_session=True)
        files = {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob('*'))
                 if p.is_file()}
    return {'code': proc.returncode, 'files': files}


def run_dask(plan: Plan, out: Path, jobs: list[tuple[External, int]], args: argparse.Namespace,
             client: Any, on_done: Callable[[External, int], None]) -> None:
    cwd = os.getcwd()

    def start(job: tuple[External, int]) -> Any:
        e, k = job
        text = scenario_yaml(plan, k)
        if isinstance(text, Exception):
            write_invalid(fresh_dir(out, e.name, k), e, text)
            return None
        tail = run_argv(Path('.'), e, args)[4:]          # after: python -m MODULE RUN_DIR
        return client.submit(remote_run, tail, text, cwd, pure=False)

    def finish(job: tuple[External, int], fut: Any) -> None:
        e, k = job
        if fut is not None:
            try:
                res = fut.result()
            except Exception as exc:             # the task itself failed on the worker
                raise CampaignError(f'the Dask task of {e.name} on draw {k} failed: '
                                    f'{one_line(exc)}') from None
            d = fresh_dir(out, e.name, k)
            for rel, data in res['files'].items():
                (d / rel).parent.mkdir(parents=True, exist_ok=True)
                (d / rel).write_bytes(data)
            if read_result(d) is None:
                _run_failed(d, e, k, res['code'])
        on_done(e, k)

    pool(jobs, start, lambda f: f is None or f.done(), finish,
         lambda futs: client.cancel([f for f in futs if f is not None]),
         args.graph_jobs or len(jobs))


def execute(plan: Plan, out: Path, externals: tuple[External, ...], args: argparse.Namespace,
            client: Any = None) -> None:
    """Every external run the campaign is missing, on the Dask cluster of ``client`` or here;
    one line per finished run; ``runs/timing.json`` (runs per minute). KeyboardInterrupt
    propagates once the running ones have stopped (their directories are re-run by
    ``--resume``)."""
    by_name = {e.name: e for e in externals}
    jobs = [(by_name[name], k) for name, k in missing(plan, externals, out)]
    if not jobs:
        return
    total, t0 = len(jobs), time.perf_counter()
    count = [0]

    def on_done(e: External, k: int) -> None:
        count[0] += 1
        res = read_result(run_dir(out, e.name, k)) or {}
        rate = 60.0 * count[0] / max(time.perf_counter() - t0, 1e-9)
        what = 'complete' if res.get('outcome') == 'complete' else \
            f'FAILED: {res.get("reason", "?")}'
        if not args.quiet:
            print(f'hsv-campaign: external {e.name} draw {k}: {what} ({count[0]}/{total}, '
                  f'{rate:.1f} runs/min)', file=sys.stderr, flush=True)

    if client is not None:
        run_dask(plan, out, jobs, args, client, on_done)
        executor = f'Dask {args.scheduler}'
    else:
        run_local(plan, out, jobs, args, on_done)
        executor = f'this machine, {args.graph_jobs or 1} graph(s) at once'
    wall_s = time.perf_counter() - t0
    (out / RUNS_DIR / TIMING_FILE).write_text(json.dumps(
        {'runs': total, 'wall_s': wall_s, 'runs_per_min': 60.0 * total / wall_s,
         'graph_jobs': args.graph_jobs, 'executor': executor}, indent=2) + '\n')
