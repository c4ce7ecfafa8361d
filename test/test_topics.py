"""The topic contract: codecs produce the intended messages, decoders invert rclpy, docs in sync."""
import math
import re
from pathlib import Path

import pytest

from hsv_msgs_py import topics as T

REPO = Path(__file__).resolve().parents[1]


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


def test_named_vector_codec_matches_rclpy_and_rosbags():
    from hsv_bringup.bag import typestore
    values = [float(i) * 1.5 - 3.0 for i in range(len(T.TRUE_STATE_FIELDS))]
    raw = T.TRUE_STATE_CODEC.encode(7_000_000_000, values)
    for msg in (_rclpy_deserialize(raw, T.TRUE_STATE.type_name),
                typestore().deserialize_cdr(raw, T.TRUE_STATE.type_name)):
        assert list(msg.name) == list(T.TRUE_STATE_FIELDS)
        assert list(msg.position) == values
        assert T.named_values(T.TRUE_STATE, msg)['altitude_m'] == values[2]


def test_reference_and_clock_codecs_match_rclpy():
    msg = _rclpy_deserialize(T.REFERENCE_CODEC.encode(5_010_000_000, 0.05, -0.01, 0.002),
                             T.REFERENCE.type_name)
    assert list(msg.joint_names) == ['pitch']
    assert T.reference_values(msg) == (0.05, -0.01, 0.002)
    assert T.msg_stamp_ns(msg) == 5_010_000_000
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
    from hsv_bringup.bag import typestore
    raw = T.ESTIMATE_CODEC.encode(1_250_000_000, (0.0, 0.0, math.nan, 2.8))
    msg = typestore().deserialize_cdr(raw, T.ESTIMATE.type_name)
    with pytest.raises(T.LoopDataError, match=r'hsv/eso/estimate: f_hat_radps2 = nan at '
                                              r't = 1.250000 s'):
        T.named_values(T.ESTIMATE, msg)


def test_readme_topic_table_is_the_generated_one():
    readme = (REPO / 'README.md').read_text()
    block = re.search(r'<!-- topic-table:start -->\n(.*?)\n<!-- topic-table:end -->', readme,
                      re.S)
    assert block, 'README has no topic table markers'
    assert block.group(1) == T.topic_table_markdown()


def test_topic_names_are_relative_except_clock():
    for t in T.RECORDED + (T.READY,):
        assert t.name == '/clock' or not t.name.startswith('/'), t.name
