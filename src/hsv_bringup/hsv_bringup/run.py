"""Run the node graph: start every node as its own process, record a bag, print the results.

``hsv-run [--controller backstepping|adrc|none] [--scenario NAME] [--set KEY=VALUE ...]
[--duration S] [--out DIR]``

Processes: recorder, reference, ESO, controller (unless ``none``) and plant, each with
``--ros-args --params-file <run>/params.yaml`` and ``use_sim_time`` on, in a ROS domain of
their own (loopback-only DDS, see :mod:`hsv_msgs_py.rosenv`). The run ends when the recorder
has the final sample (exit 0), when any node fails or the recorder's watchdog fires (exit 1,
naming the node or the silent topic), or on Ctrl-C / SIGTERM (exit 130). On every path all
nodes are stopped (SIGINT → SIGTERM → SIGKILL) and the bag is closed and readable.
"""
from __future__ import annotations

import collections
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, Any

import yaml

from hsv_controller.core import ControllerCore
from hsv_msgs_py.config import ConfigError, flatten
from hsv_msgs_py.rosenv import allocate_domain_id, ignore_stop_signals, ros_environment

from hsv_bringup.bag import BagError
from hsv_bringup.offline import build_parser, overrides
from hsv_bringup.recorder import RecorderConfig
from hsv_bringup.results import new_run_dir, report
from hsv_bringup.scenario import CONTROLLERS, Scenario, load_scenario, node_configs, run_info

MODULES = {'recorder': 'hsv_bringup.recorder', 'reference': 'hsv_reference.node',
           'eso': 'hsv_eso.node', 'controller': 'hsv_controller.node', 'plant': 'hsv_plant.node'}
START_ORDER = ('recorder', 'reference', 'eso', 'controller', 'plant')
STOP_WAIT_S = (5.0, 3.0)   # wall seconds after SIGINT, then after SIGTERM, before SIGKILL


