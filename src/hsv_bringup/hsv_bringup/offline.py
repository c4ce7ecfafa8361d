"""Offline closed loop: the whole run in one process, on the compiled loop
(:mod:`hsv_bringup.loop`).

The same kernels the nodes call, in the loop's causal order, from the same node
configurations (:func:`hsv_bringup.scenario.node_configs`); the run's trace is written to a run
bag with the same serialized messages the node graph records (a test shows the bags equal), and
the report is computed from the arrays the run already holds.

``hsv-simulate --controller backstepping --scenario disturbed --out runs/x``
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml

from hsv_bag.runbag import PARAMS_KEY, RUN_KEY, SCENARIO_KEY, EncodedRows, RunBagWriter, RunData
from hsv_bringup import loop as L
from hsv_bringup.metrics import Metrics, metrics_from_acc
from hsv_bringup.scenario import Scenario, loop_nodes, node_configs, parameters_yaml, run_info
from hsv_controller.core import describe_law, internals_fields
from hsv_controller.registry import get_law
from hsv_msgs_py import topics as T
from hsv_msgs_py.config import ConfigError
from hsv_msgs_py.status import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    ArgumentParser,
    command_error,
    console_entry,
)
from hsv_plant.dynamics import status_message

SEGMENT_SAMPLES = 100_000        # the loop runs in segments: progress and Ctrl-C between them


class LoopFailure(ValueError):
    """The run stopped before its end (the plant left its model, a non-finite value)."""


@dataclasses.dataclass(frozen=True)
class OfflineRun:
    """What an offline run produced."""

    scenario: Scenario
    controller: str
    law: str
    info: dict
    t_ns: np.ndarray                 # stamps of the samples done
    trace: np.ndarray                # (samples, N_TRACE) the loop's values, columns TRACE_COLUMNS
    metrics: Metrics
    failure: str | None              # why the run stopped early, or None
    internals: tuple[str, ...] = ()  # the internals' names (columns after L.N_TRACE)

    @property
    def samples(self) -> int:
        return len(self.t_ns)


def _loop_failure(status: int, t_last_s: float, law: str = '', t_fail_s: float = 0.0) -> str:
    """One line: where the loop stopped (after its last complete sample) and why."""
    if status == L.STATUS_LAW_NONFINITE:
        return (f'the loop stopped after t = {t_last_s:.2f} s: law {law} returned a non-finite '
                f'fin command at t = {t_fail_s:.2f} s')
    if status >> L.ESO_STATUS_SHIFT:
        return f'the loop stopped after t = {t_last_s:.2f} s: eso: a non-finite input'
    return f'the loop stopped after t = {t_last_s:.2f} s: ' + status_message(status, 'state')


def run_trace(scenario: Scenario, controller: str,
              progress: Callable[[float], None] | None = None) -> OfflineRun:
    """The compiled closed loop over the whole scenario; returns its trace and metrics."""
    get_law(controller)                       # LawError: an unknown law, 'none' included
    cfgs = node_configs(scenario, controller)
    lp = L.compile_run(cfgs)
    trace = L.new_trace(lp)
    no_env = np.zeros(0)
    ls, work = L.loop_init(lp), L.law_work(lp)
    status = L.STATUS_OK
    while ls.next_k <= lp.final_step:
        ls, status = L.run_loop(lp, ls, work, ls.next_k + SEGMENT_SAMPLES - 1, trace, no_env,
                                1)
        if status != L.STATUS_OK:
            break
        if progress is not None:
            progress(T.seconds((ls.next_k - 1) * lp.sample_time_ns))
    done = ls.acc.n                  # samples whose row is complete
    t_ns = np.arange(done, dtype=np.int64) * lp.sample_time_ns
    failure = None if status == L.STATUS_OK else _loop_failure(status, T.seconds(
        max(done - 1, 0) * lp.sample_time_ns), get_law(controller).name,
        T.seconds(done * lp.sample_time_ns))
    law = describe_law(cfgs.controller)
    info = run_info(scenario, controller, 'offline', law, cfgs.initial_pitch_rad)
    metrics = metrics_from_acc(ls.acc, T.seconds(lp.sample_time_ns), failure is not None)
    return OfflineRun(scenario, controller, law, info, t_ns, trace[:done], metrics, failure,
                      internals_fields(cfgs.controller))


def bag_messages(run: OfflineRun) -> list[tuple[str, EncodedRows]]:
    """Every sample's serialized messages, per topic in the contract's order (encoded block
    by block as the bag writer asks for them)."""
    t, tr = run.t_ns, run.trace
    fields = run.internals
    cols = {T.MEASURED.name: (L.TR_MEASURED, len(L.MEASURED_COLUMNS), T.MEASURED_CODEC),
            T.TRUE_STATE.name: (L.TR_TRUE, len(L.TRUE_STATE_COLUMNS), T.TRUE_STATE_CODEC),
            T.REFERENCE.name: (L.TR_REFERENCE, 3, T.REFERENCE_CODEC),
            T.ESTIMATE.name: (L.TR_ESTIMATE, len(L.ESTIMATE_COLUMNS), T.ESTIMATE_CODEC),
            T.FIN_CMD.name: (L.TR_FIN_CMD, 1, T.FIN_CMD_CODEC),
            T.INTERNALS.name: (L.TR_INTERNALS, len(fields), T.internals_codec(fields))}
    out = []
    for topic in T.RECORDED:
        if topic is T.CLOCK:
            out.append((topic.name, EncodedRows(len(t), T.CLOCK_CODEC.layout.size,
                                                lambda a, b: T.CLOCK_CODEC.encode_many(t[a:b]))))
            continue
        first, k, codec = cols[topic.name]
        out.append((topic.name, EncodedRows(
            len(t), codec.layout.size,
            lambda a, b, c=codec, f=first, k=k: c.encode_many(t[a:b], tr[a:b, f:f + k]))))
    return out


def custom_data(run: OfflineRun) -> dict[str, str]:
    info = dict(run.info, outcome='complete' if run.failure is None else f'failed: {run.failure}',
                outside_fit_box=list(run.metrics.outside_fit_box))
    return {SCENARIO_KEY: run.scenario.to_yaml(), RUN_KEY: yaml.safe_dump(info, sort_keys=False),
            PARAMS_KEY: parameters_yaml(loop_nodes(node_configs(run.scenario, run.controller)))}


def write_bag(run: OfflineRun, bag_path: Path | str) -> Path:
    """The run bag of an offline run (closed, readable)."""
    with RunBagWriter(bag_path, custom_data(run)) as bag:
        bag.write_run(run.t_ns, bag_messages(run))
    return Path(bag_path)


def run_data(run: OfflineRun) -> RunData:
    """The run as :class:`~hsv_bag.runbag.RunData`, from its arrays (no bag read)."""
    tr = run.trace

    def cols(first: int, names) -> dict[str, np.ndarray]:
        return {n: tr[:, first + i] for i, n in enumerate(names)}

    meas = tr[:, L.TR_MEASURED:L.TR_MEASURED + 4]
    fields = run.internals
    n = run.samples
    counts = {t.name: n for t in T.RECORDED}
    counts['sample_time_ns'] = int(run.t_ns[1] - run.t_ns[0]) if n > 1 else 0
    return RunData(
        path=None, custom_data=custom_data(run), t_s=T.seconds(run.t_ns),
        reference=cols(L.TR_REFERENCE, L.REFERENCE_COLUMNS),
        measured={'pitch_rad': meas[:, 0], 'fin_applied_rad': meas[:, 1],
                  'pitch_rate_radps': meas[:, 2], 'fin_rate_radps': meas[:, 3]},
        true_state=cols(L.TR_TRUE, L.TRUE_STATE_COLUMNS),
        estimate=cols(L.TR_ESTIMATE, L.ESTIMATE_COLUMNS), fin_cmd_rad=tr[:, L.TR_FIN_CMD],
        internals=cols(L.TR_INTERNALS, fields), counts=counts,
        topics=tuple(t.name for t in T.RECORDED))


def simulate(scenario: Scenario, controller: str, bag_path: Path | str | None,
             progress: Callable[[float], None] | None = None) -> OfflineRun:
    """Run the closed loop for the whole scenario and write its run bag (``None``: no bag).

    A run that stops early (the plant left its model) still writes its bag up to the last
    complete sample and then raises :class:`LoopFailure`."""
    run = run_trace(scenario, controller, progress)
    if bag_path is not None:
        write_bag(run, bag_path)
    if run.failure is not None:
        t_end = T.seconds(int(run.t_ns[-1])) if run.samples else 0.0
        raise LoopFailure(run.failure + (f' (bag closed up to t = {t_end:.2f} s)'
                                         if bag_path is not None else ''))
    return run


def write_run_dir(run: OfflineRun, run_dir: Path) -> str:
    """An offline run's directory (bag, scenario.yaml, metrics.json/md) in ``run_dir`` (new
    or empty); returns the printed results."""
    from hsv_bringup.results import report, write_run_files
    bag = write_bag(run, run_dir / 'bag')
    write_run_files(run_dir, run.scenario)
    return report(run_dir, run_data(run), run.info, run.metrics, bag)


def build_parser(prog: str) -> argparse.ArgumentParser:
    ap = ArgumentParser(prog=prog, description=__doc__.split('\n\n')[0])
    ap.add_argument('--controller', default='backstepping', metavar='LAW',
                    help='a registered law (backstepping, adrc, sliding_mode, an installed '
                         "package's) or module.path:NAME")
    ap.add_argument('--scenario', default='nominal', help='shipped name or path to a YAML file')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                    help='override a scenario value, e.g. plant.mass_scale=1.2 (repeatable)')
    ap.add_argument('--duration', type=float, default=None, metavar='S',
                    help='simulated seconds (overrides duration_s)')
    ap.add_argument('--switch', action='append', default=[], metavar='T:LAW',
                    help='hand the loop to LAW at the first sample at or after T s (repeatable; '
                         'the scenario key controller.switch)')
    ap.add_argument('--out', default=None, metavar='DIR', help='run directory (new)')
    ap.add_argument('--quiet', action='store_true', help='print only the results')
    return ap


def overrides(args: argparse.Namespace) -> list[str]:
    extra = [] if args.duration is None else [f'duration_s={args.duration!r}']
    if args.switch:
        extra.append('controller.switch=' + json.dumps(switch_events(args.switch)))
    return list(args.set) + extra


def switch_events(values: list[str]) -> list[dict]:
    """``--switch T:LAW`` values as ``controller.switch`` entries (ConfigError: one line)."""
    out = []
    for text in values:
        at, sep, law = text.partition(':')
        try:
            at_s = float(at)
        except ValueError:
            at_s = None
        if not sep or not law or at_s is None:
            raise ConfigError(f'--switch {text!r} is not allowed: allowed T:LAW, e.g. 60:adrc '
                              '(time in seconds, then the law)')
        out.append({'at_s': at_s, 'to': law})
    return out


def main(argv: list[str] | None = None) -> int:
    from hsv_bringup.results import RunDirError, prepare_run_dir, report, write_run_files

    args = build_parser('hsv-simulate').parse_args(argv)
    try:
        from hsv_bringup.scenario import load_scenario
        get_law(args.controller)          # first: a module.path:NAME law's section is then known
        scenario = load_scenario(args.scenario, overrides(args))
        node_configs(scenario, args.controller)          # every derived value checked first
        run_dir = prepare_run_dir(args.out, scenario.name, args.controller, 'offline')
    except (ConfigError, RunDirError, ValueError, OSError) as exc:
        return command_error('hsv-simulate', exc)
    start = time.perf_counter()

    def progress(t_s: float) -> None:
        if not args.quiet:
            wall = time.perf_counter() - start
            rtf = t_s / wall if wall > 0 else math.inf
            print(f'  t = {t_s:7.2f} / {scenario.duration_s:g} s   real-time factor {rtf:7.1f}',
                  file=sys.stderr, flush=True)

    try:
        run = run_trace(scenario, args.controller, progress)
        bag = write_bag(run, run_dir / 'bag')
    except KeyboardInterrupt:
        print('hsv-simulate: interrupted before the bag was written; nothing recorded',
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        return command_error('hsv-simulate', f'writing {run_dir / "bag"}: {exc.strerror}',
                             EXIT_FAILED)
    wall = time.perf_counter() - start
    write_run_files(run_dir, run.scenario)
    for w in run.metrics.outside_fit_box:
        print(f'hsv-simulate: warning: left the winged-cone fit box: {w}', file=sys.stderr)
    if run.failure is not None:
        return command_error('hsv-simulate', f'{run.failure}; bag closed up to t = '
                             f'{T.seconds(int(run.t_ns[-1])) if run.samples else 0:.2f} s: {bag}',
                             EXIT_FAILED)
    print(f'offline run: {run.samples} samples, {scenario.duration_s:g} s simulated in '
          f'{wall:.3f} s (real-time factor {scenario.duration_s / wall:.0f})', file=sys.stderr)
    print(report(run_dir, run_data(run), run.info, run.metrics, bag))
    return EXIT_OK


cli = console_entry(main)


if __name__ == '__main__':
    cli()
