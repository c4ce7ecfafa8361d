"""One node-graph run whose controller is a black box: a user's COMMAND (any program: a C++
node, another team's node, a bridge to a processor in the loop) started for the run
(:class:`ExternalGraphRun`; the campaign's ``--external``, docs/campaigns.md).

``python -m hsv_bringup.external_run RUN_DIR --command CMD [--name NAME] [--ready-timeout S]
[--run-timeout S] [--watchdog S]`` runs the scenario ``RUN_DIR/scenario.yaml`` through the
node graph with ``--controller none`` (recorder, reference, ESO, plant: :mod:`hsv_bringup.graph`)
on a ROS domain of its own (reserved in the shared pool of :func:`hsv_bringup.rosenv.
allocate_domain_id`, whatever ``$ROS_DOMAIN_ID`` says), starts ``/bin/sh -c CMD`` in it with the
loopback environment of ``scripts/ros_env.sh`` (and ``HSV_RUN_DIR``, ``HSV_SCENARIO_FILE``),
in a process group of its own, and writes ``RUN_DIR/external.json``: the outcome
(``complete`` or ``failed``), the reason, how far the run got, the metrics (``complete`` only)
and the timing. The bag, ``params.yaml`` and every node's log (the user's node's as
``logs/external.log``) stay in ``RUN_DIR``.

A run fails, with its reason, when the user's node

* exits with a non-zero code or is killed by a signal before the run is complete (crash);
* is not ready (the plant has not started the loop) within ``--ready-timeout`` (default
  :data:`READY_TIMEOUT_S`) of its start;
* stops answering: the recorder's watchdog (``--watchdog``, 5 s of wall time without loop
  data) names the silent topic; or the whole run takes longer than ``--run-timeout``
  (default :func:`default_run_timeout_s`: the ready timeout, plus the duration at half real
  time, plus :data:`END_MARGIN_S`);

or when a node of the graph fails (e.g. the plant on a non-finite command). On every path
every process group (the user's included) is stopped SIGINT → SIGTERM → SIGKILL
(:meth:`hsv_bringup.supervisor.Supervisor.shutdown`): nothing is left behind. Exit code 0
complete, 1 failed, 2 bad input (nothing written), 130 interrupted.
"""
from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from hsv_bringup.graph import GraphOptions, GraphRun, bag_state, node_parameters
from hsv_bringup.scenario import NO_CONTROLLER, Scenario
from hsv_msgs_py import stop_signals
from hsv_msgs_py import topics as T
from hsv_msgs_py.config import ConfigError
from hsv_msgs_py.status import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, ArgumentParser, command_error

EXTERNAL = 'external'          # the user's process in the supervisor and its log's name
RESULT_FILE = 'external.json'
SCENARIO_FILE = 'scenario.yaml'
# Until the plant starts the loop, from the start of the user's command: a Python rclpy node
# starts in about a second here, a compiled one faster; room for a machine running several
# graphs at once. (The graph's own start-up timeouts are set beyond it, so this check speaks.)
READY_TIMEOUT_S = 30.0
NODE_STARTUP_MARGIN_S = 10.0
# The default run timeout: the graph runs at 5-9x real time here with the shipped nodes; a
# user's node that makes it slower than half real time is taken as hung. END_MARGIN_S: the bag
# closed and read back.
MIN_REAL_TIME_FACTOR = 0.5
END_MARGIN_S = 10.0
TIMEOUT_ALLOWED = '1 .. 86400 s'
# A user's node that exits with an error may still have sent the final command: the recorder
# then completes within moments (it only closes the bag). After a complete run the user's node
# has as long to see hsv/run/end and exit by itself before it is stopped.
EXIT_GRACE_S = 2.0
PLANT_STARTED = 'all nodes ready'       # the plant's log line when it publishes sample 0
PLANT_WAITING = 'waiting for: '         # ... and its line every 5 s until then
# The recorder's watchdog naming the command topic (hsv_bringup.recording.silent_topic).
SILENT_COMMAND = f'{T.FIN_CMD.name} (from {T.FIN_CMD.publisher}) went silent'


def default_run_timeout_s(duration_s: float, ready_timeout_s: float = READY_TIMEOUT_S) -> float:
    """The run's wall-time limit: start-up, the duration at MIN_REAL_TIME_FACTOR, the end."""
    return ready_timeout_s + duration_s / MIN_REAL_TIME_FACTOR + END_MARGIN_S


