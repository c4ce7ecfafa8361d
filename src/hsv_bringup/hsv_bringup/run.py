"""Run the node graph: every node its own process, a bag recorded, the results printed.

``hsv-run [--controller backstepping|adrc|none] [--scenario NAME] [--set KEY=VALUE ...]
[--duration S] [--out DIR] [--clock-rate HZ] [--record-topics T,..] [--record-exclude T,..]
[--real-time-factor X] [--live-view] [--plot] ...`` (``--help`` for all options)

Processes: recorder, reference, ESO, controller (unless ``none``) and plant, each with
``--ros-args --params-file <run>/params.yaml`` and ``use_sim_time`` on, in a ROS domain of
their own (loopback-only DDS, see :mod:`hsv_msgs_py.rosenv`), started by the supervisor
(:mod:`hsv_msgs_py.supervisor`) as forked children of this process, which has imported rclpy
and loaded the compiled kernels once for all of them. Everything the run needs is checked
before the run directory is created. The run ends when the recorder has the final sample
(exit 0), when any node fails or the recorder's watchdog fires (exit 1, naming the node or the
silent topic), or on Ctrl-C / SIGTERM (exit 130). On every path all nodes are stopped (SIGINT →
SIGTERM → SIGKILL), and what the bag holds is read back before it is reported.

Ctrl-C at any instant: from the first line of the program on, SIGINT and SIGTERM only set a
flag (:mod:`hsv_msgs_py.stop_signals`; never a ``KeyboardInterrupt`` inside an import or a
compiled kernel's dispatch); checkpoints between the start-up phases and the watch loop turn it
into the interrupted path: one line, exit code 130, and either no run directory (interrupted
before the recorder opened the bag: what was written is removed) or one with a readable bag.
"""
from __future__ import annotations

import sys

if __name__ == '__main__' or sys.argv[0].rsplit('/', 1)[-1] == 'hsv-run':
    # The program, before its imports (numba, rclpy: a second or more): a stop signal from
    # here on is a flag that main() handles (also one that scripts/run.sh held blocked).
    from hsv_msgs_py import stop_signals as _stop_signals
    _stop_signals.defer()

import argparse
import dataclasses
import math
import os
import shutil
import time
from pathlib import Path
from typing import Any

import yaml

from hsv_bringup.offline import build_parser, overrides
from hsv_bringup.recording import RecorderConfig
from hsv_bringup.results import RunDirError, create_run_dir, run_dir_path, write_run_files
from hsv_bringup.scenario import (
    CONTROLLERS,
    NodeConfigs,
    Scenario,
    load_scenario,
    loop_nodes,
    node_configs,
    parameters_yaml,
    run_info,
)
from hsv_msgs_py import stop_signals
from hsv_msgs_py import topics as T
from hsv_msgs_py.config import ConfigError
from hsv_msgs_py.rosenv import DOMAIN_ID_ALLOWED, choose_domain
from hsv_msgs_py.status import EXIT_INTERRUPTED

NODE_MODULES = {'recorder': 'hsv_bringup.recorder', 'reference': 'hsv_reference.node',
                'eso': 'hsv_eso.node', 'controller': 'hsv_controller.node',
                'plant': 'hsv_plant.node'}
START_ORDER = ('recorder', 'reference', 'eso', 'controller', 'plant')
STOP_WAIT_S = (5.0, 3.0)   # wall seconds after SIGINT, then after SIGTERM, before SIGKILL


@dataclasses.dataclass(frozen=True)
class GraphOptions:
    """How the node graph runs (everything beside the scenario and the controller)."""

    watchdog_s: float = 5.0
    clock_every: int = 1
    record_topics: str = ''
    record_exclude: str = ''
    record_force: bool = False
    compression: str = 'zstd'
    real_time_factor: float = 0.0
    controller_name: str = ''
    live_view: bool = False
    live_view_host: str = '127.0.0.1'
    live_view_port: int = 8765
    quiet: bool = False


