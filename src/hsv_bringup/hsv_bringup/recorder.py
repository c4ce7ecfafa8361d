"""Recorder node: writes every contract topic to a run bag, ends the run, and watches the loop.

* Subscribes raw (serialized CDR) to :data:`hsv_msgs_py.topics.RECORDED` and writes each
  message unchanged, stamped in the bag with its header stamp (simulated time).
* Exits 0 once every loop topic has delivered its final sample (t = duration), closing the bag.
* Wall-clock watchdog: if no loop message arrives for ``watchdog_s`` it stops with a one-line
  error naming the silent topic and the last step, and exit code 4. A bag is closed (readable)
  on every exit path: completion, error, Ctrl-C and SIGTERM.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import param, validate


@dataclass(frozen=True)
class RecorderConfig:
    bag_path: str = param('', doc='output bag directory (must not exist yet)')
    sample_rate_hz: float = param(100.0, unit='Hz', doc='loop sample rate', lo=1.0, hi=1e4)
    duration_s: float = param(150.0, unit='s', doc='run length; the run ends after the sample '
                              'at this time', lo=0.0, lo_open=True, hi=1e5)
    expect_internals: bool = param(True, doc='wait for controller internals too (false when a '
                                   "user's controller runs)")
    watchdog_s: float = param(5.0, unit='s', doc='wall time without loop data that ends the '
                              'run as failed', lo=0.1, hi=3600.0)
    startup_timeout_s: float = param(60.0, unit='s', doc='wall time allowed until the first '
                                     'loop message', lo=1.0, hi=3600.0)
    progress_period_s: float = param(1.0, unit='s', doc='wall period of progress lines on '
                                     'stdout (0 = none)', lo=0.0, hi=3600.0)
    scenario_yaml: str = param('', doc="scenario YAML stored in the bag's custom_data")
    run_yaml: str = param('', doc="run description YAML stored in the bag's custom_data")

    def __post_init__(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz, self.duration_s)


# Causal order of the loop within one step, after the plant's measurement of that step.
CAUSAL_ORDER = (T.TRUE_STATE, T.REFERENCE, T.ESTIMATE, T.FIN_CMD)


def silent_topic(last_ns: dict[str, int | None], period_ns: int) -> str:
    """Describe which loop topic stopped the loop, from the last stamp seen per topic.

    The plant's measurement of step k starts the step; the first topic in causal order that has
    not reached k is the silent one (the reference runs one step ahead, so it is behind only
    when its node stopped). If every topic has reached k, the plant did not take the step.
    """
    meas = last_ns.get(T.MEASURED.name)
    if meas is None:
        return f'{T.MEASURED.name} (from plant) never published: the loop did not start'
    step = meas // period_ns
    for topic in CAUSAL_ORDER:
        last = last_ns.get(topic.name)
        if last is None or last < meas:
            where = ('never published' if last is None
                     else f'last step {last // period_ns} (t = {T.seconds(last):.2f} s)')
            return (f'{topic.name} (from {topic.publisher}) went silent: {where}; the plant is '
                    f'at step {step}')
    return (f'{T.MEASURED.name} (from plant) went silent: the plant did not publish step '
            f'{step + 1} after receiving {T.FIN_CMD.name} for step {step}')


def build_node(cfg: RecorderConfig | None = None):  # noqa: ANN201 - rclpy Node subclass
    # rclpy only here: run.py imports RecorderConfig from this module without ROS.
    from hsv_msgs_py.rosnode import (EXIT_WATCHDOG, HsvNode, NodeFailure, ReadyGate,
                                     declare_config)

    from hsv_bringup.bag import RUN_KEY, SCENARIO_KEY, RunBagWriter

    class Recorder(HsvNode):
        def __init__(self) -> None:
            super().__init__('recorder')
            self.cfg = cfg if cfg is not None else declare_config(self, RecorderConfig)
            if not self.cfg.bag_path:
                raise NodeFailure('parameter bag_path is empty: give the output bag '
                                  'directory', 2)
            self.period_ns = T.sample_time_ns(self.cfg.sample_rate_hz)
            self.final_ns = round(self.cfg.duration_s * T.NS_PER_S / self.period_ns) \
                * self.period_ns
            self.bag = RunBagWriter(self.cfg.bag_path, {SCENARIO_KEY: self.cfg.scenario_yaml,
                                                        RUN_KEY: self.cfg.run_yaml})
            topics = [t for t in T.RECORDED if self.cfg.expect_internals or t is not T.INTERNALS]
            self.required = [t.name for t in topics]
            self.last_ns: dict[str, int | None] = {t.name: None for t in topics}
            self.subs = [self.create_subscription(
                T.message_class(t.type_name), t.name, self._writer_for(t.name),
                T.qos_profile(T.QOS_LOOP), raw=True) for t in topics]
            self.next_progress = 0.0
            self.gate = ReadyGate(self, [], [(s, 1) for s in self.subs], role='recorder')
            self.started_wall = time.monotonic()
            self.last_msg_wall: float | None = None
            self.first_msg_wall: float | None = None
            self.newest_ns = -1

        def _writer_for(self, topic: str):  # noqa: ANN202
            @self.guard
            def write(raw: bytes) -> None:
                t_ns = T.stamp_of(raw)
                self.bag.write(topic, t_ns, raw)
                self.last_ns[topic] = t_ns
                self.last_msg_wall = time.monotonic()
                if self.first_msg_wall is None:
                    self.first_msg_wall = self.last_msg_wall
                if t_ns > self.newest_ns:
                    self.newest_ns = t_ns
                if t_ns >= self.final_ns and all(
                        v is not None and v >= self.final_ns for v in self.last_ns.values()):
                    self.finish()
                    self._progress()
                    loop_s = self.last_msg_wall - self.first_msg_wall
                    print(f'run complete t_s={T.seconds(t_ns):.3f} loop_wall_s={loop_s:.3f}',
                          flush=True)
            return write

        def poll(self) -> None:
            self.gate.poll()
            now = time.monotonic()
            if self.cfg.progress_period_s > 0 and now >= self.next_progress:
                self.next_progress = now + self.cfg.progress_period_s
                self._progress()
            if self.last_msg_wall is None:
                if now - self.started_wall > self.cfg.startup_timeout_s:
                    self.fail(f'no loop data within {self.cfg.startup_timeout_s:g} s of '
                              'start: ' + (', '.join(self.gate.missing())
                                           or 'the plant never started'), EXIT_WATCHDOG)
                return
            if now - self.last_msg_wall > self.cfg.watchdog_s:
                loop = {k: v for k, v in self.last_ns.items() if k in T.BY_NAME
                        and T.BY_NAME[k].on_loop}
                self.fail(f'watchdog: no loop data for {self.cfg.watchdog_s:g} s: '
                          + silent_topic(loop, self.period_ns), EXIT_WATCHDOG)

        def _progress(self) -> None:
            if self.newest_ns >= 0:
                print(f'progress t_s={T.seconds(self.newest_ns):.3f} '
                      f'messages={self.bag.count}', flush=True)

        def close(self) -> None:
            if not hasattr(self, 'bag'):
                return
            self.bag.close()
            print(f'bag closed: {self.cfg.bag_path} ({self.bag.count} messages)',
                  file=sys.stderr, flush=True)

    return Recorder()


def main(args: list[str] | None = None) -> None:
    from hsv_msgs_py.rosnode import run_node

    sys.exit(run_node(build_node, args, 'recorder'))


if __name__ == '__main__':
    main()