def check_timeout(value: float | None, option: str) -> float | None:
    if value is not None and not (math.isfinite(value) and 1.0 <= value <= 86400.0):
        raise ConfigError(f'{option} {value:g} is not allowed: allowed {TIMEOUT_ALLOWED}')
    return value


class ExternalGraphRun(GraphRun):
    """A ``--controller none`` graph run whose controller is ``command`` (see the module)."""

    def __init__(self, scenario: Scenario, run_dir: Path, domain_id: int, command: str,
                 name: str, ready_timeout_s: float = READY_TIMEOUT_S,
                 run_timeout_s: float | None = None, watchdog_s: float = 5.0) -> None:
        opts = GraphOptions(watchdog_s=watchdog_s, controller_name=name, quiet=True)
        nodes = node_parameters(scenario, NO_CONTROLLER, run_dir, opts)
        later = ready_timeout_s + NODE_STARTUP_MARGIN_S
        for role in (T.PLANT_ROLE, T.RECORDER_ROLE):
            nodes[role] = dataclasses.replace(nodes[role], startup_timeout_s=later)
        super().__init__(scenario, NO_CONTROLLER, run_dir, domain_id, opts, nodes)
        self.command, self.name = command, name
        self.ready_timeout_s = ready_timeout_s
        self.run_timeout_s = (run_timeout_s if run_timeout_s is not None
                              else default_run_timeout_s(scenario.duration_s, ready_timeout_s))
        self.reason = ''
        self.external_exit: int | None = None
        self.ready_wall_s = math.nan

    def say(self, text: str, always: bool = False) -> None:
        if not text.startswith('waiting for your controller'):     # it is started here
            super().say(text, always)

    def start_external(self, sup: Any) -> Any:
        env = {'HSV_RUN_DIR': str(self.run_dir.resolve()),
               'HSV_SCENARIO_FILE': str((self.run_dir / SCENARIO_FILE).resolve())}
        return sup.start(EXTERNAL, ['/bin/sh', '-c', self.command], env=env)

    def fail(self, reason: str) -> int:
        self.reason = reason
        self.say(f'error: {reason}', always=True)
        return EXIT_FAILED

    def watch(self, sup: Any) -> int:
        """The user's node started, then :meth:`GraphRun.watch`'s loop with its checks."""
        ext = self.start_external(sup)
        t0 = time.monotonic()
        recorder, plant = sup.processes[T.RECORDER_ROLE], sup.processes[T.PLANT_ROLE]
        seen, started, ext_gone = 0, False, None
        while True:
            stop_signals.check()
            rc, seen = self.read_status(sup, recorder, seen)
            if rc is not None:
                if rc == 0:                  # the user's node gets the end message and leaves
                    deadline = time.monotonic() + EXIT_GRACE_S
                    while ext.returncode is None and time.monotonic() < deadline:
                        stop_signals.check()
                        time.sleep(0.05)
                self.external_exit = ext.returncode
                if rc == 0:
                    return 0
                why = self.node_failure(recorder)
                if SILENT_COMMAND not in why:
                    return self.fail(why)
                from hsv_bringup.process import describe_exit
                lead = ('stopped answering' if ext.returncode is None else
                        f'{describe_exit(ext.returncode)} before the run was complete')
                return self.fail(f'{EXTERNAL} node {lead}: {why}')
            now = time.monotonic()
            if not started and any(PLANT_STARTED in line for line in plant.lines()):
                started, self.ready_wall_s = True, now - t0
            code = ext.returncode
            if code not in (None, 0):
                ext_gone = ext_gone or now
                if now - ext_gone > EXIT_GRACE_S:
                    self.external_exit = code
                    return self.fail(self.external_failure(ext))
            failed = [p for p in sup.processes.values()
                      if p is not recorder and p is not ext and p.returncode is not None]
            if failed:
                return self.fail(self.node_failure(failed[0]))
            if not started and now - t0 > self.ready_timeout_s:
                waiting = [line.split(PLANT_WAITING, 1)[1] for line in plant.lines()
                           if PLANT_WAITING in line]
                return self.fail(
                    f'{EXTERNAL} node not ready within {self.ready_timeout_s:g} s '
                    '(--ready-timeout): it never announced "controller" on hsv/run/ready'
                    + (f'; the plant was waiting for: {waiting[-1]}' if waiting else ''))
            if now - t0 > self.run_timeout_s:
                return self.fail(f'run timeout: not complete after {self.run_timeout_s:g} s '
                                 f'(--run-timeout), at t = {self.sim_t:.2f} of '
                                 f'{self.scenario.duration_s:g} s')
            time.sleep(0.05)

    def external_failure(self, ext: Any) -> str:
        from hsv_bringup.process import describe_exit
        last = next((line.strip() for line in reversed(ext.lines('stderr')) if line.strip()),
                    '')
        return (f'{EXTERNAL} node {describe_exit(ext.returncode)} at t = {self.sim_t:.2f} s'
                + (f': {last}' if last else ''))

    def finish(self, code: int) -> int:
        """The outcome in ``external.json`` (and ``metrics.json`` for a complete run)."""
        from hsv_bag.rosbag2 import BagError

        bag = self.run_dir / 'bag'
        if code == EXIT_INTERRUPTED:
            return code
        state = bag_state(bag)
        metrics, timing = None, self.timing()
        if code == 0 and state['error']:
            code = self.fail(state['text'])
        if code == 0:
            try:
                from hsv_bag.runbag import load_run
                from hsv_bringup.results import metrics_of, run_info_of, write_record
                run = load_run(state['bag'])
                m = metrics_of(run)
                metrics = m.as_dict()
                write_record(self.run_dir, run_info_of(run), metrics, timing)
            except (BagError, ValueError) as exc:
                code = self.fail(f'no metrics: {exc}')
        result = {'outcome': 'complete' if code == 0 else 'failed', 'reason': self.reason,
                  'controller': self.name, 'command': self.command, 't_s': self.sim_t,
                  'duration_s': self.scenario.duration_s, 'domain_id': self.domain_id,
                  'external_exit': self.external_exit, 'ready_wall_s': self.ready_wall_s,
                  'bag': state['text'], 'metrics': metrics, 'timing': timing}
        (self.run_dir / RESULT_FILE).write_text(json.dumps(result, indent=2, allow_nan=True)
                                                + '\n')
        return code


