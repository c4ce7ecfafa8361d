"""launch_testing habits for plain pytest (launch_testing is not available here), on the
product's process supervisor (:class:`hsv_bringup.supervisor.Supervisor`).

Processes start in their own session on a ROS domain of their own, the test waits for
readiness with deadlines, asserts while they live (output lines, topics seen from the test
process), then shutdown goes SIGINT -> SIGTERM -> SIGKILL to each process group and the exit
codes are asserted afterwards::

    # conftest.py of your tests: the fixture, on the product's supervisor
    from hsv_bringup.supervisor import Supervisor
    from hsv_testing.launch import launch_fixture

    ros_launch = launch_fixture(Supervisor)

    # test_talker.py
    from std_msgs.msg import String

    def test_talker(ros_launch):
        talker = ros_launch.start_module('talker', 'my_pkg.talker', '--ros-args', '-p', 'rate:=5')
        ros_launch.wait_for_output(talker, r'ready')
        ros_launch.wait_for_message('/chatter', String, lambda m: m.data.startswith('hello'))
        ros_launch.shutdown()
        ros_launch.assert_exit_codes({'talker': 0})

A :class:`Launcher` is a test's view of one supervisor: it starts and stops the processes
through it, and adds the probe node in the test process (:class:`RosProbe`) and the assertions.
The supervisor is passed in (any object with the methods of :class:`SupervisorLike`), because
this package imports none of the product's: every package's own tests use its helpers, so it
depends on none of them. ``Supervisor(pythonpath=[...], cwd=...)`` puts directories on the
children's ``PYTHONPATH`` (e.g. the test directory, for ``python -m`` of a test's own node).

Every wait is bounded, and a failed wait raises an ``AssertionError`` that says what was seen
instead: the supervisor's ``WaitTimeout`` for a process's output or status,
:class:`ProbeTimeout` for a topic or the graph seen by the probe.

Pitfalls handled here:

* The probe (:class:`RosProbe`) spins rclpy's ``SingleThreadedExecutor`` with ``spin_once``
  and a timeout. (``rclpy.experimental.EventsExecutor.spin()`` without a timeout livelocks in
  this rclpy 7.1.6 build: every delivery to that process then blocks, even a ``publish()``
  from another thread to a local subscription.)
* Fast DDS reads its XML profile once per process, at the first participant: the launcher has
  the supervisor give the test process the children's ROS environment before the probe's
  first ``rclpy.init``.
* A process killed by SIGKILL leaves its ``/dev/shm/fastrtps_*`` files behind; at close the
  supervisor removes the ones created during its lifetime whose owner is gone.
* A test runner started as a background job has SIGINT ignored, and a child would keep that
  across exec (and never stop on the SIGINT a test sends it, as a terminal's Ctrl-C): every
  child starts with SIGINT and SIGTERM at their defaults, unblocked (the supervisor does it).
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import pytest

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

__all__ = ['ProbeTimeout', 'TopicRecorder', 'RosProbe', 'SupervisorLike', 'Launcher',
           'launch_fixture', 'DEFAULT_TIMEOUT_S']

# Default deadline of every wait: node start (~0.5 s of imports) plus discovery (<= 0.7 s with
# the loopback Fast DDS profile), with room for a loaded CI machine.
DEFAULT_TIMEOUT_S = 10.0
POLL_PERIOD_S = 0.02  # graph polling of the probe
SPIN_PERIOD_S = 0.1  # probe executor wake-up, bounds how long stopping the probe takes


class ProbeTimeout(AssertionError):
    """A bounded wait of the probe failed (a message, a publisher count, a call on its
    thread); the message says what was seen instead."""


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
        raise ProbeTimeout(f'{self.topic}: no {what} within {timeout_s:g} s; {seen}; '
                          f'publishers on the topic now: {self._count_publishers()}')


class RosProbe:
    """A node inside the test process, on the launcher's domain, spun in a background thread.

    Create it after this process has the children's ROS environment (Fast DDS reads its
    profile once per process, at the first participant): :attr:`Launcher.ros` does that.

    It has its own ``rclpy.Context`` (``rclpy.init(context=..., domain_id=...)``) and installs
    no signal handlers, so pytest keeps its Ctrl-C. Node changes run as executor tasks on the
    spin thread (:meth:`call`); publishing from the test thread is fine.
    """

    def __init__(self, domain_id: int, node_name: str = 'test_probe') -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.domain_id = domain_id
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        # No /rosout publisher: the probe logs nothing through ROS, and its node's teardown
        # then has no part in rcl's process-wide rosout logger map (the test process holds
        # several contexts over its life; a probe's destroy_node once segfaulted in CI).
        self.node: Node = rclpy.create_node(node_name, context=self._context,
                                            enable_rosout=False)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._recorders: dict[str, TopicRecorder] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True, name='test-probe')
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
            raise ProbeTimeout(f'probe: {fn!r} did not run within {timeout_s:g} s')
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
                raise ProbeTimeout(f'{topic}: {seen} {what} after {timeout_s:g} s, expected at '
                                  f'least {count}; topics seen: {topics}')
            time.sleep(POLL_PERIOD_S)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=SPIN_PERIOD_S + DEFAULT_TIMEOUT_S)
        self._executor.remove_node(self.node)
        self._executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
        self._context.try_shutdown()


class SupervisorLike(Protocol):
    """What a :class:`Launcher` uses of its supervisor (:class:`hsv_bringup.supervisor.Supervisor`
    has it all)."""

    domain_id: int
    processes: dict[str, Any]

    def start(self, name: str, argv: Sequence[str], env: Mapping[str, str] | None = None,
              cwd: Any = None) -> Any: ...
    def start_module(self, name: str, module: str, *args: str,
                     env: Mapping[str, str] | None = None) -> Any: ...
    def start_forked(self, name: str, target: Callable[[], int],
                     env: Mapping[str, str] | None = None) -> Any: ...
    def environment(self, extra: Mapping[str, str] | None = None) -> dict[str, str]: ...
    def enter_ros_environment(self) -> None: ...
    def shutdown(self, *args: Any, **kwargs: Any) -> dict[str, int | None]: ...
    @property
    def exit_codes(self) -> dict[str, int | None]: ...
    def report(self) -> str: ...
    def close(self) -> None: ...


class Launcher:
    """The processes of one test, on its supervisor's ROS domain, and the probe that watches
    them. Starting, stopping and the exit codes are the supervisor's; :meth:`close` (or the
    ``with`` block's end) shuts everything down, closes the probe and closes the supervisor."""

    def __init__(self, supervisor: SupervisorLike) -> None:
        self.supervisor = supervisor
        self._probe: RosProbe | None = None
        self._closed = False

    # -- the supervisor's ------------------------------------------------------------------
    @property
    def domain_id(self) -> int:
        return self.supervisor.domain_id

    @property
    def processes(self) -> dict[str, Any]:
        return self.supervisor.processes

    @property
    def exit_codes(self) -> dict[str, int | None]:
        return self.supervisor.exit_codes

    def start(self, name: str, argv: Sequence[str], env: Mapping[str, str] | None = None,
              cwd: Any = None) -> Any:
        """Start ``argv`` as process ``name`` (see the supervisor's ``start``)."""
        return self.supervisor.start(name, argv, env=env, cwd=cwd)

    def start_module(self, name: str, module: str, *args: str,
                     env: Mapping[str, str] | None = None) -> Any:
        """Start ``python -m module args...`` as process ``name``."""
        return self.supervisor.start_module(name, module, *args, env=env)

    def start_forked(self, name: str, target: Callable[[], int],
                     env: Mapping[str, str] | None = None) -> Any:
        """Run ``target()`` in a forked child named ``name``."""
        return self.supervisor.start_forked(name, target, env=env)

    def environment(self, extra: Mapping[str, str] | None = None) -> dict[str, str]:
        """The children's environment."""
        return self.supervisor.environment(extra)

    def shutdown(self, *args: Any, **kwargs: Any) -> dict[str, int | None]:
        """SIGINT, then SIGTERM, then SIGKILL to every process group; the exit codes."""
        return self.supervisor.shutdown(*args, **kwargs)

    def report(self) -> str:
        return self.supervisor.report()

    # -- the test's --------------------------------------------------------------------------
    def wait_for_output(self, process: Any, pattern: Any, timeout_s: float = DEFAULT_TIMEOUT_S,
                        stream: str | None = None) -> Any:
        """The first match of ``pattern`` in the output of ``process`` (or its name)."""
        proc = self.processes[process] if isinstance(process, str) else process
        return proc.wait_for_output(pattern, timeout_s, stream)

    @property
    def ros(self) -> RosProbe:
        """The probe node in the test process (created on first use)."""
        if self._probe is None:
            self.supervisor.enter_ros_environment()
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
        """Shut everything down, close the probe, then the supervisor (which removes dead
        Fast DDS files and frees its domain)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.supervisor.shutdown()
            if self._probe is not None:
                self._probe.close()
        finally:
            self.supervisor.close()

    def __enter__(self) -> Launcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def launch_fixture(new_supervisor: Callable[[], SupervisorLike], name: str = 'ros_launch'
                   ) -> Any:
    """A pytest fixture ``name``: a :class:`Launcher` on ``new_supervisor()`` (a domain of its
    own), always closed after the test. Its teardown prints each process's end and last lines,
    which pytest shows for a failed test. Assign it in a conftest.py (or a test module)."""

    def fixture() -> Iterator[Launcher]:
        launcher = Launcher(new_supervisor())
        try:
            yield launcher
        finally:
            launcher.close()
            if launcher.processes:
                print(f'[{name}] domain {launcher.domain_id}\n{launcher.report()}')

    return pytest.fixture(name=name)(fixture)