def recorder_config(scenario: Scenario, controller: str, cfgs: NodeConfigs, run_dir: Path,
                    opts: GraphOptions) -> RecorderConfig:
    law = 'none' if cfgs.controller is None else __import__(
        'hsv_controller.core', fromlist=['describe_law']).describe_law(cfgs.controller)
    info = run_info(scenario, controller, 'node graph', law, cfgs.initial_pitch_rad)
    if opts.controller_name:
        info['controller_name'] = opts.controller_name
    return RecorderConfig(
        bag_path=str(run_dir / 'bag'), sample_rate_hz=scenario.sample_rate_hz,
        duration_s=scenario.duration_s, expect_internals=cfgs.controller is not None,
        clock_every=opts.clock_every, record_topics=opts.record_topics,
        record_exclude=opts.record_exclude, record_force=opts.record_force,
        compression=opts.compression, controller_name=opts.controller_name,
        watchdog_s=opts.watchdog_s, scenario_yaml=scenario.to_yaml(),
        run_yaml=yaml.safe_dump(info, sort_keys=False), live_view=opts.live_view,
        live_view_host=opts.live_view_host, live_view_port=opts.live_view_port)


def node_parameters(scenario: Scenario, controller: str, run_dir: Path,
                    opts: GraphOptions = GraphOptions()) -> dict[str, Any]:
    """Every node's configuration of the run (validated: raises ConfigError)."""
    cfgs = node_configs(scenario, controller)
    recorder = recorder_config(scenario, controller, cfgs, run_dir, opts)
    unrecorded = ','.join(recorder.selection().excluded)   # no node waits for the recorder there
    loop = {role: dataclasses.replace(cfg, unrecorded_topics=unrecorded)
            for role, cfg in loop_nodes(cfgs).items()}
    loop['plant'] = dataclasses.replace(loop['plant'], clock_every=opts.clock_every,
                                        real_time_factor=opts.real_time_factor)
    recorder = dataclasses.replace(recorder, params_yaml=parameters_yaml(loop))
    return {'recorder': recorder, **loop}


def params_file(nodes: dict[str, Any], run_dir: Path) -> Path:
    """Write the ROS parameter file of every node (``/<node>: ros__parameters: ...``)."""
    path = run_dir / 'params.yaml'
    path.write_text('# Generated by hsv-run from the scenario; one section per node.\n'
                    + parameters_yaml(nodes))
    return path


def _node_target(role: str, params: Path):
    """What a forked child runs: the node's process main with the run's parameter file."""
    import importlib

    module = importlib.import_module(NODE_MODULES[role])

    def target() -> int:
        return module.main(['hsv', '--ros-args', '-r', f'__node:={role}',
                            '--params-file', str(params)])
    return target


def warm_kernels(nodes: dict[str, Any]) -> None:
    """Load every compiled kernel a node calls into this process before forking (each child
    then starts with them in memory): one step of each core from the run's configurations."""
    from hsv_controller.core import ControllerCore
    from hsv_eso.core import EsoCore
    from hsv_plant.core import PlantCore
    from hsv_plant.kernels import validity_mask
    from hsv_reference.core import ReferenceCore

    plant = PlantCore(nodes['plant'])
    s = plant.outputs()
    plant.apply(s.fin_applied_rad)
    ReferenceCore(nodes['reference']).on_sample(0)
    eso = EsoCore(nodes['eso'])
    eso.on_sample(0, s.pitch_rad, 0.0, s.fin_applied_rad, s.dynamic_pressure_pa)
    e = eso.on_sample(plant.period_ns, s.pitch_rad, 0.0, s.fin_applied_rad,
                      s.dynamic_pressure_pa)
    if 'controller' in nodes:
        ControllerCore(nodes['controller']).on_sample(0, s.pitch_rad, 0.0, 0.0, s.pitch_rad,
                                                      0.0, *e)
    validity_mask(0.0, 15.0, 33528.0, (-1.0, 1.0, 12.0, 17.0, 28e3, 42e3))