def read_result(run_dir: Path) -> dict[str, Any] | None:
    """``external.json`` of a finished run, or None (not run, or interrupted)."""
    try:
        return json.loads((run_dir / RESULT_FILE).read_text())
    except (OSError, ValueError):
        return None


def build_parser() -> ArgumentParser:
    ap = ArgumentParser(prog='external_run', description=__doc__.split('\n\n')[0])
    ap.add_argument('run_dir', metavar='RUN_DIR', help='holds scenario.yaml; receives the run')
    ap.add_argument('--command', required=True, help='the shell command that starts the node')
    ap.add_argument('--name', default=EXTERNAL, help="the controller's name in the results")
    ap.add_argument('--ready-timeout', type=float, default=READY_TIMEOUT_S, metavar='S')
    ap.add_argument('--run-timeout', type=float, default=None, metavar='S')
    ap.add_argument('--watchdog', type=float, default=5.0, metavar='S')
    return ap


def main(argv: list[str] | None = None) -> int:
    stop_signals.defer()
    args = build_parser().parse_args(argv)
    run_dir = Path(args.run_dir)
    domain = None
    try:
        try:
            from hsv_bringup.rosenv import allocate_domain_id, dds_interface
            from hsv_bringup.scenario import load_scenario
            check_timeout(args.ready_timeout, '--ready-timeout')
            check_timeout(args.run_timeout, '--run-timeout')
            if not args.command.strip():
                raise ConfigError('--command is empty: allowed a shell command line')
            scenario = load_scenario(str(run_dir / SCENARIO_FILE), [])
            dds_interface()                      # a bad $HSV_DDS_INTERFACE: one line
            domain = allocate_domain_id()        # never $ROS_DOMAIN_ID: graphs run in parallel
            graph = ExternalGraphRun(scenario, run_dir, domain, args.command, args.name,
                                     args.ready_timeout, args.run_timeout, args.watchdog)
        except (ConfigError, ValueError, OSError, RuntimeError) as exc:
            return command_error('external_run', exc)
        code = graph.run()
    except stop_signals.Interrupted:
        return EXIT_INTERRUPTED
    finally:
        if domain is not None:
            from hsv_bringup.rosenv import release_domain_id
            release_domain_id(domain)
    return EXIT_OK if code == 0 else code


if __name__ == '__main__':
    sys.exit(main())
