"""Recorder node: writes the run bag, watches the loop, and ends the run.

* Subscribes raw (serialized CDR) to the recorded topics (:data:`hsv_msgs_py.topics.RECORDED`,
  or a selection: ``record_topics`` / ``record_exclude``) and writes each message unchanged,
  stamped in the bag with its header stamp (simulated time), in log-time order: messages arrive
  in any order (the reference runs a sample ahead), so a sample is written once all its messages
  are in (a reorder buffer of about one sample), in the contract's topic order: the same bytes
  the offline runner writes.
* Tracks the true state against the winged-cone fit box and reports when it leaves it.
* Once the final sample is written it publishes ``complete`` on ``hsv/run/end`` (latched) and
  exits 0, closing the bag.
* Wall-clock watchdog: if no loop message arrives for ``watchdog_s`` it stops with a one-line
  error naming the silent topic (a topic whose publisher is gone is named as such) and exit
  code 4. The bag is closed on every exit path: completion, error, Ctrl-C, SIGTERM, a full disk.
* Structured status for the orchestrator (:mod:`hsv_msgs_py.status`): progress, warnings,
  completion, the bag's state.
* Once a wall second the loop's health on ``/diagnostics`` (:mod:`hsv_bringup.diagnostics`):
  simulated time, samples, real-time factor, the watchdog, the fit box. Not recorded.
* With the live view, the nodes' logs (``/rosout``) and that status are served too.
"""
if __name__ == '__main__':                 # a Ctrl-C while starting exits quietly (code 0)
    from hsv_msgs_py import stop_signals
    stop_signals.defer()

import signal
import struct
import sys
import time
from typing import Any

import yaml
from std_msgs.msg import String

from hsv_bag.runbag import PARAMS_KEY, RUN_KEY, SCENARIO_KEY, RunBagWriter
from hsv_bringup import diagnostics
from hsv_bringup.recording import RecorderConfig, silent_topic
from hsv_msgs_py import status
from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import (
    EXIT_CONFIG,
    EXIT_WATCHDOG,
    HsvNode,
    NodeFailure,
    ReadyGate,
    declare_config,
    run_node,
)
from hsv_plant.kernels import validity_mask
from hsv_plant.vehicle import BOX_NAMES, FIT_BOX, validity_text

_NEVER = -1
ROSOUT = ('/rosout', 'rcl_interfaces/msg/Log')       # served by the live view, not recorded
ROSOUT_DEPTH = 100
ROSOUT_BACKLOG = 500       # log lines a client that subscribes mid-run gets first


def _true_state_offsets() -> tuple[int, int, int]:
    """Byte offsets of alpha, Mach and altitude in a contract true-state message."""
    offs = T.TRUE_STATE_CODEC.layout.value_offsets
    f = T.TRUE_STATE_FIELDS
    return offs[f.index('alpha_rad')], offs[f.index('mach')], offs[f.index('altitude_m')]


