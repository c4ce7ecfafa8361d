"""rclpy plumbing shared by every node: parameters from config dataclasses, readiness, main().

Nodes stay thin: they declare their configuration dataclass as ROS parameters
(:func:`declare_config`, read-only: a running loop cannot change them, so a ``set_parameters``
is refused with the reason), build their ROS-free core from it, wire subscriptions to the core,
encode what the core returns and publish it. Lock-step: nodes compute in subscription
callbacks and copy the sample's stamp; there is no loop timer. Every node class takes rclpy's
usual keyword arguments (``context``, ``parameter_overrides``, ...), so several nodes can run in
one process on one executor (tests do); :func:`run_node` is the process main.

Exit codes of the product's processes: one table, in :mod:`hsv_msgs_py.status`.
"""
from __future__ import annotations

import dataclasses
import faulthandler
import sys
import time
import typing
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from hsv_msgs_py import config as C
from hsv_msgs_py import status, stop_signals
from hsv_msgs_py import topics as T
from hsv_msgs_py.exit_deadline import ExitDeadline
from hsv_msgs_py.status import (  # noqa: F401
    EXIT_CONFIG,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_LOOP,
    EXIT_OK,
    EXIT_WATCHDOG,
)

SPIN_PERIOD_S = 0.1   # longest wait of the spin loop for an event: bounds how late a stop is seen
# A node's close (a recorder closing its bag) still running this long (past the supervisor's
# SIGINT wait, before its SIGKILL) dumps its threads' stacks to the log.
STOP_STALL_DUMP_S = 6.0
# The ROS teardown after it (executor, node, context; the work is closed): a stall dumps the
# stacks after TEARDOWN_DUMP_S and ends the process with its exit code after TEARDOWN_EXIT_S,
# within the supervisor's SIGINT wait (hsv_bringup.supervisor.SIGINT_TIMEOUT_S = 5 s).
TEARDOWN_DUMP_S = 2.0
TEARDOWN_EXIT_S = 3.0


class NodeFailure(RuntimeError):
    """A node must stop with a one-line error and exit code ``code``."""

    def __init__(self, message: str, code: int = EXIT_LOOP) -> None:
        super().__init__(message)
        self.code = code


_ARRAY_TYPES = {float: ParameterType.PARAMETER_DOUBLE_ARRAY,
                int: ParameterType.PARAMETER_INTEGER_ARRAY}
_SCALAR_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
                 bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING}