class GraphRun:
    """One node-graph run: start, watch, stop, report what the bag holds."""

    def __init__(self, scenario: Scenario, controller: str, run_dir: Path, domain_id: int,
                 opts: GraphOptions, nodes: dict[str, Any] | None = None) -> None:
        self.scenario, self.controller, self.run_dir = scenario, controller, run_dir
        self.domain_id, self.opts = domain_id, opts
        self.nodes = nodes if nodes is not None else node_parameters(scenario, controller,
                                                                     run_dir, opts)
        self.params = params_file(self.nodes, run_dir)
        self.sim_t = 0.0
        self.cpu_marks: list[tuple[float, float] | None] = [None, None]
        self.loop_wall_s = math.nan
        self.start = time.monotonic()

    def say(self, text: str, always: bool = False) -> None:
        if always or not self.opts.quiet:
            print(f'hsv-run: {text}', file=sys.stderr, flush=True)

    def run(self, restore_signals: bool = True) -> int:
        """Start, watch, stop, report. A stop signal only sets a flag from the start
        (:mod:`hsv_msgs_py.stop_signals`): before the first node is started it raises
        :class:`~hsv_msgs_py.stop_signals.Interrupted` to the caller (nothing to stop);
        afterwards all nodes are stopped and the run ends with 130. The command-line entry
        keeps the flag handler afterwards (``restore_signals`` False): a late Ctrl-C or a
        supervisor's SIGINT reaching the exiting process must not turn its exit code into a
        traceback."""
        old = stop_signals.defer()
        try:
            roles = [r for r in START_ORDER if r in self.nodes]
            targets = {r: _node_target(r, self.params) for r in roles}   # imports rclpy, nodes
            stop_signals.check()
            warm_kernels(self.nodes)
            stop_signals.check()
            return self.run_nodes(roles, targets)
        finally:
            if restore_signals:
                stop_signals.restore(old)

    def run_nodes(self, roles: list[str], targets: dict[str, Any]) -> int:
        from hsv_msgs_py.supervisor import Supervisor

        sup = Supervisor(self.domain_id, log_dir=self.run_dir / 'logs')
        (self.run_dir / 'logs').mkdir(exist_ok=True)
        code = 1
        try:
            for role in roles:
                stop_signals.check()      # between two starts, never half-way through one
                sup.start_forked(role, targets[role])
            self.say(f'{len(roles)} nodes in ROS domain {self.domain_id} '
                     f'({", ".join(roles)}); logs in {self.run_dir / "logs"}')
            if self.controller == 'none':
                self.say(f'waiting for your controller (role "controller") in ROS domain '
                         f'{self.domain_id}: start it with ROS_DOMAIN_ID={self.domain_id} '
                         'and scripts/ros_env.sh sourced (see README)', always=True)
            code = self.watch(sup)
        except stop_signals.Interrupted as exc:
            if not sup.processes:
                raise                     # no node yet: the caller's path, nothing to stop
            self.say(f'interrupted ({exc.signame}): stopping all nodes', always=True)
            code = EXIT_INTERRUPTED
        finally:
            sup.shutdown(*STOP_WAIT_S)    # escalates by itself; a second Ctrl-C only sets the
            self.log_problems(sup)        # flag again, so it cannot interrupt this or the report
            sup.close()
        return self.finish(code)

    def watch(self, sup: Any) -> int:
        recorder = sup.processes['recorder']
        seen = 0
        while True:
            stop_signals.check()
            rc = recorder.returncode
            if rc is not None:
                recorder.finish()          # read its last status lines too
            for rec in recorder.status[seen:]:
                self.on_status(rec)
                if rec['kind'] == 'progress':
                    self.sample_cpu(sup, rec)
            seen = len(recorder.status)
            if rc is not None:
                if rc == 0:
                    return 0
                self.say('error: ' + self.node_failure(recorder), always=True)
                return 1
            failed = [p for p in sup.processes.values() if p is not recorder
                      and p.returncode is not None]
            if failed:
                self.say('error: ' + self.node_failure(failed[0]), always=True)
                return 1
            time.sleep(0.05)

    def sample_cpu(self, sup: Any, rec: dict[str, Any]) -> None:
        """CPU seconds of every node (all threads, /proc) at the first and the last progress
        report: the loop's CPU per step, which bounds its speed (CPU / cores)."""
        cpu = 0.0
        tick = os.sysconf('SC_CLK_TCK')
        for p in sup.processes.values():
            try:
                fields = Path(f'/proc/{p.pid}/stat').read_text().rsplit(')', 1)[1].split()
                cpu += (int(fields[11]) + int(fields[12])) / tick
            except (OSError, ValueError, IndexError, TypeError):
                return
        mark = (float(rec['t_s']), cpu)
        if self.cpu_marks[0] is None:
            self.cpu_marks[0] = mark
        else:                   # the last progress report (at completion a node may be gone)
            self.cpu_marks[1] = mark

    def loop_cpu_us(self) -> float | None:
        """CPU of all nodes per step between the two marks (None if not measured)."""
        a, b = self.cpu_marks
        if a is None or b is None or b[0] <= a[0]:
            return None
        return 1e6 * (b[1] - a[1]) / ((b[0] - a[0]) * self.scenario.sample_rate_hz)

    def on_status(self, rec: dict[str, Any]) -> None:
        kind = rec['kind']
        if kind == 'progress':
            self.sim_t = float(rec['t_s'])
            wall = time.monotonic() - self.start
            self.say(f't = {self.sim_t:7.2f} / {self.scenario.duration_s:g} s   real-time factor '
                     f'{self.sim_t / wall if wall > 0 else math.inf:6.1f}'
                     + (f' (asked {self.opts.real_time_factor:g})'
                        if self.opts.real_time_factor else ''))
        elif kind == 'warning':
            self.say(f'warning: {rec["text"]}', always=True)
        elif kind == 'complete':
            self.loop_wall_s = float(rec['loop_wall_s'])
            self.sim_t = float(rec['t_s'])
        elif kind == 'live_view':
            self.say(f'live view: {rec["url"]} (Foxglove: open a connection to it; layout '
                     'src/hsv_bringup/hsv_bringup/foxglove/hsv_layout.json, see '
                     'docs/live-view.md)', always=True)

    def node_failure(self, proc: Any) -> str:
        """'<role> node killed by SIGKILL' and its own one-line error, if it printed one (where
        the run got to is said by the bag line, read back from the bag)."""
        from hsv_msgs_py.supervisor import describe_exit

        own = proc.error_line()
        if own and own.startswith(f'{proc.name}: error: '):
            own = own[len(f'{proc.name}: error: '):]
        text = f'{proc.name} node {describe_exit(proc.returncode)}'
        return text + (f': {own}' if own else '')

    def log_problems(self, sup: Any) -> None:
        for p in sup.processes.values():
            if p.log_error:
                self.say(f'note: {p.log_error}', always=True)

    def finish(self, code: int) -> int:
        from hsv_bag.rosbag2 import BagError
        from hsv_bringup.results import report

        bag = self.run_dir / 'bag'
        if code == EXIT_INTERRUPTED and not bag.exists():
            return code                   # the caller removes the run directory and says so
        state = bag_state(bag)
        if code != 0 or state['error']:
            self.say(state['text'], always=True)
            return code if code != 0 else 1
        wall = time.monotonic() - self.start
        d = self.scenario.duration_s
        steps = d * self.scenario.sample_rate_hz
        cpu = self.loop_cpu_us()
        self.say(f'node graph: {d:g} s simulated in {wall:.2f} s (real-time factor {d / wall:.1f}; '
                 f'the loop alone {self.loop_wall_s:.2f} s, real-time factor '
                 f'{d / self.loop_wall_s:.1f}, {1e6 * self.loop_wall_s / steps:.0f} µs a step'
                 + (f'; the nodes used {cpu:.0f} µs of CPU a step' if cpu else '') + ')',
                 always=True)
        try:
            from hsv_bag.runbag import load_run
            from hsv_bringup.results import MissingTopics, metrics_of, run_info_of
            run = load_run(state['bag'])      # opened and checked once, by bag_state
            info = run_info_of(run)
            print(report(self.run_dir, run, info, metrics_of(run), bag))
        except (BagError, MissingTopics) as exc:
            self.say(f'no metrics: {exc}', always=True)
        return 0


