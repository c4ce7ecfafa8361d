"""``/diagnostics``: the loop's health once a wall second (diagnostic_msgs/DiagnosticArray), as
rqt_robot_monitor and Foxglove read it.

Verifies: the status's level and text from the loop's state (OK running, WARN outside the fit
box, ERROR once failed; the watchdog's state), the message built from it; end to end, a run
publishes it on ``/diagnostics`` with the declared QoS, seen by a separate monitor node, with
the simulated time, samples, real-time factor, watchdog and fit box, and the bag does not
record it.
"""
from __future__ import annotations

import json
import time

import pytest

from hsv_bag.rosbag2 import open_bag
from hsv_bringup import diagnostics as D
from hsv_msgs_py import topics as T

KEYS = ['sim time [s]', 'samples written', 'final sample', 'real-time factor',
        'real-time factor (run)', 'watchdog', 'fit box', 'outcome']
RUN_TIMEOUT_S = 120.0


def status(**kw):
    args = dict(t_s=1.5, samples=151, final_samples=301, sim_delta_s=1.0, wall_delta_s=0.5,
                sim_run_s=1.5, wall_run_s=1.0, since_last_s=0.01, watchdog_s=5.0,
                box_events=(), failure=None, outcome='stopped')
    return D.loop_status(**{**args, **kw})


def test_the_status_follows_the_loop():
    s = status()
    assert (s.level, s.message) == (D.OK, 'running')
    assert [k for k, _v in s.values] == KEYS
    v = dict(s.values)
    assert v['real-time factor'] == '2' and v['real-time factor (run)'] == '1.5'
    assert v['watchdog'] == 'armed: last loop message 0.01 s ago, limit 5 s'
    assert v['fit box'] == 'inside' and v['samples written'] == '151'
    s = status(t_s=None, samples=0, since_last_s=None, sim_delta_s=-1.0, sim_run_s=-1.0)
    assert (s.level, s.message) == (D.OK, 'waiting for the loop')
    assert dict(s.values)['watchdog'] == 'waiting for the first loop message'
    assert dict(s.values)['real-time factor'] == 'n/a'
    s = status(box_events=['mach from t = 1.000 s'])
    assert (s.level, s.message) == (D.WARN, 'outside the winged-cone fit box')
    assert dict(s.values)['fit box'] == 'left: mach from t = 1.000 s'
    s = status(failure='watchdog: no loop data for 5 s: hsv/fin_cmd', outcome='failed: x')
    assert s.level == D.ERROR and s.message.startswith('run failed: watchdog')
    assert dict(s.values)['watchdog'] == 'fired'
    assert status(outcome='complete').message == 'run complete'


def test_the_message_is_a_diagnostic_array():
    from builtin_interfaces.msg import Time
    msg = D.diagnostic_array(status(box_events=['alpha']), Time(sec=1, nanosec=5), '/recorder')
    assert msg.header.stamp.sec == 1 and len(msg.status) == 1
    s = msg.status[0]
    assert (s.level, s.name, s.hardware_id) == (bytes([D.WARN]), 'recorder: loop', 'hsv-run')
    assert [kv.key for kv in s.values] == KEYS


def test_the_topic_is_declared_and_not_recorded():
    assert T.DIAGNOSTICS.name == '/diagnostics'
    assert T.DIAGNOSTICS.type_name == 'diagnostic_msgs/msg/DiagnosticArray'
    assert T.DIAGNOSTICS in T.UNRECORDED and T.DIAGNOSTICS not in T.RECORDED
    assert T.contract_topic('/diagnostics') is T.DIAGNOSTICS
    assert '`/diagnostics`' in T.topic_table_markdown()


@pytest.mark.ros
def test_a_run_publishes_its_status_once_a_wall_second(ros_launch, tmp_path):
    watcher = ros_launch.start_module('watcher', '_diagnostics_watcher')
    ros_launch.wait_for_output(watcher, r'watching', 20.0)
    run_dir = tmp_path / 'run'
    run = ros_launch.start_module('run', 'hsv_bringup.run', '--real-time-factor', '1',
                                  '--duration', '3', '--out', str(run_dir), '--domain-id',
                                  str(ros_launch.domain_id))
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while (run.returncode is None or watcher.returncode is None) \
            and time.monotonic() < deadline:
        time.sleep(0.05)              # the watcher exits by itself at the end of the run
    ros_launch.shutdown()
    assert ros_launch.exit_codes['run'] == 0, run.tail()
    assert ros_launch.exit_codes['watcher'] == 0, watcher.tail()
    statuses = [json.loads(line) for line in watcher.lines('stdout') if line.startswith('{')]
    running = [s for s in statuses if s['message'] == 'running']
    # 3 s simulated at real time: statuses at about 1 s and 2 s of the loop at least.
    assert len(running) >= 2, statuses
    for s in statuses:
        assert (s['name'], s['hardware_id'], list(s['values'])) == \
            ('recorder: loop', 'hsv-run', KEYS)
        assert s['level'] == D.OK and s['values']['fit box'] == 'inside'
    samples = [int(s['values']['samples written']) for s in running]
    assert samples == sorted(samples) and samples[-1] > samples[0] > 0
    for s in running:
        v = s['values']
        assert v['watchdog'].startswith('armed: last loop message ')
        assert float(v['real-time factor (run)']) > 0 and float(v['real-time factor']) > 0
        assert v['final sample'] == '301'
        # Stamped with the simulated time (the recorder's clock: use_sim_time).
        assert 0 < s['stamp_ns'] <= 3 * T.NS_PER_S
    recorded = {name for name, _t, _r in open_bag(run_dir / 'bag').iter_raw()}
    assert '/hsv/measured' in recorded and '/diagnostics' not in recorded
