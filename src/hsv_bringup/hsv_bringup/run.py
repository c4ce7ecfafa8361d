"""Run the node graph: every node its own process, a bag recorded, the results printed.

``hsv-run [--controller backstepping|adrc|none] [--scenario NAME] [--set KEY=VALUE ...]
[--duration S] [--out DIR] [--clock-rate HZ] [--record-topics T,..] [--record-exclude T,..]
[--real-time-factor X] [--live-view] [--plot] [--namespace NS] ... [--ros-args ARGS...]``
(``--help`` for all options; everything after ``--ros-args`` goes to every node, as
``ros2 launch`` users give it)

The command: its options, every check before the run directory is created, and the run
directory's fate; the run itself (the processes, the watch loop, the report) is
:class:`hsv_bringup.graph.GraphRun`.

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
import math
import re
import shutil
from pathlib import Path

from hsv_bringup.graph import GraphOptions, GraphRun, node_parameters
from hsv_bringup.offline import build_parser, overrides
from hsv_bringup.recording import LIVE_VIEW_HOST, LIVE_VIEW_PORT
from hsv_bringup.results import RunDirError, create_run_dir, run_dir_path, write_run_files
from hsv_bringup.rosenv import DOMAIN_ID_ALLOWED, choose_domain
from hsv_bringup.scenario import NO_CONTROLLER, Scenario, load_scenario
from hsv_msgs_py import stop_signals
from hsv_msgs_py.config import ConfigError
from hsv_msgs_py.status import EXIT_INTERRUPTED, command_error, console_entry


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
    ap.add_argument('--live-view-host', default=LIVE_VIEW_HOST, metavar='ADDR',
                    help=f'address the live view listens on (default {LIVE_VIEW_HOST})')
    ap.add_argument('--live-view-port', type=int, default=LIVE_VIEW_PORT, metavar='PORT',
                    help=f'port of the live view (default {LIVE_VIEW_PORT}; 0: any free port)')
    ap.add_argument('--plot', action='store_true',
                    help='also write the figures of compare.sh for this run into its directory')
    ap.add_argument('--namespace', default='/', metavar='NS',
                    help='run every node in this ROS namespace: topics /NS/hsv/..., /clock '
                         'stays global (default: the root namespace)')
    ap.epilog = ('--ros-args ARGS...: everything after it is given to every node (e.g. '
                 '--ros-args --log-level debug)')
    return ap


ROS_ARGS = '--ros-args'
_NAMESPACE = re.compile(r'(/[A-Za-z_][A-Za-z0-9_]*)+')
NAMESPACE_ALLOWED = ("'/' or names of letters, digits and '_' not starting with a digit, "
                     "separated by single '/' (e.g. run1 or /fleet/run1)")


def split_ros_args(argv: list[str]) -> tuple[list[str], tuple[str, ...]]:
    """(hsv-run's own arguments, what follows ``--ros-args``: given to every node)."""
    if ROS_ARGS not in argv:
        return argv, ()
    i = argv.index(ROS_ARGS)
    return argv[:i], tuple(argv[i + 1:])


def check_namespace(text: str) -> str:
    """``--namespace`` as the absolute ROS namespace it names ('run1' -> '/run1'), or a
    one-line ConfigError (ROS's rules for a namespace)."""
    ns = text if text.startswith('/') else '/' + text
    if ns == '/' or (_NAMESPACE.fullmatch(ns) and len(ns) < 200):
        return ns
    raise ConfigError(f'--namespace {text!r} is not allowed: allowed {NAMESPACE_ALLOWED}')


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
        live_view_port=args.live_view_port, quiet=args.quiet,
        namespace=check_namespace(args.namespace), ros_args=getattr(args, 'ros_args', ()))


def main(argv: list[str] | None = None) -> int:
    stop_signals.defer()                  # (again, for a caller that imported this module)
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else list(argv))
    args = build_run_parser().parse_args(own)
    args.ros_args = ros_args
    run_dir: Path | None = None
    existed = False
    try:
        try:
            if args.controller != NO_CONTROLLER:
                from hsv_controller.registry import get_law
                get_law(args.controller)         # LawError (one line) before anything else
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
            return command_error('hsv-run', exc)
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


cli = console_entry(main)


if __name__ == '__main__':
    cli()
