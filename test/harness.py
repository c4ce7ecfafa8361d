"""launch_testing habits for plain pytest (launch_testing is not available here).

Processes start in their own session on a ROS domain of their own, the test waits for
readiness with deadlines, asserts while they live (output lines, topics seen from the test
process), then shutdown goes SIGINT -> SIGTERM -> SIGKILL to each process group and the exit
codes are asserted afterwards::

    from std_msgs.msg import String

    def test_talker(ros_launch):
        talker = ros_launch.start_module('talker', 'my_pkg.talker', '--ros-args', '-p', 'rate:=5')
        ros_launch.wait_for_output(talker, r'ready')
        ros_launch.wait_for_message('/chatter', String, lambda m: m.data.startswith('hello'))
        ros_launch.shutdown()
        ros_launch.assert_exit_codes({'talker': 0})

Getting the fixture: ``test/conftest.py`` does ``from harness import ros_launch  # noqa: F401``
(``pytest_plugins`` is not allowed in a non-root conftest), or a test module imports it the
same way. ``test/`` must be on ``sys.path`` (``pythonpath = test`` in pytest.ini, or
``PYTHONPATH=test``).

Every wait is bounded, and a failed wait raises :class:`WaitTimeout` (an ``AssertionError``)
that says what was seen instead. Children get ``hsv_msgs_py.rosenv.ros_environment(domain_id)``
with ``test/`` and every ``src/<package>`` directory prepended to ``PYTHONPATH``, so
``python -m <package>.<module>`` runs from the source tree without a colcon build.

Pitfalls handled here:

* The probe (:class:`RosProbe`) spins rclpy's ``SingleThreadedExecutor`` with ``spin_once``
  and a timeout. (``rclpy.experimental.EventsExecutor.spin()`` without a timeout livelocks in
  this rclpy 7.1.6 build: every delivery to that process then blocks, even a ``publish()``
  from another thread to a local subscription.)
* Fast DDS reads its XML profile once per process, at the first participant: the probe puts
  the profile and discovery variables into ``os.environ`` before its first ``rclpy.init``.
* A process killed by SIGKILL leaves its ``/dev/shm/fastrtps_*`` files behind; at close the
  launcher removes the ones created during its lifetime whose owner is gone.
"""
from __future__ import annotations

import dataclasses
import fcntl
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Mapping, Sequence

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
TEST_DIR = REPO_ROOT / 'test'

try:
    from hsv_msgs_py import rosenv
except ImportError:  # source tree, package not installed
    sys.path.insert(0, str(REPO_ROOT / 'src' / 'hsv_msgs_py'))
    from hsv_msgs_py import rosenv

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

__all__ = ['WaitTimeout', 'OutputLine', 'ManagedProcess', 'TopicRecorder', 'RosProbe',
           'Launcher', 'ros_launch', 'source_pythonpath', 'remove_dead_fastdds_shm']

# Default deadline of every wait: node start (~0.5 s of imports) plus discovery (<= 0.7 s with
# config/fastdds_localhost.xml), with room for a loaded CI machine.
DEFAULT_TIMEOUT_S = 10.0
# Shutdown phases, as in launch: time allowed after SIGINT, then after SIGTERM, then SIGKILL.
SIGINT_TIMEOUT_S = 5.0
SIGTERM_TIMEOUT_S = 3.0
SIGKILL_TIMEOUT_S = 2.0
POLL_PERIOD_S = 0.02  # process liveness polling during shutdown
SPIN_PERIOD_S = 0.1  # probe executor wake-up, bounds how long stopping the probe takes
TAIL_LINES = 20  # output lines quoted in failure messages

SHM_DIR = Path('/dev/shm')


class WaitTimeout(AssertionError):
    """A bounded wait failed; the message says what was seen instead."""


@dataclasses.dataclass(frozen=True)
class OutputLine:
    stream: str  # 'stdout' or 'stderr'
    text: str  # without the line ending


def source_pythonpath() -> list[str]:
    """``test/`` and every Python package directory under ``src/`` (those with a setup.py)."""
    packages = sorted(str(setup.parent) for setup in (REPO_ROOT / 'src').glob('*/setup.py'))
    return [str(TEST_DIR), *packages]