def _leaves(cls: type, prefix: str = '') -> list[tuple[str, Any, C.FieldSpec | None, Any]]:
    """(flat name, type hint, spec, default) of every leaf field of a config dataclass (the
    default :data:`~hsv_msgs_py.config.REQUIRED` for a field without one)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            out.extend(_leaves(hint, f'{prefix}{f.name}.'))
        else:
            out.append((prefix + f.name, hint, f.metadata.get('spec'), C.field_default(f)))
    return out


def _descriptor(name: str, hint: Any, spec: C.FieldSpec | None) -> ParameterDescriptor:
    desc = ParameterDescriptor(name=name, read_only=True)
    if spec is not None:
        desc.description = f'{spec.doc} [{spec.unit or "-"}]; allowed {spec.allowed()}'
        desc.additional_constraints = f'allowed {spec.allowed()}; fixed for the run (read-only)'
        # ROS ranges are closed; a half-open or one-sided range gets its finite end(s), the
        # open end being checked by the config dataclass (with a one-line error).
        if spec.lo is not None or spec.hi is not None:
            if hint is float:
                lo = float(spec.lo) if spec.lo is not None else -1.7976931348623157e308
                hi = float(spec.hi) if spec.hi is not None else 1.7976931348623157e308
                desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi,
                                                                step=0.0)]
            elif hint is int:
                lo = int(spec.lo) if spec.lo is not None else -(2 ** 63)
                hi = int(spec.hi) if spec.hi is not None else 2 ** 63 - 1
                desc.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    if typing.get_origin(hint) is tuple:
        desc.type = _ARRAY_TYPES[typing.get_args(hint)[0]]
    else:
        desc.type = _SCALAR_TYPES[hint]
    return desc


def declare_config(node: Node, cls: type) -> Any:
    """Declare every field of ``cls`` as a ROS parameter and build the validated config.

    Raises :class:`NodeFailure` (exit code 2) with a one-line message naming the parameter,
    its value and what is allowed, or the required parameter (a field declared with
    :data:`~hsv_msgs_py.config.REQUIRED`: declared with its type and no default value) that was
    not given.
    """
    values: dict[str, Any] = {}
    for name, hint, spec, default in _leaves(cls):
        desc = _descriptor(name, hint, spec)
        empty = isinstance(default, tuple) and not default   # rclpy types [] as a byte array
        if default is C.REQUIRED or empty:
            value = Parameter.Type(desc.type)      # statically typed, no default value
        else:
            value = list(default) if isinstance(default, tuple) else default
        allowed = spec.allowed() if spec else 'see the descriptor'
        try:
            param = node.declare_parameter(name, value, desc)
        except InvalidParameterValueException:   # outside the descriptor's range: said as the
            given = _given_value(node, name)     # config check says it
            raise NodeFailure(f'parameter {name} = {given!r} is out of range: allowed {allowed}',
                              EXIT_CONFIG) from None
        except Exception as exc:  # rclpy: a type mismatch ...
            raise NodeFailure(f'parameter {name}: {_first_line(exc)} (allowed {allowed})',
                              EXIT_CONFIG) from None
        v = param.value
        if v is None:
            if empty:
                values[name] = ()
            continue                # a required parameter not given: from_flat names it
        values[name] = tuple(v) if isinstance(v, (list, tuple)) or hasattr(v, 'tolist') else v
    try:
        cfg = C.from_flat(cls, values)
    except C.ConfigError as exc:
        raise NodeFailure(f'parameter {exc}', EXIT_CONFIG) from None
    node.get_logger().info('parameters: ' + ', '.join(
        f'{k}={v!r}' for k, v in C.flatten(cfg).items() if not isinstance(v, str) or len(v) < 80))
    return cfg


def _given_value(node: Node, name: str) -> Any:
    """The value the parameter file or the command line gave ``name``, read through rclpy's
    public API: a declaration its descriptor's range rejected leaves the parameter undeclared,
    and declaring it again, dynamically typed and without a range, returns that value."""
    return node.declare_parameter(name, None, ParameterDescriptor(dynamic_typing=True)).value


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


class ReadyGate:
    """Publishes the node's ``role`` on ``hsv/run/ready`` once its endpoints are all matched.

    ``publishers`` maps each publisher to the number of subscriptions it must see, and
    ``subscriptions`` each subscription to the number of publishers. Call :meth:`poll` from
    :meth:`HsvNode.poll` (it checks at most every 20 ms of wall time).
    """

    def __init__(self, node: Node, publishers: Sequence[tuple[Any, int]],
                 subscriptions: Sequence[tuple[Any, int]], role: str,
                 on_ready: Callable[[], None] | None = None) -> None:
        from std_msgs.msg import String

        self._node = node
        self._pubs = list(publishers)
        self._subs = list(subscriptions)
        self._on_ready = on_ready
        self._ready_pub = node.create_publisher(String, T.READY.name,
                                                T.qos_profile(T.READY.qos))
        self._msg = String(data=role)
        self.ready = False
        self._next_check = 0.0

    def missing(self) -> list[str]:
        out = [f'{p.topic_name} has {p.get_subscription_count()}/{n} subscribers'
               for p, n in self._pubs if p.get_subscription_count() < n]
        out += [f'{s.topic_name} has {s.get_publisher_count()}/{n} publishers'
                for s, n in self._subs if s.get_publisher_count() < n]
        return out

    def poll(self) -> None:
        now = time.monotonic()
        if self.ready or now < self._next_check:
            return
        self._next_check = now + 0.02
        if self.missing():
            return
        self.ready = True
        self._ready_pub.publish(self._msg)
        self._node.get_logger().info(f'ready: all endpoints matched, announced '
                                     f'{self._msg.data!r} on {T.READY.name}')
        status.report('ready', role=self._msg.data)
        if self._on_ready is not None:
            self._on_ready()


class StampSync:
    """Pairs one message per input for the same stamp and calls back once all are there.

    Lock-step means at most one stamp is in flight; a stamp at or before the last one handled,
    or a second message of one input for the same stamp, is a protocol violation.
    """

    def __init__(self, inputs: Sequence[str], callback: Callable[..., None]) -> None:
        self._inputs = tuple(inputs)
        self._callback = callback
        self._pending: dict[int, dict[str, Any]] = {}
        self._last_ns = -1

    def put(self, name: str, topic: str, t_ns: int, data: Any) -> None:
        """Add input ``name`` (from ``topic``) for stamp ``t_ns``; ``data`` is passed on."""
        if t_ns <= self._last_ns:
            raise NodeFailure(f'out-of-order message on {topic}: stamp t = {T.seconds(t_ns):.6f} '
                              f's after t = {T.seconds(self._last_ns):.6f} s was handled')
        slot = self._pending.setdefault(t_ns, {})
        if name in slot:
            raise NodeFailure(f'duplicate message on {topic} for t = {T.seconds(t_ns):.6f} s')
        slot[name] = data
        if len(slot) == len(self._inputs):
            del self._pending[t_ns]
            self._last_ns = t_ns
            self._callback(t_ns, *(slot[n] for n in self._inputs))


def loop_qos() -> Any:
    return T.qos_profile(T.QOS_LOOP)


class HsvNode(Node):
    """A node whose callbacks never raise: failures and completion are flags :func:`run_node`
    checks between events (an exception escaping an rclpy callback prints a FATAL traceback,
    and the EventsExecutor cannot be stopped from inside a callback). Keyword arguments go to
    rclpy's ``Node`` (``context``, ``parameter_overrides``, ``namespace`` ...)."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.failure: NodeFailure | None = None
        self.finished = False

    def fail(self, message: str, code: int = EXIT_LOOP) -> None:
        if self.failure is None:
            self.failure = NodeFailure(message, code)
            self.get_logger().error(message)

    def finish(self) -> None:
        """The node's job is done: stop spinning and exit 0."""
        self.finished = True

    def guard(self, fn: Callable[..., None]) -> Callable[..., None]:
        """Wrap a callback: LoopDataError/NodeFailure/ValueError become :attr:`failure`."""
        def wrapped(*args: Any) -> None:
            if self.failure is not None or self.finished:
                return
            try:
                fn(*args)
            except NodeFailure as exc:
                self.fail(str(exc), exc.code)
            except (T.LoopDataError, ValueError) as exc:
                self.fail(str(exc), EXIT_LOOP)
        return wrapped

    def poll(self) -> None:
        """Wall-clock housekeeping, called between executor events (override)."""

    def close(self) -> None:
        """Release resources on every exit path (override)."""


