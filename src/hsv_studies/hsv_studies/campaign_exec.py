"""Where a campaign's chunks run (ROS-free): in this process over all cores
(:func:`run_embedded`, numba.prange) or as tasks on a Dask distributed cluster
(:func:`connect`, :func:`run_dask`, the plan sent once per worker by
:mod:`hsv_studies.dask_plan`); a chunk's results depend only on its runs, so the table
is the same bit for bit whatever the executor. :func:`execute` runs what a campaign is missing
and keeps each chunk on disk as it arrives (:func:`hsv_studies.campaign_plan.save_chunk`).
"""
from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from hsv_msgs_py.config import ConfigError
from hsv_studies.campaign_plan import CampaignError, save_chunk
from hsv_studies.chunks import (
    Plan,
    chunk_draws,
    chunk_output,
    pipelined,
    prepare,
    run_prepared,
)

# Connecting to the Dask scheduler (its handshake included): long enough for a scheduler started
# just before the campaign (about 2 s of start-up here) or across a cluster's network, short
# enough that a wrong address is said soon (Dask's client default is 30 s).
SCHEDULER_TIMEOUT_S = 5.0


def split(runs: list[int], size: int) -> list[list[int]]:
    return [runs[i:i + size] for i in range(0, len(runs), size)]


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
    """Every chunk in this process, in order, each chunk's loops prepared while the chunk
    before runs on the cores (:func:`hsv_studies.chunks.pipelined`). Ctrl-C is
    KeyboardInterrupt, also when it lands while a compiled kernel calls back into Python
    (numba then raises SystemError "returned a result with an exception set", caused by the
    KeyboardInterrupt)."""
    def prepare_chunk(runs: list[int]) -> tuple:
        draws = chunk_draws(plan, runs)
        return runs, draws, prepare(plan, draws)

    def run_chunk_prepared(item: tuple) -> dict[str, Any]:
        runs, draws, prep = item
        return chunk_output(run_prepared(plan, prep, threads), runs, draws)
    try:
        for res in pipelined(chunks, prepare_chunk, run_chunk_prepared):
            on_result(res)
    except SystemError as exc:
        if caused_by_interrupt(exc):
            raise KeyboardInterrupt from None
        raise


def caused_by_interrupt(exc: BaseException | None) -> bool:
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


def _load_laws(specs: list[str]) -> str:
    """On a worker: '' when every controller spec resolves there, else the one-line reason."""
    from hsv_studies.chunks import resolve_controllers
    try:
        resolve_controllers(specs)
    except Exception as exc:         # the user's module: any failure is one line
        return (str(exc).strip().splitlines() or [type(exc).__name__])[0]
    return ''


def check_workers(client: Any, plan: Plan, scheduler: str) -> None:
    """Every worker of the cluster resolves the plan's controllers as this process does (a
    ``module.path:NAME`` law must be importable on the workers, an entry-point law installed
    there); CampaignError naming the first worker that cannot, before anything is written."""
    answers = client.run(_load_laws, list(plan.controllers))
    bad = sorted((w, why) for w, why in answers.items() if why)
    if bad:
        worker, why = bad[0]
        raise CampaignError(f'--scheduler {scheduler}: worker {worker} cannot load the '
                            f'controllers: {why} (a law must be importable on every worker: '
                            'docs/campaigns.md)')


def run_dask(plan: Plan, chunks: list[list[int]], on_result: Callable[[dict], None],
             client: Any, threads: int | None = 1) -> None:
    """Every chunk as a task on the cluster of ``client`` (:func:`connect`); results saved as
    they complete.

    The plan (its key, a few kB) goes to each worker once, not with each chunk: a worker
    plugin (:class:`hsv_studies.dask_plan.PlanPlugin`) holds it on every worker, a worker that
    joins later included (Dask installs the plugin as it registers, before its first task),
    and each chunk's task carries its run indices and the plugin's name only
    (:func:`hsv_studies.dask_plan.run_chunk_of`; each worker parses the plan once). The tasks
    have no dependency, so Dask places them as any independent task. A worker lost mid-task
    is rescheduled by Dask (the task is pure: same result anywhere). The plugin is removed
    when the campaign ends, stops or is interrupted."""
    from distributed import as_completed

    from hsv_studies.dask_plan import PlanPlugin, run_chunk_of

    plugin = PlanPlugin(plan.key())
    pending: dict[str, Any] = {}             # the chunks not yet saved, by task key
    try:
        try:
            client.register_plugin(plugin)
        except OSError:
            raise                            # the scheduler is lost: as for a chunk
        except Exception as exc:             # a worker cannot unpickle it: another version
            reason = ' '.join(str(exc).split()) or type(exc).__name__
            raise CampaignError(f'a Dask worker cannot take the plan: {reason} (every worker '
                                'must run this version of the project)') from None
        for runs in chunks:
            fut = client.submit(run_chunk_of, plugin.name, runs, threads, pure=False)
            pending[fut.key] = fut
        for fut in as_completed(list(pending.values())):
            try:
                res = fut.result()
            except ConfigError as exc:       # a worker that joined later lacks a law's module
                raise CampaignError(f'a Dask worker cannot run the plan: {exc}') from None
            on_result(res)
            del pending[fut.key]             # saved: the cluster need not keep it (memory
            fut.release()                    # flat in the number of chunks)
    finally:
        client.cancel(list(pending.values()))
        # Best effort: the scheduler may be gone, a worker may lack the plugin (KeyError);
        # neither must hide how the campaign ended.
        with contextlib.suppress(Exception):
            client.unregister_worker_plugin(plugin.name)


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
