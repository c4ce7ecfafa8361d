"""What the recorder records and how it judges the loop (ROS-free, shared with run.py).

* :class:`RecorderConfig`: the recorder node's parameters;
* :func:`parse_selection`: ``record_topics`` / ``record_exclude`` (as ``ros2 bag record --topics
  / --exclude``) checked against the contract; the topics the tools need are recorded unless
  the user insists (``record_force``);
* :func:`silent_topic`: which loop topic stopped the loop, from the last stamp seen per topic
  and whether its publisher is still there.
"""
from __future__ import annotations

import dataclasses

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import ConfigError, duration_param, param, sample_rate_param, validate

# Where the live view listens unless told otherwise (hsv-run, the recorder, the server itself):
# loopback only, on Foxglove's default port.
LIVE_VIEW_HOST = '127.0.0.1'
LIVE_VIEW_PORT = 8765


@dataclasses.dataclass(frozen=True)
class RecordSelection:
    topics: tuple[T.Topic, ...]          # in the contract's order
    excluded: tuple[str, ...]


def _names(text: str, what: str) -> list[T.Topic]:
    out = []
    for raw in (x.strip() for x in text.split(',')):
        if not raw:
            continue
        topic = T.contract_topic(raw if raw.startswith('/') else raw.lstrip('/'))
        if topic is None or topic not in T.RECORDED:
            raise ConfigError(f'{what} {raw!r} is not a recordable topic: allowed '
                              + ', '.join(t.name for t in T.RECORDED))
        out.append(topic)
    return out


def parse_selection(record_topics: str, record_exclude: str, force: bool,
                    expect_internals: bool = True) -> RecordSelection:
    """The topics to record. Raises :class:`ConfigError` (one line) for an unknown topic or for
    leaving out a topic the tools need without ``force``."""
    chosen = _names(record_topics, 'record topic') or list(T.RECORDED)
    excluded = _names(record_exclude, 'excluded topic')
    topics = [t for t in T.RECORDED if t in chosen and t not in excluded
              and (expect_internals or t is not T.INTERNALS)]
    left_out = [t.name for t in T.REQUIRED if t not in topics]
    if left_out and not force:
        raise ConfigError('the tools need ' + ', '.join(left_out) + ' (compare, inspect and the '
                          'metrics read them): record them, or insist with --record-force')
    return RecordSelection(tuple(topics), tuple(t.name for t in T.RECORDED if t not in topics))


@dataclasses.dataclass(frozen=True)
class RecorderConfig:
    bag_path: str = param('', doc='output bag directory (must not exist yet)')
    sample_rate_hz: float = sample_rate_param()
    duration_s: float = duration_param()
    expect_internals: bool = param(True, doc='record controller internals (false when a '
                                   "user's controller runs)")
    clock_every: int = param(1, doc='/clock ticks every N samples (as the plant)', lo=1,
                             hi=1_000_000)
    record_topics: str = param('', doc="comma-separated topics to record ('' = all)")
    record_exclude: str = param('', doc='comma-separated topics not to record')
    record_force: bool = param(False, doc='allow excluding topics the tools need')
    compression: str = param('zstd', doc="MCAP chunk compression: 'zstd' or 'none'",
                             choices=('zstd', 'none'))
    controller_name: str = param('', doc="name of the controller in the run record ('': the "
                                 'node name of the hsv/fin_cmd publisher)')
    watchdog_s: float = param(5.0, unit='s', doc='wall time without loop data that ends the '
                              'run as failed', lo=0.1, hi=3600.0)
    startup_timeout_s: float = param(60.0, unit='s', doc='wall time allowed until the first '
                                     'loop message', lo=1.0, hi=3600.0)
    progress_period_s: float = param(1.0, unit='s', doc='wall period of progress reports '
                                     '(0 = none)', lo=0.0, hi=3600.0)
    scenario_yaml: str = param('', doc="scenario YAML stored in the bag's custom_data")
    run_yaml: str = param('', doc="run description YAML stored in the bag's custom_data")
    params_yaml: str = param('', doc="the loop nodes' parameters, stored in the bag's "
                             'custom_data')
    live_view: bool = param(False, doc='serve the recorded topics over the Foxglove WebSocket '
                            'protocol')
    live_view_host: str = param(LIVE_VIEW_HOST, doc='address the live view listens on')
    live_view_port: int = param(LIVE_VIEW_PORT, doc='port of the live view (0: any free port)',
                                lo=0, hi=65535)

    def __post_init__(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz, self.duration_s)
        parse_selection(self.record_topics, self.record_exclude, self.record_force,
                        self.expect_internals)

    def selection(self) -> RecordSelection:
        return parse_selection(self.record_topics, self.record_exclude, self.record_force,
                               self.expect_internals)




# Causal order of the loop within one step, after the plant's measurement of that step.
CAUSAL_ORDER = (T.TRUE_STATE, T.REFERENCE, T.ESTIMATE, T.FIN_CMD)


def silent_topic(last_ns: dict[str, int], publishers: dict[str, int], period_ns: int) -> str:
    """Describe which loop topic stopped the loop, from the last stamp seen per topic (-1:
    never) and the publishers each topic has now.

    The plant's measurement of step k starts the step; the first topic in causal order that has
    not reached k is the silent one (the reference runs one step ahead, so it is behind only
    when its node stopped), and a topic without a publisher is named as gone. If every topic
    reached k, the plant did not take the step: either it stalled or the command never reached
    it (a publisher killed while sending), which the recorder cannot tell apart.
    """
    def gone(name: str) -> str:
        return ('; its publisher is gone' if name in publishers and publishers[name] == 0
                else '')

    meas = last_ns.get(T.MEASURED.name, -1)
    if meas < 0:
        return (f'{T.MEASURED.name} (from plant) never published: the loop did not start'
                + gone(T.MEASURED.name))
    step = meas // period_ns
    for topic in CAUSAL_ORDER:
        if topic.name not in last_ns:
            continue                          # not recorded
        last = last_ns[topic.name]
        if last < meas:
            where = ('never published' if last < 0
                     else f'last step {last // period_ns} (t = {T.seconds(last):.2f} s)')
            return (f'{topic.name} (from {topic.publisher}) went silent: {where}; the plant is '
                    f'at step {step}' + gone(topic.name))
    if publishers.get(T.FIN_CMD.name, 1) == 0:
        return (f'{T.FIN_CMD.name} (from controller) has no publisher any more: the controller '
                f'is gone after its command for step {step}')
    return (f'the plant did not publish step {step + 1} after {T.FIN_CMD.name} for step {step} '
            'was recorded: either the plant stalled or the command did not reach it'
            + gone(T.MEASURED.name))