class LoopInputs:
    """The three inputs of a controller, paired by stamp: for a user's controller node.

    Subscribes (loop QoS, serialized) to ``hsv/reference``, ``hsv/measured`` and
    ``hsv/eso/estimate`` and calls ``on_sample(t_ns, reference, measured, estimate)`` once all
    three of stamp t_k are in, with ``reference`` = (φ_r, φ̇_r, φ̈_r), ``measured`` = (t_ns, φ, ω,
    applied fin, fin rate) and ``estimate`` = (x̂1, x̂2, f̂, b0). ``subscriptions`` are for the
    :class:`ReadyGate` (one publisher each).
    """

    def __init__(self, node: HsvNode, on_sample: Callable[..., None]) -> None:
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        self.sync = StampSync(('reference', 'measured', 'estimate'), on_sample)
        qos = loop_qos()
        self.subscriptions = [
            node.create_subscription(JointTrajectory, T.REFERENCE.name,
                                     node.guard(self._on_reference), qos, raw=True),
            node.create_subscription(JointState, T.MEASURED.name,
                                     node.guard(self._on_measured), qos, raw=True),
            node.create_subscription(JointState, T.ESTIMATE.name,
                                     node.guard(self._on_estimate), qos, raw=True),
        ]

    def _on_reference(self, raw: bytes) -> None:
        t_ns, ref = T.reference_from_raw(raw)
        self.sync.put('reference', T.REFERENCE.name, t_ns, ref)

    def _on_measured(self, raw: bytes) -> None:
        m = T.measured_from_raw(raw)
        self.sync.put('measured', T.MEASURED.name, m[0], m)

    def _on_estimate(self, raw: bytes) -> None:
        t_ns, est = T.named_from_raw(T.ESTIMATE, raw, T.ESTIMATE_FIELDS)
        self.sync.put('estimate', T.ESTIMATE.name, t_ns, est)


