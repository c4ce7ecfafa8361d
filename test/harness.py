"""launch_testing habits for plain pytest (launch_testing is not available here), on the
product's own process supervisor (:mod:`hsv_msgs_py.supervisor`).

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
* A test runner started as a background job has SIGINT ignored, and a child would keep that
  across exec (and never stop on the SIGINT a test sends it, as a terminal's Ctrl-C): every
  child starts with SIGINT and SIGTERM at their defaults, unblocked (the supervisor does it).
"""
from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
TEST_DIR = REPO_ROOT / 'test'

from hsv_msgs_py import rosenv  # noqa: E402
from hsv_msgs_py.supervisor import (  # noqa: E402
    ManagedProcess,
    OutputLine,
    Supervisor,
    WaitTimeout,
    remove_dead_fastdds_shm,
)

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

__all__ = ['WaitTimeout', 'OutputLine', 'ManagedProcess', 'TopicRecorder', 'RosProbe',
           'Launcher', 'ros_launch', 'source_pythonpath', 'remove_dead_fastdds_shm']

# Default deadline of every wait: node start (~0.5 s of imports) plus discovery (<= 0.7 s with
# the loopback Fast DDS profile), with room for a loaded CI machine.
DEFAULT_TIMEOUT_S = 10.0
POLL_PERIOD_S = 0.02  # graph polling of the probe
SPIN_PERIOD_S = 0.1  # probe executor wake-up, bounds how long stopping the probe takes


def source_pythonpath() -> list[str]:
    """``test/`` and every Python package directory under ``src/`` (those with a setup.py)."""
    packages = sorted(str(setup.parent) for setup in (REPO_ROOT / 'src').glob('*/setup.py'))
    return [str(TEST_DIR), *packages]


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


class Launcher(Supervisor):
    """The processes of one test, on one ROS domain, and the probe that watches them."""

    def __init__(self, domain_id: int | None = None, *, cwd: Path = REPO_ROOT) -> None:
        super().__init__(domain_id, pythonpath=source_pythonpath(), cwd=cwd)
        self._probe: RosProbe | None = None

    def child_environment(self, extra: Mapping[str, str] | None = None) -> dict[str, str]:
        return self.environment(extra)

    def wait_for_output(self, process: ManagedProcess | str, pattern: Any,
                        timeout_s: float = DEFAULT_TIMEOUT_S,
                        stream: str | None = None) -> Any:
        proc = self.processes[process] if isinstance(process, str) else process
        return proc.wait_for_output(pattern, timeout_s, stream)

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
        try:
            self.shutdown()
            if self._probe is not None:
                self._probe.close()
        finally:
            super().close()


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
