"""hsv-replay: the replay plan, and processes replaying run bags to live nodes.

The use that must work: replay a run with its ESO output excluded while a live ESO node
re-estimates from the recorded measurements and the recorder node records a new bag; the
re-estimated ``hsv/eso/estimate`` equals the recorded one exactly (same code, same inputs).
Beside it, what ``ros2 bag play`` users reach for: rate, loop count, topic selection, remaps
(parsed here, no rcl deprecation warning), start offset and playback window, pause, resume
and step by service, the recorded QoS offered again (or overridden), one domain rule.
"""
from __future__ import annotations

import time

import pytest
import yaml

from hsv_bag.rosbag2 import BagError, open_bag
from hsv_bag.runbag import PARAMS_KEY, RUN_KEY, SCENARIO_KEY
from hsv_bringup.offline import simulate
from hsv_bringup.recording import RecorderConfig
from hsv_bringup.replay import main
from hsv_bringup.replay_plan import ReplayOptions, plan, select_topics, wall_offset_s
from hsv_bringup.scenario import eso_params_file, load_scenario, node_configs
from hsv_msgs_py import topics as T
from hsv_msgs_py.codecs import decode_joint_state
from hsv_msgs_py.config import flatten
from hsv_msgs_py.status import EXIT_CONFIG, EXIT_WATCHDOG
from hsv_testing.launch import Launcher

DURATION_S = 2.0          # short runs: 201 samples at 100 Hz
SAMPLES = 201
# Wall-clock pacing at --rate 1: the replay of a 2 s bag takes 2 s plus at most this (start-up
# is before 'started'; the slack covers sleeping granularity and a loaded machine).
PACING_SLACK_S = 0.5
PACING_EARLY_S = 0.02     # it may end up to one sample period early (the first is due at 0)
OFFSET_S = 1.0
# Deadlines: node start-up (~1 s of imports) plus discovery, with room for a loaded machine.
START_TIMEOUT_S = 20.0
RUN_TIMEOUT_S = 30.0

def _loop_qos():
    return T.qos_profile(T.QOS_LOOP)


def _make_bag(tmp_path_factory, name, controller='adrc', overrides=()):
    path = tmp_path_factory.mktemp(name) / 'bag'
    simulate(load_scenario('nominal', [f'duration_s={DURATION_S}', *overrides]), controller,
             path)
    return path


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return _make_bag(tmp_path_factory, 'replay-nominal')


def _decoded(bag_path, topic):
    """[(stamp ns, names, position, velocity)] of a JointState topic in a bag."""
    out = []
    for _t, _bag_ns, raw in open_bag(bag_path).iter_raw([f'/{topic.lstrip("/")}']):
        t_ns, names, pos, vel, _eff = decode_joint_state(raw)
        out.append((t_ns, list(names), list(pos), list(vel)))
    return out


def _stamp(m):
    return m.header.stamp.sec * T.NS_PER_S + m.header.stamp.nanosec


def _decode_rclpy(raw_msgs):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    out = []
    for raw in raw_msgs:
        m = deserialize_message(raw, JointState)
        out.append((_stamp(m), list(m.name), [float(v) for v in m.position],
                    [float(v) for v in m.velocity]))
    return out


# --------------------------------------------------------------------------------------------
# The plan (no ROS)


def _fake_messages():
    # two samples of two topics and a recorded clock, in bag order
    return [('/clock', 0, b'c0'), ('hsv/measured', 0, b'm0'), ('hsv/reference', 0, b'r0'),
            ('/clock', 10, b'c1'), ('hsv/measured', 10, b'm1'), ('hsv/reference', 10, b'r1')]


BAG_TOPICS = ['/clock', 'hsv/measured', 'hsv/reference']