def bag_state(bag: Path) -> dict[str, Any]:
    """What is on disk: read the bag back and say exactly what it holds."""
    from hsv_bag import mcap
    from hsv_bag.rosbag2 import BagError, open_bag, resolve_bag

    if not bag.exists():
        return {'error': True, 'text': f'no bag was written ({bag} does not exist: the recorder '
                                       'had not opened it)'}
    try:
        b = open_bag(resolve_bag(bag))
        c = b.reader.contents
        last = f'up to t = {c.end_ns / T.NS_PER_S:.2f} s' if c.message_count else 'empty'
        return {'error': False, 'bag': b, 'text': f'bag closed (readable, {last}, '
                                                  f'{c.message_count} messages): {bag}'}
    except BagError as exc:
        try:
            found = mcap.scan(bag / 'bag.mcap')
            n = len(found.chunks)
            t = max((end for _r, _s, end in found.chunks), default=None)
            left = (f'{n} complete chunks up to t = {t / T.NS_PER_S:.2f} s are on disk'
                    if n else 'no complete chunk is on disk')
        except (mcap.McapError, OSError):
            left = 'its data cannot be read'
        reason = str(exc).split('; rebuild it with:')[0]    # the hint is said once, last
        return {'error': True, 'text': f'the bag {bag} is not readable ({reason}); {left}; '
                                       f'rebuild it with: scripts/recover.sh {bag}'}


