"""The topic contract: codecs produce the intended messages (for rclpy and rosbags alike), the
whole-run encoders equal the per-message ones, decoders invert rclpy, the QoS table, the
contract's names."""
import math

import numpy as np
import pytest

from hsv_msgs_py import topics as T


def _rclpy_deserialize(raw, type_name):
    from rclpy.serialization import deserialize_message
    return deserialize_message(raw, T.message_class(type_name))


def test_joint_state_codec_matches_rclpy():
    raw = T.MEASURED_CODEC.encode(12_340_000_007, (0.1, -0.2), (0.3, 0.4))
    msg = _rclpy_deserialize(raw, T.MEASURED.type_name)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 340_000_007)
    assert msg.header.frame_id == ''
    assert list(msg.name) == ['pitch', 'elevator']
    assert list(msg.position) == [0.1, -0.2] and list(msg.velocity) == [0.3, 0.4]
    assert list(msg.effort) == []


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def test_named_vector_codec_matches_rclpy_and_rosbags():
    values = [float(i) * 1.5 - 3.0 for i in range(len(T.TRUE_STATE_FIELDS))]
    raw = T.TRUE_STATE_CODEC.encode(7_000_000_000, values)
    for msg in (_rclpy_deserialize(raw, T.TRUE_STATE.type_name),
                _typestore().deserialize_cdr(raw, T.TRUE_STATE.type_name)):
        assert list(msg.name) == list(T.TRUE_STATE_FIELDS)
        assert list(msg.position) == values
    assert T.named_from_raw(T.TRUE_STATE, raw, ('altitude_m',)) == (7_000_000_000, (values[2],))


def test_reference_and_clock_codecs_match_rclpy():
    msg = _rclpy_deserialize(T.REFERENCE_CODEC.encode(5_010_000_000, 0.05, -0.01, 0.002),
                             T.REFERENCE.type_name)
    assert list(msg.joint_names) == ['pitch']
    p = msg.points[0]
    assert (p.positions[0], p.velocities[0], p.accelerations[0]) == (0.05, -0.01, 0.002)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 10_000_000)
    clock = _rclpy_deserialize(T.CLOCK_CODEC.encode(150_000_000_000), T.CLOCK.type_name)
    assert (clock.clock.sec, clock.clock.nanosec) == (150, 0)
    assert T.stamp_of(T.CLOCK_CODEC.encode(123)) == 123