def test_plan_ticks_the_clock_before_each_new_stamp():
    opts = ReplayOptions()
    selected = select_topics(BAG_TOPICS, opts)
    assert selected == ['hsv/measured', 'hsv/reference']      # recorded /clock replaced
    events = list(plan(_fake_messages(), selected, opts, 0))
    kinds = [(e.topic, e.t_ns) for e in events]
    assert kinds == [('/clock', 0), ('hsv/measured', 0), ('hsv/reference', 0),
                     ('/clock', 10), ('hsv/measured', 10), ('hsv/reference', 10)]
    clock = [e for e in events if e.is_clock]
    assert [T.stamp_of(e.raw) for e in clock] == [0, 10]
    assert [e.raw for e in events if not e.is_clock] == [b'm0', b'r0', b'm1', b'r1']


def test_plan_selection_remap_offset_and_no_clock():
    opts = ReplayOptions(exclude=('/hsv/reference',), remap=(('hsv/measured', 'x/meas'),),
                         start_offset_s=5e-9)
    selected = select_topics(BAG_TOPICS, opts)
    assert selected == ['hsv/measured']
    events = list(plan(_fake_messages(), selected, opts, 0))
    assert [(e.topic, e.t_ns, e.is_clock) for e in events] == [('/clock', 10, True),
                                                               ('x/meas', 10, False)]
    no_clock = ReplayOptions(clock=False, topics=('/clock', 'hsv/measured'))
    sel = select_topics(BAG_TOPICS, no_clock)
    assert [(e.topic, e.raw) for e in plan(_fake_messages(), sel, no_clock, 0)] == [
        ('/clock', b'c0'), ('hsv/measured', b'm0'), ('/clock', b'c1'), ('hsv/measured', b'm1')]
    with pytest.raises(BagError, match='hsv/nope.*its topics are /clock, hsv/measured'):
        select_topics(BAG_TOPICS, ReplayOptions(topics=('hsv/nope',)))


def test_wall_offsets_follow_the_rate():
    assert wall_offset_s(2_000_000_000, 0, 1.0) == 2.0
    assert wall_offset_s(2_000_000_000, 0, 4.0) == 0.5
    assert wall_offset_s(2_000_000_000, 0, 0.0) == 0.0      # as fast as possible


def test_eso_params_file_is_the_runs_eso_configuration(tmp_path_factory, tmp_path):
    bag_path = _make_bag(tmp_path_factory, 'replay-live-params', 'backstepping',
                         ['design.b0_source=live'])
    path = eso_params_file(bag_path, tmp_path / 'eso.yaml')
    params = yaml.safe_load(path.read_text())['/eso']['ros__parameters']
    expected = flatten(node_configs(load_scenario('nominal', [f'duration_s={DURATION_S}',
                                                              'design.b0_source=live']),
                                    'backstepping').eso)
    assert params.pop('use_sim_time') is True
    assert params == {k: list(v) if isinstance(v, tuple) else v for k, v in expected.items()}
    assert params['b0.source'] == 'live'


def test_bag_and_option_errors_exit_2_before_ros(bag, tmp_path, capsys):
    (tmp_path / 'junk').mkdir()
    cases = [([str(tmp_path / 'missing')], 'does not exist'),
             ([str(tmp_path / 'junk')], 'no metadata.yaml'),
             ([str(bag), '--topics', 'hsv/nope'], 'its topics are'),
             ([str(bag), '--remap', 'hsv/measured'], 'OLD:=NEW'),
             ([str(bag), '--start-offset', '5'], 'past the last selected message'),
             ([str(bag), '--wait-for', 'hsv/eso/estimate:=1', '--exclude', 'hsv/eso/estimate'],
              'not a published topic'),
             ([str(bag), '--loop', '-2'], 'number of passes'),
             ([str(bag), '--playback-until', '0.5', '--start-offset', '1'], 'is before the start'),
             ([str(bag), '--domain-id', '500'], 'allowed 0..101')]
    for argv, needle in cases:
        assert main(argv) == EXIT_CONFIG, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and err[0].startswith('hsv-replay: error:')


# --------------------------------------------------------------------------------------------
# Processes