def build_run_parser() -> argparse.ArgumentParser:
    ap = build_parser('hsv-run')
    ap.description = __doc__.split('\n\n')[0]
    ap.add_argument('--domain-id', type=int, default=None,
                    help=f'ROS_DOMAIN_ID ({DOMAIN_ID_ALLOWED}; default: $ROS_DOMAIN_ID, else a '
                         'free one, reserved for this run)')
    ap.add_argument('--watchdog', type=float, default=5.0, metavar='S',
                    help='wall seconds without loop data that end the run as failed')
    ap.add_argument('--clock-rate', type=float, default=None, metavar='HZ',
                    help='publish /clock at this rate (a divisor of the sample rate; default: '
                         'every sample)')
    ap.add_argument('--record-topics', default='', metavar='T[,T]',
                    help='record only these topics (as ros2 bag record --topics)')
    ap.add_argument('--record-exclude', default='', metavar='T[,T]',
                    help='record every topic but these (as ros2 bag record --exclude)')
    ap.add_argument('--record-force', action='store_true',
                    help='allow leaving out topics the tools need')
    ap.add_argument('--compression', default='zstd', choices=('zstd', 'none'),
                    help='MCAP chunk compression of the bag (default zstd)')
    ap.add_argument('--real-time-factor', type=float, default=0.0, metavar='X',
                    help='pace the run on the wall clock: 1 = real time (default 0: as fast '
                         'as possible)')
    ap.add_argument('--controller-name', default='', metavar='NAME',
                    help="with --controller none: your controller's name in the run record "
                         '(default: its node name)')
    ap.add_argument('--live-view', action='store_true',
                    help='serve the run live over the Foxglove WebSocket protocol')
    ap.add_argument('--live-view-host', default='127.0.0.1', metavar='ADDR',
                    help='address the live view listens on (default 127.0.0.1)')
    ap.add_argument('--live-view-port', type=int, default=8765, metavar='PORT',
                    help='port of the live view (default 8765; 0: any free port)')
    ap.add_argument('--plot', action='store_true',
                    help='also write the figures of compare.sh for this run into its directory')
    return ap


def clock_every(rate_hz: float | None, sample_rate_hz: float) -> int:
    """Samples per /clock tick for ``--clock-rate``; one-line ConfigError if not a divisor."""
    if rate_hz is None:
        return 1
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f'--clock-rate {rate_hz:g} is not allowed: give a positive rate in Hz '
                          f'that divides the sample rate {sample_rate_hz:g} Hz')
    n = sample_rate_hz / rate_hz
    if abs(n - round(n)) > 1e-9 or round(n) < 1:
        raise ConfigError(f'--clock-rate {rate_hz:g} Hz is not allowed: it must divide the '
                          f'sample rate {sample_rate_hz:g} Hz (e.g. '
                          f'{", ".join(f"{sample_rate_hz / d:g}" for d in (1, 2, 10))})')
    return int(round(n))


