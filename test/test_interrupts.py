"""Ctrl-C at any instant of ``scripts/run.sh``, and clean node logs on every shutdown.

A Ctrl-C in a terminal is SIGINT to the command's process group (the nodes have sessions of
their own: the orchestrator stops them). Whatever the instant (the script's own start, the
interpreter's, the orchestrator's imports, trim and design schedule, the nodes' start-up,
readiness, the loop), the run ends with exit code 130, one line about the interruption and no
traceback, and leaves either no run directory or one whose bag is readable; no node's log holds
an error (a FATAL from a callback that ran while ROS shut down, a failed log publish, a crash),
and no process of the run is left. A complete run's logs are clean too.

The instants are seeded and spread: half counted from the start of the script (0.02-2 s: the
script's own start, the interpreter's and the orchestrator's start-up, before or as the nodes
start), half from the line that says the nodes were started (node start-up, readiness, the
loop). The assertions are the same for every instant; the failure message says which phase
it fell in."""
import os
import random
import re
import signal
import threading
import time
from pathlib import Path

import pytest

from hsv_bag.rosbag2 import open_bag
from hsv_bringup import rosenv
from hsv_msgs_py import stop_signals

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
RUN_SH = str(REPO / 'scripts' / 'run.sh')
LOG_ERROR = re.compile(r'FATAL|ERROR|Traceback|Failed to publish log message|Segmentation fault')
CONSOLE_TRACEBACK = re.compile(r'Traceback|KeyboardInterrupt|Error:|Fatal Python error')
INTERRUPTED = re.compile(r'interrupted', re.IGNORECASE)
NODES_STARTED = r'hsv-run: \d+ nodes in ROS domain'
EXIT_TIMEOUT_S = 60.0        # bound of every wait (a hang fails the test; no speed is asserted)

_rng = random.Random(17)
FROM_START_S = ([0.02 + 0.18 * _rng.random()]                     # the script's own start
                + [0.2 + 1.8 * (i + _rng.random()) / 3 for i in range(3)])   # .. 2 s
AFTER_NODES_S = [1.5 * (i + _rng.random()) / 4 for i in range(4)]         # 0 .. 1.5 s
INSTANTS = ([('start', t) for t in FROM_START_S] + [('nodes', t) for t in AFTER_NODES_S])


def _log_errors(run_dir: Path) -> list[str]:
    return [f'{log.name}: {line}' for log in sorted((run_dir / 'logs').glob('*.log'))
            for line in log.read_text(errors='replace').splitlines() if LOG_ERROR.search(line)]


def _alive_with(arg: str) -> list[int]:
    """Live processes whose command line holds ``arg`` (the forked nodes carry the run's)."""
    pids = []
    for d in Path('/proc').iterdir():
        if d.name.isdigit():
            try:
                stat = (d / 'stat').read_text()
                if stat[stat.rindex(')') + 2] not in 'ZX' and \
                        arg in (d / 'cmdline').read_bytes().decode(errors='replace'):
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


def _wait_exit(proc, timeout_s: float = EXIT_TIMEOUT_S) -> int:
    deadline = time.monotonic() + timeout_s
    while proc.returncode is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.returncode is not None, f'no exit {timeout_s:g} s after Ctrl-C:\n{proc.tail()}'
    proc.finish()
    return proc.returncode


@pytest.mark.parametrize('anchor,delay_s', INSTANTS,
                         ids=[f'{a}+{t:.3f}s' for a, t in INSTANTS])
def test_ctrl_c_at_any_instant_is_one_line_exit_130_and_clean_logs(ros_launch, tmp_path,
                                                                    anchor, delay_s):
    run_dir = tmp_path / 'run'
    run = ros_launch.start('run', [RUN_SH, '--duration', '60', '--out', str(run_dir)])
    t0 = time.monotonic()
    if anchor == 'nodes':
        ros_launch.wait_for_output(run, NODES_STARTED, EXIT_TIMEOUT_S)
        t0 = time.monotonic()
    time.sleep(max(0.0, t0 + delay_s - time.monotonic()))
    run.signal_group(signal.SIGINT)                       # as a terminal's Ctrl-C
    code = _wait_exit(run)
    output = run.output()
    where = 'after the nodes started' if re.search(NODES_STARTED, output) else 'before the nodes'
    context = f'Ctrl-C {where}; output:\n{output[-3000:]}'
    assert code == 130, context
    assert not CONSOLE_TRACEBACK.search(output), context
    if run_dir.exists():
        assert (run_dir / 'bag').exists(), f'a run directory without a bag: ' \
            f'{sorted(p.name for p in run_dir.iterdir())}; {context}'
        open_bag(run_dir / 'bag')                         # readable (possibly empty)
        assert 'bag closed (readable' in output, context
        assert _log_errors(run_dir) == [], context
    assert len([line for line in run.lines() if INTERRUPTED.search(line)]) == 1, context
    assert _alive_with(str(run_dir)) == []               # no node outlives the command