def _wait_exit(process, timeout_s=START_TIMEOUT_S):
    deadline = time.monotonic() + timeout_s
    while process.returncode is None and time.monotonic() < deadline:
        time.sleep(0.02)
    return process.returncode


def _replay(ros_launch, name, bag_path, *args):
    return ros_launch.start_module(name, 'hsv_bringup.replay', str(bag_path), *args)


def _write_recorder_params(path, bag_out, src_bag):
    custom = open_bag(src_bag).custom_data
    cfg = RecorderConfig(bag_path=str(bag_out), sample_rate_hz=100.0, duration_s=DURATION_S,
                         expect_internals=True, watchdog_s=10.0,
                         scenario_yaml=custom[SCENARIO_KEY], run_yaml=custom[RUN_KEY],
                         params_yaml=custom[PARAMS_KEY])
    path.write_text(yaml.safe_dump({'/recorder': {'ros__parameters': {
        'use_sim_time': True, **flatten(cfg)}}}))
    return path


@pytest.mark.ros
@pytest.mark.parametrize('b0_source', ['schedule', 'live'])
def test_live_eso_reestimates_the_recorded_estimate(ros_launch: Launcher, tmp_path_factory,
                                                    tmp_path, b0_source):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    src = _make_bag(tmp_path_factory, f'replay-eso-{b0_source}', 'backstepping',
                    [f'design.b0_source={b0_source}'])
    eso_params = eso_params_file(src, tmp_path / 'eso.yaml')
    new_bag = tmp_path / 'rerecorded'
    rec_params = _write_recorder_params(tmp_path / 'recorder.yaml', new_bag, src)

    # The ESO's ReadyGate wants two subscribers on its output (controller + recorder): the
    # probe stands in for the controller and checks the live stream as it arrives.
    probe = ros_launch.ros
    live = probe.subscribe(T.ESTIMATE.name, JointState, _loop_qos(), raw=True)
    ready = probe.subscribe(T.READY.name, String, T.qos_profile(T.QOS_LATCHED))
    recorder = ros_launch.start_module('recorder', 'hsv_bringup.recorder', '--ros-args', '-r',
                                       '__node:=recorder', '--params-file', str(rec_params))
    ros_launch.start_module('eso', 'hsv_eso.node', '--ros-args', '-r', '__node:=eso',
                                  '--params-file', str(eso_params))
    # hsv/measured goes to the ESO and the recorder (2); with live b0 hsv/true_state too. The
    # ready announcements close the race the replay cannot see: the ESO's output matched to
    # its two subscribers, and the recorder's subscriptions matched to every publisher.
    waits = ['--wait-for', 'hsv/measured:=2', '--wait-for-ready', 'eso,recorder']
    if b0_source == 'live':
        waits += ['--wait-for', 'hsv/true_state:=2']
    replay = _replay(ros_launch, 'replay', src, '--rate', '0', '--exclude', 'hsv/eso/estimate',
                     '--wait-for-subscribers', '1', *waits, '--wait-timeout',
                     str(START_TIMEOUT_S), '--domain-id', str(ros_launch.domain_id))

    ros_launch.wait_for_output(replay, r'^replay: started', START_TIMEOUT_S)
    ready.wait_for(lambda m: m.data == 'eso', START_TIMEOUT_S)    # the replay saw it first
    ros_launch.wait_for_output(replay, r'^replay: finished', RUN_TIMEOUT_S)
    recorder.wait_for_status('complete', RUN_TIMEOUT_S)
    live.wait_for(lambda raw: T.stamp_of(raw) == round(DURATION_S * T.NS_PER_S), RUN_TIMEOUT_S)
    _wait_exit(recorder, RUN_TIMEOUT_S)
    _wait_exit(replay, RUN_TIMEOUT_S)
    ros_launch.shutdown()
    ros_launch.assert_exit_codes({'replay': 0, 'recorder': 0, 'eso': 0})

    recorded = _decoded(src, T.ESTIMATE.name)
    assert len(recorded) == SAMPLES
    # Exact equality: the node runs EsoCore, the code that made the recorded estimate, on the
    # same recorded float64 inputs and integer stamps (a tolerance would hide a wiring error).
    assert _decoded(new_bag, T.ESTIMATE.name) == recorded
    assert _decode_rclpy(live.messages) == recorded
    # The replayed inputs were recorded unchanged, and nothing else was published as estimate.
    for topic in (T.MEASURED.name, T.TRUE_STATE.name, T.FIN_CMD.name):
        assert _decoded(new_bag, topic) == _decoded(src, topic), topic
    # /clock came from the replay: one tick per sample stamp, none lost (contract QoS of
    # /clock is RELIABLE KEEP_ALL, like the loop topics).
    clock = [T.stamp_of(raw) for _t, _n, raw in open_bag(new_bag).iter_raw([T.CLOCK.name])]
    assert clock == [t for t, *_ in recorded]