def run_node(factory: Callable[..., HsvNode], args: Sequence[str] | None = None,
             name: str = 'node') -> int:
    """The Jazzy main: init, spin an EventsExecutor, clean exit on Ctrl-C / SIGTERM.

    Stopping happens in one order, on this thread: a stop signal only sets a flag
    (:mod:`hsv_msgs_py.stop_signals`; rclpy's own handlers are not installed, they would shut
    the context down from another thread while a callback still publishes on it), the spin loop
    sees it between events, then the node closes (a recorder its bag) and logs its last line
    while ROS still runs, a failure's one-line error is printed, then the node is detached
    from the executor and destroyed with its publishers, then the context is shut down (that
    teardown under an exit deadline: :func:`_teardown`). The executor is driven with
    ``spin_once`` so that the flag, :attr:`HsvNode.failure` and :attr:`HsvNode.finished` are
    seen between events. Returns the exit code: 0 on a stop signal or when the node finished,
    the failure's code (one-line error on stderr) otherwise.
    """
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    # From here on SIGINT/SIGTERM set a flag (in whichever thread the kernel delivers them):
    # one arriving while ROS starts or the node is built (a recorder creating its bag) is
    # handled once the node exists and can be closed, never half-way.
    stop_signals.defer()
    if stop_signals.received():
        stop_signals.ignore()
        return EXIT_OK                 # stopped before ROS started: nothing to close
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:   # e.g. RCLError: a --params-file that does not parse
        stop_signals.ignore()
        print(f'{_node_name(args, name)}: error: could not start ROS: {_first_line(exc)}',
              file=sys.stderr, flush=True)
        return EXIT_CONFIG
    node = None
    executor = None
    failure: NodeFailure | None = None
    crashed = True   # until the spin ends by one of the ways below (else: a traceback, exit 1)
    try:
        node = factory()
        name = node.get_name()
        node.get_logger().info('started')
        executor = EventsExecutor()
        executor.add_node(node)
        while (rclpy.ok() and stop_signals.received() is None and node.failure is None
               and not node.finished):
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
            node.poll()
        failure = node.failure
        crashed = False
    except ExternalShutdownException:   # rclpy.shutdown() called by a callback
        crashed = False
    except NodeFailure as exc:
        failure = exc
        crashed = False
    except (C.ConfigError, ValueError) as exc:   # building the node's core from its config
        failure = NodeFailure(_first_line(exc), EXIT_CONFIG)
        crashed = False
    finally:
        stop_signals.ignore()
        closed = False
        try:
            _close(node)
            closed = True
        finally:   # a close that raised is a crash too, and ROS still comes down
            code = (EXIT_FAILED if crashed or not closed else
                    failure.code if failure is not None else EXIT_OK)
            if failure is not None:   # said before the teardown: a stalled one cannot eat it
                if node is None:
                    name = _node_name(args, name)
                print(f'{name}: error: {failure}', file=sys.stderr, flush=True)
                status.report('failed', reason=str(failure), code=failure.code)
            _teardown(node, executor, code)
    return code


def _close(node: HsvNode | None) -> None:
    """Close the node's work (a recorder its bag) and log its last line while ROS still runs.

    Stop signals are ignored from here on (the caller does it first): stopping is under way,
    and a node run as a program (``python -m``) then exits 0 even when a supervisor's SIGINT
    reaches it during the interpreter's teardown (which puts Python-level handlers back to the
    default, fatal action). A close that stalls (seen once under full CPU load) dumps every
    thread's stack to the log after STOP_STALL_DUMP_S, so the stall names its place.
    """
    if node is None:
        return
    faulthandler.dump_traceback_later(STOP_STALL_DUMP_S)
    try:
        why = stop_signals.received()
        node.get_logger().info('stopping: ' + ('failed' if node.failure else
                                               'finished' if node.finished else
                                               why or 'shut down'))
        node.close()
    finally:
        faulthandler.cancel_dump_traceback_later()


def _teardown(node: HsvNode | None, executor: Any, code: int) -> None:
    """Detach and destroy the node, then shut ROS down: no callback runs and nothing logs
    through ROS once its context is gone.

    The node's work is closed by now, so a teardown stalled in the middleware (seen under full
    CPU load: inside ``destroy_node``, the interpreter lock held) must not turn a complete run
    into a SIGKILLed one: an :class:`ExitDeadline` dumps the stacks after TEARDOWN_DUMP_S and
    ends the process with ``code`` after TEARDOWN_EXIT_S, both within the supervisor's SIGINT
    wait.
    """
    deadline = ExitDeadline(TEARDOWN_DUMP_S, TEARDOWN_EXIT_S, code)
    try:
        if executor is not None:
            if node is not None:
                executor.remove_node(node)
            executor.shutdown(timeout_sec=0)
        if node is not None:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
        deadline.cancel()


def _node_name(args: Sequence[str] | None, default: str) -> str:
    """The node name for messages when the node could not be built (``__node:=`` remap)."""
    argv = list(args if args is not None else sys.argv)
    for a in argv:
        if a.startswith('__node:='):
            return a.split(':=', 1)[1]
    return default