def _set_pdeathsig() -> None:
    """Children get SIGTERM if this process dies without cleaning up (Linux)."""
    try:
        import ctypes
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class NodeProcess:
    """One node process with its output captured to a log file and a short tail in memory."""

    def __init__(self, role: str, argv: list[str], env: dict[str, str], log_dir: Path) -> None:
        self.role = role
        self.log_path = log_dir / f'{role}.log'
        self._log: IO[str] = open(self.log_path, 'w')
        self.tail: collections.deque[str] = collections.deque(maxlen=40)
        self.lines: 'collections.deque[str]' = collections.deque()
        self.proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1,
                                     start_new_session=True, preexec_fn=_set_pdeathsig)
        self._reader = threading.Thread(target=self._pump, daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._log.write(line)
            self._log.flush()
            self.tail.append(line.rstrip())
            self.lines.append(line.rstrip())

    def error_line(self) -> str:
        """The node's own one-line error, else its last output line."""
        for line in reversed(self.tail):
            if ': error: ' in line:
                return line
        return self.tail[-1] if self.tail else '(no output)'

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def finish(self) -> None:
        self._reader.join(timeout=2.0)
        self._log.close()


def stop_all(procs: list[NodeProcess]) -> None:
    """SIGINT → SIGTERM → SIGKILL with a few seconds each; no process outlives the run."""
    for sig, wait_s in ((signal.SIGINT, STOP_WAIT_S[0]), (signal.SIGTERM, STOP_WAIT_S[1]),
                        (signal.SIGKILL, 2.0)):
        alive = [p for p in procs if p.proc.poll() is None]
        if not alive:
            break
        for p in alive:
            p.signal(sig)
        deadline = time.monotonic() + wait_s
        for p in alive:
            try:
                p.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for p in procs:
        p.signal(signal.SIGKILL)   # whole process group, in case a node left children
        p.finish()


def params_file(scenario: Scenario, controller: str, run_dir: Path, watchdog_s: float) -> Path:
    """Write the ROS parameter file of every node (``/<node>: ros__parameters: ...``)."""
    cfgs = node_configs(scenario, controller)
    law = 'none' if cfgs.controller is None else ControllerCore(cfgs.controller).describe()
    recorder = RecorderConfig(
        bag_path=str(run_dir / 'bag'), sample_rate_hz=scenario.sample_rate_hz,
        duration_s=scenario.duration_s, expect_internals=cfgs.controller is not None,
        watchdog_s=watchdog_s, scenario_yaml=scenario.to_yaml(),
        run_yaml=yaml.safe_dump(run_info(scenario, controller, 'node graph', law),
                                sort_keys=False))
    nodes: dict[str, Any] = {'recorder': recorder, 'reference': cfgs.reference,
                             'eso': cfgs.eso, 'plant': cfgs.plant}
    if cfgs.controller is not None:
        nodes['controller'] = cfgs.controller
    doc = {f'/{role}': {'ros__parameters': {'use_sim_time': True, **flatten(cfg)}}
           for role, cfg in nodes.items()}
    path = run_dir / 'params.yaml'
    path.write_text('# Generated by hsv-run from the scenario; one section per node.\n'
                    + yaml.safe_dump(doc, sort_keys=False))
    return path


class Interrupted(Exception):
    pass


def run(scenario: Scenario, controller: str, run_dir: Path, domain_id: int,
        watchdog_s: float = 5.0, quiet: bool = False) -> int:
    params = params_file(scenario, controller, run_dir, watchdog_s)
    env = ros_environment(domain_id)
    log_dir = run_dir / 'logs'
    log_dir.mkdir(exist_ok=True)
    roles = [r for r in START_ORDER if r != 'controller' or controller != 'none']
    procs: list[NodeProcess] = []

    def on_signal(signum: int, _frame: Any) -> None:
        raise Interrupted(signal.Signals(signum).name)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    start = time.monotonic()
    code = 1
    sim_t = 0.0
    loop_wall_s = math.nan
    try:
        for role in roles:
            argv = [sys.executable, '-m', MODULES[role], '--ros-args', '-r', f'__node:={role}',
                    '--params-file', str(params)]
            procs.append(NodeProcess(role, argv, env, log_dir))
        recorder = procs[0]
        if not quiet:
            print(f'hsv-run: {len(procs)} nodes in ROS domain {domain_id} '
                  f"({', '.join(roles)}); logs in {log_dir}", file=sys.stderr, flush=True)
        if controller == 'none':
            print(f'hsv-run: waiting for your controller (role "controller") in ROS domain '
                  f'{domain_id}: start it with ROS_DOMAIN_ID={domain_id} and '
                  'scripts/ros_env.sh sourced (see README)', file=sys.stderr, flush=True)
        while True:
            rc = recorder.proc.poll()
            if rc is not None:
                recorder._reader.join(timeout=2.0)   # read its last lines too
            while recorder.lines:
                line = recorder.lines.popleft()
                if line.startswith('run complete'):
                    loop_wall_s = float(line.split('loop_wall_s=')[1])
                elif line.startswith('progress t_s='):
                    sim_t = float(line.split()[1].split('=')[1])
                    wall = time.monotonic() - start
                    if not quiet:
                        print(f'  t = {sim_t:7.2f} / {scenario.duration_s:g} s   real-time '
                              f'factor {sim_t / wall if wall > 0 else math.inf:6.1f}',
                              file=sys.stderr, flush=True)
            if rc is not None:
                if rc == 0:
                    code = 0
                else:
                    print(f'hsv-run: error: {recorder.error_line()}', file=sys.stderr)
                break
            failed = [p for p in procs[1:] if p.proc.poll() is not None]
            if failed:
                p = failed[0]
                print(f'hsv-run: error: {p.role} node exited with code {p.proc.returncode} at '
                      f't = {sim_t:.2f} s: {p.error_line()}', file=sys.stderr)
                break
            time.sleep(0.05)
    except Interrupted as exc:
        print(f'hsv-run: {exc}: stopping all nodes', file=sys.stderr)
        code = 130
    finally:
        ignore_stop_signals()   # stop_all escalates by itself; a second Ctrl-C must not
        stop_all(procs)         # interrupt it or the results below
    wall = time.monotonic() - start
    bag = run_dir / 'bag'
    if code == 0:
        print(f'node graph: {scenario.duration_s:g} s simulated in {wall:.2f} s (real-time '
              f'factor {scenario.duration_s / wall:.1f}; the loop alone {loop_wall_s:.2f} s, '
              f'real-time factor {scenario.duration_s / loop_wall_s:.1f}, '
              f'{1e6 * loop_wall_s / (scenario.duration_s * scenario.sample_rate_hz):.0f} µs '
              'a step)', file=sys.stderr)
        print(report(run_dir, bag))
    elif bag.exists():
        print(f'hsv-run: bag closed (readable, up to t = {sim_t:.2f} s): {bag}',
              file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    ap = build_parser('hsv-run')
    ap.description = __doc__.split('\n\n')[0]
    ap.add_argument('--domain-id', type=int, default=None,
                    help='ROS_DOMAIN_ID (default: a free one, reserved for this run)')
    ap.add_argument('--watchdog', type=float, default=5.0, metavar='S',
                    help='wall seconds without loop data that end the run as failed')
    args = ap.parse_args(argv)
    try:
        if args.controller not in CONTROLLERS:
            raise ConfigError(f'--controller {args.controller!r} is not allowed: allowed '
                              + ', '.join(CONTROLLERS))
        scenario = load_scenario(args.scenario, overrides(args))
        if args.domain_id is not None and not 0 <= args.domain_id <= 101:
            raise ConfigError(f'--domain-id {args.domain_id} is not allowed: allowed 0..101')
        if not 0.1 <= args.watchdog <= 3600:
            raise ConfigError(f'--watchdog {args.watchdog:g} is not allowed: allowed 0.1..3600 s')
        run_dir = new_run_dir(args.out, scenario.name, args.controller, 'graph')
    except (ConfigError, BagError, ValueError) as exc:
        print(f'hsv-run: error: {exc}', file=sys.stderr)
        return 2
    domain = args.domain_id if args.domain_id is not None else allocate_domain_id()
    (run_dir / 'scenario.yaml').write_text(scenario.to_yaml())
    return run(scenario, args.controller, run_dir, domain, args.watchdog, args.quiet)


if __name__ == '__main__':
    sys.exit(main())