@pytest.mark.ros
def test_topics_remap_offset_clock_and_real_time_pacing(ros_launch: Launcher, bag):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    probe = ros_launch.ros
    meas = probe.subscribe('replayed/measured', JointState, _loop_qos(), raw=True)
    true_state = probe.subscribe(T.TRUE_STATE.name, JointState, _loop_qos(), raw=True)
    clock = probe.subscribe(T.CLOCK.name, Clock, _loop_qos())
    replay = _replay(ros_launch, 'replay', bag, '--topics', 'hsv/measured', '/hsv/reference',
                     '--remap', 'hsv/measured:=replayed/measured', '--rate', '1.0',
                     '--start-offset', str(OFFSET_S), '--wait-for', 'replayed/measured:=1',
                     '--wait-for', '/clock:=1', '--wait-timeout', str(START_TIMEOUT_S),
                     '--domain-id', str(ros_launch.domain_id))
    ros_launch.wait_for_output(replay, r'^replay: started', START_TIMEOUT_S)
    wall = float(ros_launch.wait_for_output(
        replay, r'^replay: published (\d+) messages in ([0-9.]+) s', RUN_TIMEOUT_S).group(2))
    ros_launch.wait_for_output(replay, r'^replay: finished$', RUN_TIMEOUT_S)
    assert _wait_exit(replay) == 0, replay.tail()
    ros_launch.shutdown()
    ros_launch.assert_exit_codes({'replay': 0})
    assert 'deprecated' not in replay.output()       # the remap never reached rcl's parser

    played_s = DURATION_S - OFFSET_S
    assert played_s - PACING_EARLY_S <= wall <= played_s + PACING_SLACK_S, wall
    expected = [r for r in _decoded(bag, T.MEASURED.name) if r[0] >= OFFSET_S * T.NS_PER_S]
    assert len(expected) == SAMPLES - round(OFFSET_S * 100)
    assert _decode_rclpy(meas.messages) == expected
    assert true_state.messages == []                 # not selected
    ticks = [m.clock.sec * T.NS_PER_S + m.clock.nanosec for m in clock.messages]
    assert ticks == [t for t, *_ in expected]        # one tick per sample, in order


@pytest.mark.ros
def test_loop_without_clock_runs_until_sigint_then_exits_0(ros_launch: Launcher, bag):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    meas = ros_launch.ros.subscribe(T.MEASURED.name, JointState, _loop_qos(), raw=True)
    clock = ros_launch.ros.subscribe(T.CLOCK.name, Clock, _loop_qos())
    replay = _replay(ros_launch, 'replay', bag, '--topics', 'hsv/measured', '--rate', '0',
                     '--loop', '--no-clock', '--wait-for-subscribers', '1', '--wait-timeout',
                     str(START_TIMEOUT_S), '--domain-id', str(ros_launch.domain_id))
    # the second pass starts again at t = 0 (after the first pass's 201 samples)
    meas.wait_for(lambda raw: T.stamp_of(raw) == 0, RUN_TIMEOUT_S, start_index=1)
    codes = ros_launch.shutdown()
    assert codes == {'replay': 0} and replay.stopped_by == 'SIGINT'
    assert 'replay: stopped by SIGINT' in replay.output()
    assert len(meas.messages) > SAMPLES
    first_pass = [r for r in _decode_rclpy(meas.messages[:SAMPLES])]
    assert first_pass == _decoded(bag, T.MEASURED.name)
    assert clock.messages == []                      # --no-clock, /clock not selected