def test_a_complete_run_leaves_clean_node_logs(ros_launch, tmp_path):
    run_dir = tmp_path / 'run'
    run = ros_launch.start('run', [RUN_SH, '--duration', '1', '--out', str(run_dir)])
    code = _wait_exit(run, 120.0)
    assert code == 0, run.tail()
    logs = sorted(p.name for p in (run_dir / 'logs').glob('*.log'))
    assert logs == ['controller.log', 'eso.log', 'plant.log', 'recorder.log', 'reference.log']
    assert _log_errors(run_dir) == []
    for log in logs:        # each node said why it stopped, through ROS, while ROS still ran
        assert re.search(r'\]: stopping: (finished|SIGINT)$',
                         (run_dir / 'logs' / log).read_text().rstrip()), log


@pytest.fixture
def own_stop_signals():
    """Puts back this process's SIGINT/SIGTERM handlers (pytest's) after a test that let
    :mod:`hsv_msgs_py.stop_signals` take them, and forgets the signals it recorded."""
    saved = {s: signal.getsignal(s) for s in stop_signals.STOP_SIGNALS}
    try:
        yield
    finally:
        stop_signals.restore(saved)


def test_a_stop_signal_is_a_flag_also_one_that_arrived_blocked(own_stop_signals):
    signal.pthread_sigmask(signal.SIG_BLOCK, stop_signals.STOP_SIGNALS)   # as run.sh's exec
    signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)     # pending meanwhile
    stop_signals.defer()                                 # takes it over and unblocks it
    assert stop_signals.received() == 'SIGTERM'
    os.kill(os.getpid(), signal.SIGINT)                  # no KeyboardInterrupt: a flag
    with pytest.raises(stop_signals.Interrupted) as exc:
        stop_signals.check()
    assert exc.value.signame == 'SIGTERM'                # the first one names the stop


def _main_interrupted(monkeypatch, capsys, run_dir: Path, **patches) -> tuple[int, list[str]]:
    """hsv-run's main() in this process with a Ctrl-C sent by one of ``patches`` (of the
    node graph's steps, :mod:`hsv_bringup.graph`)."""
    from hsv_bringup import graph
    from hsv_bringup import run as hsv_run
    for name, value in patches.items():
        monkeypatch.setattr(graph, name, value)
    domain = rosenv.allocate_domain_id()
    try:
        code = hsv_run.main(['--duration', '60', '--out', str(run_dir), '--domain-id',
                             str(domain)])
    finally:
        rosenv.release_domain_id(domain)
    return code, capsys.readouterr().err.splitlines()


def _ctrl_c(*_args) -> None:
    os.kill(os.getpid(), signal.SIGINT)


def test_ctrl_c_after_the_run_directory_was_made_removes_it(own_stop_signals, monkeypatch,
                                                            capsys, tmp_path):
    code, err = _main_interrupted(monkeypatch, capsys, tmp_path / 'run', warm_kernels=_ctrl_c)
    assert code == 130
    assert err == ['hsv-run: interrupted (SIGINT) before the nodes started: no run directory '
                   'was kept']
    assert not (tmp_path / 'run').exists()               # it held scenario.yaml, params.yaml


def test_ctrl_c_in_an_empty_out_directory_leaves_it_empty(own_stop_signals, monkeypatch,
                                                          capsys, tmp_path):
    (tmp_path / 'run').mkdir()
    code, err = _main_interrupted(monkeypatch, capsys, tmp_path / 'run', warm_kernels=_ctrl_c)
    assert code == 130
    assert err == [f'hsv-run: interrupted (SIGINT) before the nodes started: {tmp_path / "run"} '
                   'is empty, as it was']
    assert list((tmp_path / 'run').iterdir()) == []


def test_ctrl_c_before_the_recorder_opened_the_bag_removes_the_run_directory(
        own_stop_signals, monkeypatch, capsys, tmp_path):
    """The nodes are started (stand-ins that stop on the supervisor's SIGINT without a bag)
    and the Ctrl-C comes right after: no bag, so no run directory."""
    from hsv_bringup.graph import GraphRun

    def stand_in(_role, _params):
        return lambda: time.sleep(60) or 0

    say = GraphRun.say

    def say_then_ctrl_c(self, text, always=False):
        say(self, text, always)
        if 'nodes in ROS domain' in text:
            _ctrl_c()
    monkeypatch.setattr(GraphRun, 'say', say_then_ctrl_c)
    code, err = _main_interrupted(monkeypatch, capsys, tmp_path / 'run', _node_target=stand_in,
                                  warm_kernels=lambda nodes: None)
    assert code == 130
    assert err[-2:] == ['hsv-run: interrupted (SIGINT): stopping all nodes',
                        'hsv-run: no bag was written (the recorder had not opened it): no run '
                        'directory was kept']
    assert not (tmp_path / 'run').exists()