def options_of(args: argparse.Namespace, scenario: Scenario) -> GraphOptions:
    if not 0.1 <= args.watchdog <= 3600:
        raise ConfigError(f'--watchdog {args.watchdog:g} is not allowed: allowed 0.1..3600 s')
    if not (math.isfinite(args.real_time_factor) and 0 <= args.real_time_factor <= 1e6):
        raise ConfigError(f'--real-time-factor {args.real_time_factor:g} is not allowed: '
                          'allowed 0 (as fast as possible) or a factor up to 1e6')
    if not 0 <= args.live_view_port <= 65535:
        raise ConfigError(f'--live-view-port {args.live_view_port} is not allowed: allowed '
                          '0..65535')
    if args.controller_name and args.controller != 'none':
        raise ConfigError('--controller-name is only for --controller none (your own node)')
    return GraphOptions(
        watchdog_s=args.watchdog, clock_every=clock_every(args.clock_rate,
                                                          scenario.sample_rate_hz),
        record_topics=args.record_topics, record_exclude=args.record_exclude,
        record_force=args.record_force, compression=args.compression,
        real_time_factor=args.real_time_factor, controller_name=args.controller_name,
        live_view=args.live_view, live_view_host=args.live_view_host,
        live_view_port=args.live_view_port, quiet=args.quiet)


def main(argv: list[str] | None = None) -> int:
    stop_signals.defer()                  # (again, for a caller that imported this module)
    args = build_run_parser().parse_args(argv)
    run_dir: Path | None = None
    existed = False
    try:
        try:
            if args.controller not in CONTROLLERS:
                raise ConfigError(f'--controller {args.controller!r} is not allowed: allowed '
                                  + ', '.join(CONTROLLERS))
            scenario = load_scenario(args.scenario, overrides(args))
            opts = options_of(args, scenario)
            domain = choose_domain(args.domain_id)
            path = run_dir_path(args.out, scenario.name, args.controller, 'graph')
            stop_signals.check()
            nodes = node_parameters(scenario, args.controller, path, opts)   # every check first
            stop_signals.check()          # the last instant at which nothing was written
            existed = path.exists()
            run_dir = create_run_dir(path)
        except (ConfigError, RunDirError, ValueError, OSError) as exc:
            print(f'hsv-run: error: {exc}', file=sys.stderr)
            return 2
        write_run_files(run_dir, scenario)
        code = GraphRun(scenario, args.controller, run_dir, domain, opts, nodes).run(
            restore_signals=False)
    except stop_signals.Interrupted as exc:
        print(f'hsv-run: interrupted ({exc.signame}) before the nodes started: '
              + ('no run directory was written' if run_dir is None else
                 discard_run_dir(run_dir, existed)), file=sys.stderr)
        return EXIT_INTERRUPTED
    if code == EXIT_INTERRUPTED and not (run_dir / 'bag').exists():
        print('hsv-run: no bag was written (the recorder had not opened it): '
              + discard_run_dir(run_dir, existed), file=sys.stderr)
    if code == 0 and args.plot:
        from hsv_bringup.figures import plot_run_dir
        for path in plot_run_dir(run_dir):
            print(f'hsv-run: figure {path}', file=sys.stderr)
    return code


def discard_run_dir(run_dir: Path, existed: bool) -> str:
    """Remove what a run interrupted before its bag existed wrote: ``run_dir`` itself, or its
    contents if it was an empty ``--out`` given by the user (it stays, empty). Returns what is
    left, for the one line that reports the interruption."""
    try:
        if not existed:
            shutil.rmtree(run_dir)
        else:
            for entry in run_dir.iterdir():
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
    except OSError as exc:
        return f'{run_dir} could not be removed ({exc.strerror}): its files are not a run'
    return f'{run_dir} is empty, as it was' if existed else 'no run directory was kept'


def cli() -> None:
    """The console entry point: :func:`main`, then exit without the interpreter's teardown."""
    from hsv_msgs_py.status import exit_now
    exit_now(main())


if __name__ == '__main__':
    cli()