def _group_members(pgid: int) -> list[int]:
    """Pids of the live (non-zombie) processes in process group ``pgid`` (Linux /proc)."""
    members = []
    for entry in os.scandir('/proc'):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, 'stat').read_text()
        except OSError:  # exited meanwhile
            continue
        state, _ppid, pgrp = stat[stat.rindex(')') + 2:].split()[:3]  # comm may hold spaces
        if int(pgrp) == pgid and state not in ('Z', 'X'):
            members.append(int(entry.name))
    return members


class ManagedProcess:
    """A child process in its own session, its output captured line by line."""

    def __init__(self, name: str, argv: Sequence[str], env: Mapping[str, str], cwd: Path) -> None:
        self.name = name
        self.argv = tuple(argv)
        self.stopped_by: str | None = None  # last signal sent by shutdown(); None if not sent
        self._lines: list[OutputLine] = []
        self._open_streams = 2
        self._changed = threading.Condition()
        # start_new_session: pid == pgid, so signals reach the children too, and a Ctrl-C
        # in the terminal reaches only pytest, which then shuts the processes down in order.
        self.popen = subprocess.Popen(
            self.argv, env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
        self._readers = [
            threading.Thread(target=self._read, args=(stream, pipe), daemon=True,
                             name=f'{name}-{stream}')
            for stream, pipe in (('stdout', self.popen.stdout), ('stderr', self.popen.stderr))]
        for reader in self._readers:
            reader.start()

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        """Exit code (negative: killed by that signal), or None while running."""
        return self.popen.poll()

    def _read(self, stream: str, pipe: Any) -> None:
        with pipe:
            for raw in iter(pipe.readline, b''):
                line = OutputLine(stream, raw.decode('utf-8', 'replace').rstrip('\r\n'))
                with self._changed:
                    self._lines.append(line)
                    self._changed.notify_all()
        with self._changed:
            self._open_streams -= 1
            self._changed.notify_all()

    def lines(self, stream: str | None = None) -> list[str]:
        """Output lines so far, of one stream or (default) both in arrival order."""
        with self._changed:
            return [line.text for line in self._lines if stream in (None, line.stream)]

    def output(self, stream: str | None = None) -> str:
        return '\n'.join(self.lines(stream))

    def tail(self, n: int = TAIL_LINES) -> str:
        """The last ``n`` lines, tagged with their stream, for failure messages."""
        with self._changed:
            last = self._lines[-n:]
        if not last:
            return '    (no output)'
        return '\n'.join(f'    [{line.stream}] {line.text}' for line in last)

    def describe(self) -> str:
        code = self.returncode
        if code is None:
            return f'{self.name} (pid {self.pid}) is running'
        how = f' after {self.stopped_by}' if self.stopped_by else ''
        return f'{self.name} (pid {self.pid}) exited with code {code}{how}'

    def wait_for_output(self, pattern: str | re.Pattern[str], timeout_s: float = DEFAULT_TIMEOUT_S,
                        stream: str | None = None) -> re.Match[str]:
        """Return the first match of ``pattern`` in an output line, waiting up to ``timeout_s``.

        Searches everything printed since the start. Fails early if the process closes its
        output (i.e. exits) without printing a matching line.
        """
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        checked = 0
        with self._changed:
            while True:
                for line in self._lines[checked:]:
                    match = regex.search(line.text) if stream in (None, line.stream) else None
                    if match:
                        return match
                checked = len(self._lines)
                remaining = deadline - time.monotonic()
                if self._open_streams == 0 or remaining <= 0:
                    break
                self._changed.wait(remaining)
        if self._open_streams == 0:
            try:  # the output closes just before the exit code is available
                self.popen.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                pass
            why = 'its output closed before a match'
        else:
            why = f'no match within {timeout_s:g} s'
        raise WaitTimeout(f'{self.name}: waiting for output {regex.pattern!r}: {why}; '
                          f'{self.describe()}; last lines:\n{self.tail()}')

    def group_alive(self) -> bool:
        """True while the process or any other member of its process group is alive."""
        return self.popen.poll() is None or bool(_group_members(self.pid))

    def signal_group(self, sig: signal.Signals) -> None:
        self.stopped_by = sig.name
        try:
            os.killpg(self.pid, sig)
        except ProcessLookupError:  # the whole group is gone already
            pass

    def _finish(self) -> None:
        """Reap the process and let the readers drain the pipes (after the group is gone)."""
        try:
            self.popen.wait(timeout=SIGKILL_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            pass
        for reader in self._readers:
            reader.join(timeout=1.0)


class TopicRecorder:
    """Every message received on one topic by the probe, in arrival order."""

    def __init__(self, topic: str, count_publishers: Callable[[], int]) -> None:
        self.topic = topic
        self._count_publishers = count_publishers
        self._messages: list[Any] = []
        self._changed = threading.Condition()

    def _on_message(self, msg: Any) -> None:
        with self._changed:
            self._messages.append(msg)
            self._changed.notify_all()

    @property
    def messages(self) -> list[Any]:
        with self._changed:
            return list(self._messages)

    def wait_for(self, predicate: Callable[[Any], bool] | None = None,
                 timeout_s: float = DEFAULT_TIMEOUT_S, start_index: int = 0) -> Any:
        """Return the first message from ``start_index`` on for which ``predicate`` holds."""
        deadline = time.monotonic() + timeout_s
        checked = start_index
        with self._changed:
            while True:
                for msg in self._messages[checked:]:
                    if predicate is None or predicate(msg):
                        return msg
                checked = max(checked, len(self._messages))
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._changed.wait(remaining)
            received = len(self._messages) - start_index
            last = repr(self._messages[-1])[:300] if received > 0 else None
        what = 'a message' if predicate is None else 'a message matching the predicate'
        seen = f'{received} received, the last: {last}' if last else 'none received'
        raise WaitTimeout(f'{self.topic}: no {what} within {timeout_s:g} s; {seen}; '
                          f'publishers on the topic now: {self._count_publishers()}')


class RosProbe:
    """A node inside the test process, on the launcher's domain, spun in a background thread.

    It has its own ``rclpy.Context`` (``rclpy.init(context=..., domain_id=...)``) and installs
    no signal handlers, so pytest keeps its Ctrl-C. Node changes run as executor tasks on the
    spin thread (:meth:`call`); publishing from the test thread is fine.
    """

    def __init__(self, domain_id: int, node_name: str = 'harness_probe') -> None:
        _prepare_test_process_environment(domain_id)
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.domain_id = domain_id
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node: Node = rclpy.create_node(node_name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._recorders: dict[str, TopicRecorder] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True, name='harness-probe')
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self._context.ok():
            self._executor.spin_once(timeout_sec=SPIN_PERIOD_S)

    def call(self, fn: Callable[..., Any], *args: Any,
             timeout_s: float = DEFAULT_TIMEOUT_S) -> Any:
        """Run ``fn(*args)`` on the spin thread and return its result."""
        done = threading.Event()
        task = self._executor.create_task(fn, *args)
        task.add_done_callback(lambda _: done.set())
        if not done.wait(timeout_s):
            raise WaitTimeout(f'probe: {fn!r} did not run within {timeout_s:g} s')
        return task.result()

    def create_publisher(self, msg_type: Any, topic: str, qos: QoSProfile | int = 10) -> Any:
        """A publisher on the probe node, e.g. to feed a node under test."""
        return self.call(self.node.create_publisher, msg_type, topic, qos)

    def subscribe(self, topic: str, msg_type: Any, qos: QoSProfile | None = None,
                  raw: bool = False) -> TopicRecorder:
        """Start recording ``topic`` (once per topic; later calls return the same recorder).

        The default QoS is BEST_EFFORT, VOLATILE, KEEP_LAST 100: it matches every publisher
        (reliable or not, volatile or transient-local) and never slows a reliable one down.
        Pass a RELIABLE / TRANSIENT_LOCAL profile to receive latched samples.
        """
        if topic in self._recorders:
            return self._recorders[topic]
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        qos = qos or QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        recorder = TopicRecorder(topic, lambda: self.node.count_publishers(topic))
        self.call(lambda: self.node.create_subscription(
            msg_type, topic, recorder._on_message, qos, raw=raw))
        self._recorders[topic] = recorder
        return recorder

    def wait_for_message(self, topic: str, msg_type: Any,
                         predicate: Callable[[Any], bool] | None = None,
                         timeout_s: float = DEFAULT_TIMEOUT_S,
                         qos: QoSProfile | None = None) -> Any:
        """The first message on ``topic`` since its recording began that matches ``predicate``."""
        return self.subscribe(topic, msg_type, qos).wait_for(predicate, timeout_s)

    def wait_for_publishers(self, topic: str, count: int = 1,
                            timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        self._wait_for_graph(topic, count, timeout_s, self.node.count_publishers, 'publishers')

    def wait_for_subscribers(self, topic: str, count: int = 1,
                             timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        self._wait_for_graph(topic, count, timeout_s, self.node.count_subscribers, 'subscribers')

    def _wait_for_graph(self, topic: str, count: int, timeout_s: float,
                        counter: Callable[[str], int], what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while (seen := counter(topic)) < count:
            if time.monotonic() > deadline:
                topics = sorted(name for name, _ in self.node.get_topic_names_and_types())
                raise WaitTimeout(f'{topic}: {seen} {what} after {timeout_s:g} s, expected at '
                                  f'least {count}; topics seen: {topics}')
            time.sleep(POLL_PERIOD_S)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=SPIN_PERIOD_S + DEFAULT_TIMEOUT_S)
        self._executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
        self._context.try_shutdown()


def _prepare_test_process_environment(domain_id: int) -> None:
    """Give this (test) process the ROS environment, before its first participant exists."""
    wanted = rosenv.ros_environment(domain_id)
    for name in rosenv.REMOVED_VARIABLES:
        os.environ.pop(name, None)
    for name in (*rosenv.FIXED_VARIABLES, *rosenv.PROFILE_VARIABLES):  # the domain id is
        os.environ[name] = wanted[name]  # passed to rclpy.init, not taken from the environment


def _fastdds_shm_names() -> set[str]:
    try:
        return {name for name in os.listdir(SHM_DIR)
                if name.startswith(('fastrtps_', 'sem.fastrtps_'))}
    except FileNotFoundError:
        return set()


def _lock_is_held(path: Path) -> bool:
    """True if another open file holds a flock on ``path`` (Fast DDS's owner-alive marker)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # also drops our lock, if we got it
    return False


def remove_dead_fastdds_shm(candidates: set[str]) -> list[str]:
    """Delete those of ``candidates`` (names in /dev/shm) left behind by dead Fast DDS processes.

    Each Fast DDS segment ``fastrtps_<id>`` and port ``fastrtps_port<N>`` has a lock file
    ``<name>_el`` that its owner keeps flock-ed while it lives. When that lock is free we take
    it ourselves while deleting the files (and a port's ``sem.<name>_mutex``), so a process
    that starts meanwhile sees the port as busy instead of losing it. Pass only names that
    appeared during your own run: this never looks at anything else.
    """
    removed = []
    lock_names = (n for n in candidates if n.startswith('fastrtps_') and n.endswith('_el'))
    for lock_name in sorted(lock_names):
        base = lock_name[:-len('_el')]
        try:
            fd = os.open(SHM_DIR / lock_name, os.O_RDONLY)
        except FileNotFoundError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # the owner is alive
            os.close(fd)
            continue
        try:
            for name in (base, f'sem.{base}_mutex', lock_name):
                if name in candidates:
                    try:
                        (SHM_DIR / name).unlink()
                        removed.append(name)
                    except FileNotFoundError:
                        pass
        finally:
            os.close(fd)
    return removed


class Launcher:
    """The processes of one test, on one ROS domain, and the probe that watches them."""

    def __init__(self, domain_id: int | None = None, *, cwd: Path = REPO_ROOT) -> None:
        self._owns_domain = domain_id is None
        self.domain_id = rosenv.allocate_domain_id() if domain_id is None else domain_id
        self.cwd = cwd
        self.processes: dict[str, ManagedProcess] = {}
        self._probe: RosProbe | None = None
        self._shm_before = _fastdds_shm_names()
        self._closed = False

    # -- processes -------------------------------------------------------------------------

    def child_environment(self, extra: Mapping[str, str] | None = None) -> dict[str, str]:
        env = rosenv.ros_environment(self.domain_id)
        env['PYTHONPATH'] = os.pathsep.join(
            [*source_pythonpath(), *filter(None, [env.get('PYTHONPATH')])])
        env.update(extra or {})
        return env

    def start(self, name: str, argv: Sequence[str], *, env: Mapping[str, str] | None = None,
              cwd: Path | None = None) -> ManagedProcess:
        """Start ``argv`` as process ``name`` (unique per test); ``env`` adds or overrides."""
        if name in self.processes:
            raise ValueError(f'a process named {name!r} was already started')
        process = ManagedProcess(name, argv, self.child_environment(env), cwd or self.cwd)
        self.processes[name] = process
        return process

    def start_module(self, name: str, module: str, *args: str,
                     env: Mapping[str, str] | None = None) -> ManagedProcess:
        """Start ``python -m module args...`` with this interpreter."""
        return self.start(name, [sys.executable, '-m', module, *args], env=env)

    def _process(self, process: ManagedProcess | str) -> ManagedProcess:
        return self.processes[process] if isinstance(process, str) else process

    def wait_for_output(self, process: ManagedProcess | str, pattern: str | re.Pattern[str],
                        timeout_s: float = DEFAULT_TIMEOUT_S,
                        stream: str | None = None) -> re.Match[str]:
        return self._process(process).wait_for_output(pattern, timeout_s, stream)

    # -- topics ----------------------------------------------------------------------------

    @property
    def ros(self) -> RosProbe:
        """The probe node in the test process (created on first use)."""
        if self._probe is None:
            self._probe = RosProbe(self.domain_id)
        return self._probe

    def wait_for_message(self, topic: str, msg_type: Any,
                         predicate: Callable[[Any], bool] | None = None,
                         timeout_s: float = DEFAULT_TIMEOUT_S,
                         qos: QoSProfile | None = None) -> Any:
        return self.ros.wait_for_message(topic, msg_type, predicate, timeout_s, qos)

    # -- shutdown --------------------------------------------------------------------------

    def shutdown(self, sigint_timeout_s: float = SIGINT_TIMEOUT_S,
                 sigterm_timeout_s: float = SIGTERM_TIMEOUT_S) -> dict[str, int | None]:
        """Stop every process group: SIGINT, then SIGTERM, then SIGKILL; return the exit codes.

        Each phase signals the groups still alive and waits for them up to its timeout, so
        well-behaved processes stop in parallel. Idempotent.
        """
        pending = [p for p in self.processes.values() if p.group_alive()]
        phases = ((signal.SIGINT, sigint_timeout_s), (signal.SIGTERM, sigterm_timeout_s),
                  (signal.SIGKILL, SIGKILL_TIMEOUT_S))
        for sig, timeout_s in phases:
            if not pending:
                break
            for process in pending:
                process.signal_group(sig)
            deadline = time.monotonic() + timeout_s
            while pending and time.monotonic() < deadline:
                time.sleep(POLL_PERIOD_S)
                pending = [p for p in pending if p.group_alive()]
        for process in self.processes.values():
            process._finish()
        return self.exit_codes

    @property
    def exit_codes(self) -> dict[str, int | None]:
        """Exit code of every started process (None while it runs; negative: killed by signal)."""
        return {name: p.returncode for name, p in self.processes.items()}

    def assert_exit_codes(self, expected: Mapping[str, int] | None = None) -> None:
        """Assert exit codes after :meth:`shutdown`; ``None`` means every process exited 0."""
        expected = {name: 0 for name in self.processes} if expected is None else expected
        problems = []
        for name, code in expected.items():
            if name not in self.processes:
                problems.append(f'{name}: never started (started: {sorted(self.processes)})')
                continue
            process = self.processes[name]
            if process.returncode != code:
                problems.append(f'{name}: expected exit code {code}, but {process.describe()};'
                                f' last lines:\n{process.tail()}')
        assert not problems, 'exit codes:\n' + '\n'.join(problems)

    def close(self) -> None:
        """Shut everything down, close the probe, remove dead Fast DDS files, free the domain."""
        if self._closed:
            return
        self._closed = True
        try:
            self.shutdown()
            if self._probe is not None:
                self._probe.close()
            new_files = _fastdds_shm_names() - self._shm_before
            remove_dead_fastdds_shm(new_files)
        finally:
            if self._owns_domain:
                rosenv.release_domain_id(self.domain_id)

    def report(self) -> str:
        """One paragraph per process: how it ended and its last lines (printed at teardown)."""
        return '\n'.join(f'{p.describe()}; last lines:\n{p.tail()}'
                         for p in self.processes.values())

    def __enter__(self) -> Launcher:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


@pytest.fixture
def ros_launch() -> Iterator[Launcher]:
    """A :class:`Launcher` on a domain of its own, always shut down and closed after the test.

    The teardown prints each process's end and last lines: pytest shows them for a failed test.
    """
    launcher = Launcher()
    try:
        yield launcher
    finally:
        launcher.close()
        if launcher.processes:
            print(f'[ros_launch] domain {launcher.domain_id}\n{launcher.report()}')