def test_decoders_invert_rclpy_serialization():
    """rclpy pads with arbitrary bytes; our decoder reads any JointState / trajectory."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = 3, 5
    m.header.frame_id = 'xyz'
    m.name = ['a', 'bcdef', 'gh']
    m.position, m.velocity, m.effort = [1.0, 2.0, 3.0], [4.0], [5.0, 6.0]
    assert T.decode_joint_state(serialize_message(m)) == (
        3_000_000_005, ['a', 'bcdef', 'gh'], (1.0, 2.0, 3.0), (4.0,), (5.0, 6.0))
    tr = JointTrajectory()
    tr.header.stamp.sec = 2
    tr.joint_names = ['pitch']
    tr.points = [JointTrajectoryPoint(positions=[0.1], velocities=[0.2], accelerations=[0.3])]
    assert T.decode_pitch_trajectory(serialize_message(tr)) == (2_000_000_000, (0.1, 0.2, 0.3))


def test_stamps_are_exact_integers():
    period = T.sample_time_ns(100.0)
    assert period == 10_000_000
    assert T.stamp_ns(15_000, period) == 150 * T.NS_PER_S
    assert T.seconds(T.stamp_ns(1234, period)) == 12.34
    with pytest.raises(ValueError, match='sample_rate_hz = 300.0'):
        T.sample_time_ns(300.0)   # 3.333... ms is not a whole number of ns


def test_non_finite_loop_value_names_topic_field_and_time():
    raw = T.ESTIMATE_CODEC.encode(1_250_000_000, (0.0, 0.0, math.nan, 2.8))
    with pytest.raises(T.LoopDataError, match=r'hsv/eso/estimate: position\[f_hat_radps2\] = '
                                              r'nan at t = 1.250000 s'):
        T.named_from_raw(T.ESTIMATE, raw, T.ESTIMATE_FIELDS)


def test_topic_names_are_relative_except_clock():
    for t in T.RECORDED + (T.READY, T.RUN_END):
        assert t.name == '/clock' or not t.name.startswith('/'), t.name
    assert T.fully_qualified('hsv/measured') == '/hsv/measured'
    assert T.fully_qualified('hsv/measured', '/run1') == '/run1/hsv/measured'
    assert T.contract_topic('/run1/hsv/measured') is T.MEASURED
    assert T.contract_topic('/clock') is T.CLOCK and T.contract_topic('/x/clock') is None


@pytest.mark.parametrize('codec,n', [(T.MEASURED_CODEC, 4), (T.TRUE_STATE_CODEC, 11),
                                     (T.REFERENCE_CODEC, 3), (T.ESTIMATE_CODEC, 4),
                                     (T.FIN_CMD_CODEC, 1), (T.CLOCK_CODEC, 0)])
def test_whole_run_encoding_equals_message_by_message(codec, n):
    rng = np.random.default_rng(2)
    t = np.arange(50, dtype=np.int64) * 10_000_000 + 1_999_999_999
    values = rng.standard_normal((50, n))
    many = codec.encode_many(t, values)
    for k in range(50):
        if codec is T.CLOCK_CODEC:
            one = codec.encode(int(t[k]))
        elif codec is T.REFERENCE_CODEC:
            one = codec.encode(int(t[k]), *values[k])
        elif codec is T.MEASURED_CODEC:
            one = codec.encode(int(t[k]), values[k, :2], values[k, 2:])
        else:
            one = codec.encode(int(t[k]), values[k])
        assert bytes(many[k]) == one
    t_back, v_back = codec.decode_many(many)
    assert np.array_equal(t_back, t) and np.array_equal(v_back, values)


def test_decode_many_refuses_another_layout():
    other = T.internals_codec(('a', 'b')).encode_many(np.zeros(3, np.int64), np.zeros((3, 2)))
    assert T.ESTIMATE_CODEC.decode_many(other) is None


def test_qos_table_and_its_rosbag2_form():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    loop = T.qos_profile(T.QOS_LOOP)
    assert loop.history == HistoryPolicy.KEEP_ALL and loop.reliability == \
        ReliabilityPolicy.RELIABLE and loop.durability == DurabilityPolicy.VOLATILE
    latched = T.qos_profile(T.QOS_LATCHED)
    assert latched.depth == 16 and latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert T.QOS_PROFILES[T.QOS_CLOCK] is T.QOS_PROFILES[T.QOS_LOOP]
    assert T.qos_rosbag2(T.QOS_LATCHED)['durability'] == 'transient_local'
    with pytest.raises(ValueError,
                       match="unknown QoS kind 'x': allowed loop, clock, latched, status"):
        T.qos_profile('x')


def test_the_roles_are_declared_once_and_every_topic_names_them():
    assert len(set(T.ROLES)) == len(T.ROLES) == 6 and T.ROLES[-1] == T.PLANT_ROLE   # last
    # the standby controller runs only with hand-overs (hsv-run then adds it to the wait)
    assert sorted(T.READY_ROLES) == sorted(set(T.ROLES) - {T.PLANT_ROLE, T.STANDBY_ROLE})
    for t in T.RECORDED + (T.RUN_END,):
        assert t.publisher in T.ROLES, t.name
        # a subscriber is a role, or a remark on who else may read it (e.g. 'every node ...')
        assert [s for s in t.subscribers if s in T.ROLES] or t is T.RUN_END, t.name
    assert T.READY.subscribers == (T.PLANT_ROLE,)
    assert f"({', '.join(T.READY_ROLES)})" in T.READY.doc
    assert T.expected_subscribers(T.MEASURED, 'hsv/measured') == len(T.MEASURED.subscribers) - 1
    assert T.expected_subscribers(T.REFERENCE, controllers=2) == len(T.REFERENCE.subscribers) + 1
    assert T.expected_subscribers(T.CLOCK, controllers=2) == len(T.CLOCK.subscribers)