@pytest.mark.ros
def test_wait_for_subscribers_times_out_with_exit_4(ros_launch: Launcher, bag):
    replay = _replay(ros_launch, 'replay', bag, '--wait-for-subscribers', '1',
                     '--wait-timeout', '0.5', '--domain-id', str(ros_launch.domain_id))
    ros_launch.wait_for_output(replay, r'hsv-replay: error: no subscribers after 0.5 s',
                               START_TIMEOUT_S, stream='stderr')
    assert _wait_exit(replay) == EXIT_WATCHDOG
    ros_launch.shutdown()
    ros_launch.assert_exit_codes({'replay': EXIT_WATCHDOG})
    assert 'hsv/measured has 0/1 subscribers' in replay.output('stderr')


@pytest.mark.ros
def test_loop_count_window_pause_step_and_recorded_qos(ros_launch: Launcher, bag, tmp_path):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    probe = ros_launch.ros
    # A TRANSIENT_LOCAL reader matches only a TRANSIENT_LOCAL writer: the override must reach
    # the publisher (the recorded QoS is volatile).
    latched = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    meas = probe.subscribe(T.MEASURED.name, JointState, latched, raw=True)
    overrides = tmp_path / 'qos.yaml'
    overrides.write_text('hsv/measured: {durability: transient_local, history: keep_all}\n')
    replay = _replay(ros_launch, 'replay', bag, '--topics', 'hsv/measured', '--rate', '0',
                     '--loop', '2', '--playback-until', '0.5', '--start-paused',
                     '--qos-profile-overrides-path', str(overrides), '--wait-for',
                     'hsv/measured:=1', '--wait-timeout', str(START_TIMEOUT_S), '--domain-id',
                     str(ros_launch.domain_id))
    ros_launch.wait_for_output(replay, r'^replay: started \(paused\)', START_TIMEOUT_S)
    call = probe.call(lambda: probe.node.create_client(Trigger, '/replay/play_next'))
    assert call.wait_for_service(timeout_sec=START_TIMEOUT_S)
    for _ in range(3):                                  # three steps: three samples
        probe.call(lambda: call.call_async(Trigger.Request()))
    meas.wait_for(lambda raw: T.stamp_of(raw) == 20_000_000, RUN_TIMEOUT_S)
    time.sleep(0.3)
    assert len(meas.messages) == 3                       # paused again after each step
    resume = probe.call(lambda: probe.node.create_client(Trigger, '/replay/resume'))
    assert resume.wait_for_service(timeout_sec=START_TIMEOUT_S)
    probe.call(lambda: resume.call_async(Trigger.Request()))
    ros_launch.wait_for_output(replay, r'^replay: finished$', RUN_TIMEOUT_S)
    assert _wait_exit(replay) == 0
    ros_launch.shutdown()
    stamps = [T.stamp_of(raw) for raw in meas.messages]
    one_pass = list(range(0, 500_000_001, 10_000_000))   # 0 .. 0.5 s: --playback-until
    assert stamps == one_pass + one_pass                 # --loop 2: two passes


def test_recorded_qos_is_in_the_metadata_and_offered_again(bag):
    from hsv_bringup.replay_plan import load_bag
    loaded = load_bag(bag, ReplayOptions())
    assert loaded.qos['/hsv/measured'] == T.qos_rosbag2(T.QOS_LOOP)
    assert loaded.qos['/clock']['reliability'] == 'reliable'
