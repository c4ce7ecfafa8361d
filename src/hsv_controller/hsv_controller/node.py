"""Controller node: any law of the law interface, a managed (lifecycle) node, one command per
sample (thin plumbing).

Inputs stamped t_k: ``hsv/reference``, ``hsv/measured``, ``hsv/eso/estimate``, paired by
:class:`~hsv_msgs_py.rosnode.LoopInputs` (the helper a user's own controller imports too).
Outputs stamped t_k: ``hsv/fin_cmd`` (for [t_k, t_k+1]) and ``hsv/controller/internals``.
Parameter ``law`` names the law (a registered name or ``module.path:NAME``); its parameters
``<law>.*`` are declared read-only with descriptors, and every law runs through
:class:`~hsv_controller.core.ControllerCore`, the same kernel the compiled loop calls.

Lifecycle (``rclpy.lifecycle``, the standard services ``~/get_state``, ``~/change_state``,
``~/get_available_transitions``): *configure* builds the core, *activate* lets the node fly
(publish), *deactivate* keeps it on standby (it still steps every sample, so its state tracks
the loop, but publishes nothing), *cleanup* drops the core. The node configures itself, and
activates itself unless it starts on standby (``starts_active``), so a run needs no manager;
in a run with hand-overs it activates or deactivates itself at the samples of
``switch_at_s``, decided by the stamp, so the hand-over is deterministic in lock-step.
"""
if __name__ == '__main__':                 # a Ctrl-C while starting exits quietly (code 0)
    from hsv_msgs_py import stop_signals
    stop_signals.defer()

import sys

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState

from hsv_controller.core import (
    DEFAULT_LAW,
    ControllerCore,
    NonFiniteCommand,
    controller_config_class,
)
from hsv_controller.law import LawError
from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import (
    EXIT_CONFIG,
    HsvNode,
    LoopInputs,
    NodeFailure,
    ReadyGate,
    declare_config,
    loop_qos,
    run_node,
)


def _read_first(node: HsvNode, name: str, default: str) -> str:
    """A string parameter read before the configuration type is known (it is declared again,
    read-only, with the rest)."""
    value = node.declare_parameter(name, default, ParameterDescriptor(name=name)).value
    node.undeclare_parameter(name)
    return str(value)


class ControllerNode(HsvNode, LifecycleNode):
    def __init__(self, cfg=None, **kwargs) -> None:
        super().__init__(T.CONTROLLER_ROLE, **kwargs)
        if cfg is None:
            try:
                cls = controller_config_class(_read_first(self, 'law', DEFAULT_LAW),
                                              _read_first(self, 'peer_law', ''))
            except LawError as exc:
                raise NodeFailure(f'parameter law: {exc}', EXIT_CONFIG) from None
            cfg = declare_config(self, cls)
        self.cfg = cfg
        self.core: ControllerCore | None = None
        self.flying = False
        self.internals_codec = None
        self.fin_pub = self.create_lifecycle_publisher(JointState, T.FIN_CMD.name, loop_qos())
        self.internals_pub = self.create_lifecycle_publisher(JointState, T.INTERNALS.name,
                                                             loop_qos())
        self.inputs = LoopInputs(self, self.on_sample)
        off = cfg.unrecorded_topics
        self.gate = ReadyGate(self, [(self.fin_pub, T.expected_subscribers(T.FIN_CMD, off)),
                                     (self.internals_pub,
                                      T.expected_subscribers(T.INTERNALS, off))],
                              [(s, 1) for s in self.inputs.subscriptions], role=self.get_name())
        self.trigger_configure()
        if self.failure is not None:          # the core could not be built: exit 2, one line
            raise self.failure
        if getattr(cfg, 'starts_active', True):
            self.trigger_activate()

    # -- lifecycle -------------------------------------------------------------------------
    def _LifecycleNodeMixin__on_change_state(self, req, resp):
        """``~/change_state``: a transition the current state does not have answers
        ``success: false`` (as rclcpp does) instead of raising inside rclpy's callback, which
        would take the node down."""
        available = {t[0] for t in self._state_machine.available_transitions}
        label = req.transition.label
        if (label and label not in {t[1] for t in self._state_machine.available_transitions}
                or not label and req.transition.id not in available):
            self.get_logger().warning(f'change_state: transition {label or req.transition.id} '
                                      f'is not available in state '
                                      f'{self._state_machine.current_state[1]!r}')
            resp.success = False
            return resp
        return LifecycleNode._LifecycleNodeMixin__on_change_state(self, req, resp)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.core = ControllerCore(self.cfg)
        except (LawError, ValueError) as exc:
            self.fail(str(exc), EXIT_CONFIG)
            return TransitionCallbackReturn.FAILURE
        self.internals_codec = T.internals_codec(self.core.fields)
        self.get_logger().info(f'configured: law {self.core.describe()}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.flying = True
        self.get_logger().info('active: flying the loop')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.flying = False
        self.get_logger().info('inactive: on standby (stepping, not publishing)')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.core = None
        return TransitionCallbackReturn.SUCCESS

    # -- the loop --------------------------------------------------------------------------
    def on_sample(self, t_ns: int, ref: tuple, measured: tuple, est: tuple) -> None:
        core = self.core
        if core is None:                      # unconfigured: the inputs are not for us
            return
        _, pitch, rate, _fin, _fin_rate = measured
        k = t_ns // core.period_ns
        if k in core.switch_steps:            # a hand-over at this sample boundary
            flies = core.flies(k)
            if flies and not self.flying:
                self.trigger_activate()
            elif not flies and self.flying:
                self.trigger_deactivate()
            self.get_logger().info(f'hand-over at t = {T.seconds(t_ns):.2f} s (sample {k}): '
                                   + ('now flying' if self.flying else 'now on standby'))
        try:
            out = core.on_sample(t_ns, *ref, pitch, rate, *est)
        except NonFiniteCommand as exc:       # nothing published: the run stops at t_k
            self.fail(str(exc))
            return
        if self.flying:
            self.fin_pub.publish(T.FIN_CMD_CODEC.encode(t_ns, (out.fin_cmd_rad,)))
            self.internals_pub.publish(self.internals_codec.encode(t_ns, out.internals))

    def poll(self) -> None:
        self.gate.poll()


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, args, 'controller')


if __name__ == '__main__':
    sys.exit(main())