class Recorder(HsvNode):
    def __init__(self, cfg: RecorderConfig | None = None, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        self.cfg = cfg if cfg is not None else declare_config(self, RecorderConfig)
        if not self.cfg.bag_path:
            raise NodeFailure('parameter bag_path is empty: give the output bag directory',
                              EXIT_CONFIG)
        self.sel = self.cfg.selection()
        self.live = None
        if self.cfg.live_view:     # before the bag: a port in use must leave no open bag
            from hsv_bringup.liveview import LiveView
            self.live = LiveView(self.cfg.live_view_host, self.cfg.live_view_port,
                                 [(t.name, t.type_name) for t in self.sel.topics]
                                 + [ROSOUT, (T.DIAGNOSTICS.name, T.DIAGNOSTICS.type_name)],
                                 self.get_logger(), backlog={ROSOUT[0]: ROSOUT_BACKLOG})
            status.report('live_view', url=self.live.url)
        self.period_ns = T.sample_time_ns(self.cfg.sample_rate_hz)
        self.final_ns = T.final_step(self.cfg.duration_s, self.period_ns) * self.period_ns
        self.clock_period_ns = self.period_ns * self.cfg.clock_every
        self.run_info = yaml.safe_load(self.cfg.run_yaml) if self.cfg.run_yaml else {}
        if not isinstance(self.run_info, dict):
            self.run_info = {}
        # Under run_node a stop signal only sets a flag: one arriving now is handled once the
        # node exists, and then closes the bag (readable, maybe empty).
        self.bag = RunBagWriter(self.cfg.bag_path,
                                {SCENARIO_KEY: self.cfg.scenario_yaml,
                                 RUN_KEY: self.cfg.run_yaml, PARAMS_KEY: self.cfg.params_yaml},
                                self.sel.topics, self.get_namespace(),
                                '' if self.cfg.compression == 'none' else 'zstd')
        self.get_logger().info(f'recording {", ".join(t.name for t in self.sel.topics)} to '
                               f'{self.cfg.bag_path}')
        self.order = [t.name for t in self.sel.topics]
        self.loop_names = [t.name for t in self.sel.topics if t.on_loop]
        self.pending: dict[int, dict[str, bytes]] = {}
        self.next_ns = 0
        self.last_ns: dict[str, int] = {t.name: _NEVER for t in self.sel.topics}
        self.subs = {t.name: self.create_subscription(
            T.message_class(t.type_name), t.name, self._writer_for(t.name),
            T.qos_profile(T.QOS_LOOP), raw=True) for t in self.sel.topics}
        self.end_pub = self.create_publisher(String, T.RUN_END.name,
                                             T.qos_profile(T.RUN_END.qos))
        self.diag_pub = self.create_publisher(T.message_class(T.DIAGNOSTICS.type_name),
                                              T.DIAGNOSTICS.name,
                                              T.qos_profile(T.DIAGNOSTICS.qos))
        self.next_diag = 0.0
        self.diag_last = (-1, 0.0)                   # (newest_ns, wall) at the last status
        if self.live is not None:
            from rclpy.qos import DurabilityPolicy, QoSProfile
            # Transient local, as the nodes' /rosout publishers are: their start-up lines too.
            self.create_subscription(T.message_class(ROSOUT[1]), ROSOUT[0], self._serve_log,
                                     QoSProfile(depth=ROSOUT_DEPTH,
                                                durability=DurabilityPolicy.TRANSIENT_LOCAL),
                                     raw=True)
        self.gate = ReadyGate(self, [], [(s, 1) for s in self.subs.values()], role='recorder')
        self.started_wall = time.monotonic()
        self.next_progress = 0.0
        self.first_wall: float | None = None
        self.last_wall: float | None = None
        self.newest_ns = -1
        self.complete = False
        self.outcome = 'stopped'
        self._box = (validity_mask, FIT_BOX, BOX_NAMES, validity_text)
        self._box_seen = 0
        self.box_events: list[str] = []
        self._ts_offsets = _true_state_offsets()
        self._ts_size = T.TRUE_STATE_CODEC.layout.size
        self._fin_publisher: str | None = None

    # -- recording ----------------------------------------------------------------------------
    def expected(self, t_ns: int) -> int:
        n = len(self.order)
        if T.CLOCK.name in self.subs and t_ns % self.clock_period_ns:
            n -= 1
        return n

    def _writer_for(self, topic: str):
        @self.guard
        def receive(raw: bytes) -> None:
            t_ns = T.stamp_of(raw)
            if t_ns < self.next_ns or t_ns > self.final_ns:
                raise NodeFailure(f'{topic} stamped t = {T.seconds(t_ns):.6f} s arrived after '
                                  f'the recorder wrote t = {T.seconds(self.next_ns):.6f} s '
                                  '(duplicate or out of order)' if t_ns < self.next_ns else
                                  f'{topic} stamped t = {T.seconds(t_ns):.6f} s is after the '
                                  f'end of the run ({T.seconds(self.final_ns):g} s)')
            slot = self.pending.setdefault(t_ns, {})
            if topic in slot:
                raise NodeFailure(f'duplicate message on {topic} for t = '
                                  f'{T.seconds(t_ns):.6f} s')
            slot[topic] = raw
            self.last_ns[topic] = t_ns
            now = time.monotonic()
            if self.first_wall is None:
                self.first_wall = now
            self.last_wall = now
            if self.live is not None:
                self.live.publish(topic, t_ns, raw)
            if topic == T.TRUE_STATE.name:
                self._check_box(t_ns, raw)
            elif topic == T.FIN_CMD.name and self._fin_publisher is None \
                    and t_ns % (self.period_ns * 64) == 0:
                self._look_up_fin_publisher()
            self._write_ready_samples()
        return receive

    def _write_ready_samples(self) -> None:
        while True:
            slot = self.pending.get(self.next_ns)
            if slot is None or len(slot) < self.expected(self.next_ns):
                return
            self._write(self.next_ns, self.pending.pop(self.next_ns))
            if self.next_ns == self.final_ns:
                self._complete()
                return
            self.next_ns += self.period_ns

    def _write(self, t_ns: int, slot: dict[str, bytes]) -> None:
        try:
            self.bag.write_sample(t_ns, [(name, slot[name]) for name in self.order
                                         if name in slot])
        except OSError as exc:
            raise NodeFailure(f'writing the bag {self.cfg.bag_path} failed at t = '
                              f'{T.seconds(t_ns):.2f} s: {exc.strerror}; the bag was closed '
                              f'with what was complete', 1) from None
        self.newest_ns = t_ns

    def _check_box(self, t_ns: int, raw: bytes) -> None:
        if len(raw) != self._ts_size:
            return                        # not the contract's layout: the tools will say so
        mask_fn, box, names, text = self._box
        a, m, h = (struct.unpack_from('<d', raw, o)[0] for o in self._ts_offsets)
        new = mask_fn(a, m, h, box) & ~self._box_seen
        if not new:
            return
        self._box_seen |= new
        for bit, name in names:
            if new & bit:
                msg = (f't = {T.seconds(t_ns):.3f} s: left the winged-cone fit box: '
                       + text(name, a, m, h))
                self.box_events.append(f'{name} from t = {T.seconds(t_ns):.3f} s')
                self.get_logger().warning(msg)
                status.report('warning', text=msg)

    def _complete(self) -> None:
        self.complete = True
        self.outcome = 'complete'
        loop_s = (self.last_wall or 0.0) - (self.first_wall or 0.0)
        self._close_bag()               # before anyone is told the run is complete
        self.end_pub.publish(String(data='complete'))
        self.get_logger().info(f'run complete at t = {T.seconds(self.final_ns):g} s '
                               f'({self.bag.count} messages, loop {loop_s:.3f} s)')
        status.report('complete', t_s=T.seconds(self.final_ns), loop_wall_s=loop_s,
                      messages=self.bag.count)
        self.publish_diagnostics(time.monotonic())         # the last status: complete
        self.finish()

    def _serve_log(self, raw: bytes) -> None:
        """A /rosout message to the live view, at the run's simulated time."""
        if self.live is not None:
            self.live.publish(ROSOUT[0], max(self.newest_ns, 0), raw)

    # -- watching -----------------------------------------------------------------------------
    def publish_diagnostics(self, now: float) -> None:
        """The loop's status on /diagnostics (and to the live view)."""
        last_ns, last_wall = self.diag_last
        newest = self.newest_ns
        status_ = diagnostics.loop_status(
            t_s=T.seconds(newest) if newest >= 0 else None,
            samples=newest // self.period_ns + 1 if newest >= 0 else 0,
            final_samples=self.final_ns // self.period_ns + 1,
            sim_delta_s=T.seconds(newest - max(last_ns, 0)) if newest >= 0 else -1.0,
            wall_delta_s=now - (last_wall or self.first_wall or now),
            sim_run_s=T.seconds(newest) if newest >= 0 else -1.0,
            wall_run_s=(self.last_wall or now) - (self.first_wall or now),
            since_last_s=None if self.last_wall is None else now - self.last_wall,
            watchdog_s=self.cfg.watchdog_s, box_events=self.box_events,
            failure=None if self.failure is None else str(self.failure),
            outcome=self.outcome)
        self.diag_last = (newest, now)
        try:
            msg = diagnostics.diagnostic_array(status_, self.get_clock().now().to_msg(),
                                               self.get_name())
            self.diag_pub.publish(msg)
            if self.live is not None:
                from rclpy.serialization import serialize_message
                self.live.publish(T.DIAGNOSTICS.name, max(newest, 0), serialize_message(msg))
        except Exception as exc:                 # a status must never end the run
            self.get_logger().warning(f'/diagnostics: not published ({exc})', once=True)

    def poll(self) -> None:
        self.gate.poll()
        now = time.monotonic()
        if self.live is not None:
            self.live.poll()
        if now >= self.next_diag:
            self.next_diag = now + diagnostics.PERIOD_S
            self.publish_diagnostics(now)
        if self.cfg.progress_period_s > 0 and now >= self.next_progress:
            self.next_progress = now + self.cfg.progress_period_s
            if self.newest_ns >= 0:
                status.report('progress', t_s=T.seconds(self.newest_ns), messages=self.bag.count,
                              wall_s=now - (self.first_wall or now))
        if self.last_wall is None:
            if now - self.started_wall > self.cfg.startup_timeout_s:
                self.fail(f'no loop data within {self.cfg.startup_timeout_s:g} s of start: '
                          + (', '.join(self.gate.missing()) or 'the plant never started'),
                          EXIT_WATCHDOG)
            return
        if now - self.last_wall > self.cfg.watchdog_s:
            loop = {name: self.last_ns[name] for name in self.loop_names}
            publishers = {name: self.count_publishers(self.subs[name].topic_name)
                          for name in self.loop_names}
            self.fail(f'watchdog: no loop data for {self.cfg.watchdog_s:g} s: '
                      + silent_topic(loop, publishers, self.period_ns), EXIT_WATCHDOG)

    def fail(self, message: str, code: int = 3) -> None:
        first = self.failure is None
        if first:
            self.outcome = f'failed: {message}'
            try:
                self.end_pub.publish(String(data=self.outcome))
            except Exception:
                pass
        super().fail(message, code)
        if first and hasattr(self, 'diag_pub'):
            self.publish_diagnostics(time.monotonic())     # the last status: ERROR

    # -- closing ------------------------------------------------------------------------------
    def _controller_name(self) -> str:
        if self.cfg.controller_name:
            return self.cfg.controller_name
        return self._fin_publisher or ''

    def _look_up_fin_publisher(self) -> None:
        """The node name of the hsv/fin_cmd publisher, once the graph knows it (the node-name
        information can lag the endpoint's discovery)."""
        try:
            infos = self.get_publishers_info_by_topic(self.subs[T.FIN_CMD.name].topic_name)
        except Exception:
            return
        names = sorted({(i.node_namespace.rstrip('/') + '/' + i.node_name) for i in infos
                        if 'UNKNOWN' not in i.node_name})
        if names:
            self._fin_publisher = ','.join(names)

    def close(self) -> None:
        if hasattr(self, 'bag'):
            self._close_bag()
        if getattr(self, 'live', None) is not None:
            self.live.close()

    def _close_bag(self) -> None:
        """Write what is pending, then the summary and metadata (stop signals held off)."""
        if getattr(self, '_bag_closed', False):
            return
        self._bag_closed = True
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            self._finish_bag()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)

    def _finish_bag(self) -> None:
        for t_ns in sorted(self.pending):          # what is left, still in log-time order
            try:
                self._write(t_ns, self.pending.pop(t_ns))
            except NodeFailure:
                break
        info = dict(self.run_info)
        if info.get('controller') in ('none', None):
            name = self._controller_name()
            info['controller'] = name.lstrip('/') or 'external'
            info['law'] = f'external node {name}' if name else 'external node'
        info['outcome'] = self.outcome
        info['outside_fit_box'] = list(self.box_events)
        info['recorded_topics'] = self.bag.bag_topics       # fully qualified, as in the bag
        error = None
        try:
            self.bag.close({RUN_KEY: yaml.safe_dump(info, sort_keys=False)})
        except OSError as exc:
            error = exc.strerror
        if self.bag.error is not None:
            error = self.bag.error.strerror
        status.report('bag', path=self.cfg.bag_path, messages=self.bag.written,
                      t_last_s=T.seconds(self.bag.last_ns) if self.bag.last_ns >= 0 else None,
                      error=error)
        self.get_logger().info(f'bag closed: {self.cfg.bag_path} ({self.bag.written} messages'
                               + (f', {self.bag.count - self.bag.written} lost: {error})'
                                  if error else ')'))


def main(args: list[str] | None = None) -> int:
    return run_node(Recorder, args, 'recorder')


if __name__ == '__main__':
    sys.exit(main())
