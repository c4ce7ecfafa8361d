"""Tests of the process supervisor (hsv_bringup.supervisor) and the test launcher built on it
(hsv_testing.launch), with the throwaway processes of _harness_nodes.py: readiness, output and
message waits that fail with what was seen, the SIGINT -> SIGTERM -> SIGKILL phases, forked
children, structured status, localhost-only environments, unique domains, Fast DDS files of
killed nodes.

Run: python -m pytest -p no:cacheprovider test/test_harness.py
"""
from __future__ import annotations

import fcntl
import os
import signal
import time
from pathlib import Path

import pytest

from hsv_bringup import rosenv
from hsv_bringup.fastdds_shm import SHM_DIR, fastdds_shm_names
from hsv_bringup.process import WaitTimeout, describe_exit
from hsv_msgs_py import status
from hsv_testing.launch import Launcher, ProbeTimeout

pytestmark = pytest.mark.ros

NODES = '_harness_nodes'
TOPIC = '/harness_chatter'
TALKER_PERIOD_S = '0.05'
# Short shutdown phases for processes that are expected to ignore them.
SHORT_PHASE_S = 0.3
# A wait expected to fail: long enough to be a real wait, short to keep the suite fast.
FAILING_WAIT_S = 0.5


def _lock_is_held(path: Path) -> bool:
    """True if another open file holds a flock on ``path`` (Fast DDS's owner-alive marker)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def _open_here(path: Path) -> bool:
    """True if this process has ``path`` open (a domain reservation is an open, locked file)."""
    fds = Path('/proc/self/fd')
    return any(os.path.realpath(fds / fd) == str(path.resolve()) for fd in os.listdir(fds))


def _is_gone(pid: int) -> bool:
    """True if ``pid`` no longer exists or is a zombie (nobody may reap it in a container)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except FileNotFoundError:
        return True
    return stat[stat.rindex(')') + 2] in 'ZX'


def test_talker_readiness_topic_and_clean_sigint_exit(ros_launch: Launcher) -> None:
    from std_msgs.msg import String

    talker = ros_launch.start_module('talker', NODES, 'talker', TOPIC, TALKER_PERIOD_S)
    ros_launch.wait_for_output(talker, r'^talker ready$')
    msg = ros_launch.wait_for_message(TOPIC, String, lambda m: m.data.startswith('hello '))
    assert msg.data.split()[1].isdigit()
    ros_launch.ros.wait_for_publishers(TOPIC, 1)

    codes = ros_launch.shutdown()

    assert codes == {'talker': 0}
    assert talker.stopped_by == 'SIGINT'
    ros_launch.assert_exit_codes({'talker': 0})
    ros_launch.assert_exit_codes()  # None: every process exited 0
    # The profile parsed (a broken one only logs this and falls back to the defaults).
    assert 'XMLPARSER' not in talker.output()


def test_child_environment_is_localhost_only(ros_launch: Launcher) -> None:
    env = ros_launch.environment()
    assert env['ROS_DOMAIN_ID'] == str(ros_launch.domain_id)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'   # the profile decides
    assert env['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).is_file()
    assert env['FASTDDS_DEFAULT_PROFILES_FILE'] == env['FASTRTPS_DEFAULT_PROFILES_FILE']
    assert 'ROS_STATIC_PEERS' not in rosenv.ros_environment(1, {'ROS_STATIC_PEERS': '10.0.0.1'})


def test_domain_ids_are_unique_while_held() -> None:
    held = [rosenv.allocate_domain_id() for _ in range(3)]
    try:
        assert len(set(held)) == 3
        assert all(i in rosenv.DOMAIN_ID_RANGE for i in held)
    finally:
        for domain_id in held:
            rosenv.release_domain_id(domain_id)


def test_sigkill_escalation_kills_the_whole_group(ros_launch: Launcher) -> None:
    stubborn = ros_launch.start_module('stubborn', NODES, 'stubborn')
    child_pid = int(ros_launch.wait_for_output(stubborn, r'child=(\d+)').group(1))

    started = time.monotonic()
    codes = ros_launch.shutdown(sigint_timeout_s=SHORT_PHASE_S, sigterm_timeout_s=SHORT_PHASE_S)

    assert codes == {'stubborn': -signal.SIGKILL}
    assert stubborn.stopped_by == 'SIGKILL'
    assert _is_gone(child_pid), 'the child in the process group survived'
    assert time.monotonic() - started < 2 * SHORT_PHASE_S + 2.0
    with pytest.raises(AssertionError, match=r'stubborn: expected exit code 0.*after SIGKILL'):
        ros_launch.assert_exit_codes({'stubborn': 0})


def test_output_wait_fails_with_what_was_seen(ros_launch: Launcher) -> None:
    chatty = ros_launch.start_module('chatty', NODES, 'chatty', '3', '-1')  # then sleeps
    ros_launch.wait_for_output(chatty, r'line 2')

    started = time.monotonic()
    with pytest.raises(WaitTimeout) as failure:
        ros_launch.wait_for_output(chatty, r'never printed', timeout_s=FAILING_WAIT_S)

    assert time.monotonic() - started >= FAILING_WAIT_S
    message = str(failure.value)
    assert "'never printed'" in message and 'no match within 0.5 s' in message
    assert 'is running' in message and '[stdout] line 2' in message


def test_output_wait_fails_early_when_the_process_exits(ros_launch: Launcher) -> None:
    chatty = ros_launch.start_module('chatty', NODES, 'chatty', '2', '3')

    started = time.monotonic()
    with pytest.raises(WaitTimeout, match=r'exited with code 3(.|\n)*\[stdout\] line 1'):
        ros_launch.wait_for_output(chatty, r'never printed', timeout_s=30.0)

    assert time.monotonic() - started < 5.0
    ros_launch.assert_exit_codes({'chatty': 3})


def test_message_wait_fails_with_what_was_seen(ros_launch: Launcher) -> None:
    from std_msgs.msg import String

    with pytest.raises(ProbeTimeout, match=r'none received; publishers on the topic now: 0'):
        ros_launch.wait_for_message('/nobody_publishes', String, timeout_s=FAILING_WAIT_S)

    talker = ros_launch.start_module('talker', NODES, 'talker', TOPIC, TALKER_PERIOD_S)
    ros_launch.wait_for_output(talker, r'talker ready')
    ros_launch.wait_for_message(TOPIC, String)
    seen = r"received, the last: .*hello \d+.*publishers on the topic now: 1"
    with pytest.raises(ProbeTimeout, match=seen):
        ros_launch.wait_for_message(TOPIC, String, lambda m: m.data == 'bye',
                                    timeout_s=FAILING_WAIT_S)


def test_launcher_releases_its_domain(new_launcher) -> None:
    with new_launcher() as launcher:
        lock = rosenv.LOCK_DIR / f'{launcher.domain_id}.lock'
        assert _lock_is_held(lock) and _open_here(lock)
    assert not _open_here(lock)      # (another process may take the free id at once)


def test_close_removes_shm_files_of_a_killed_node(new_launcher) -> None:
    from std_msgs.msg import String

    before = fastdds_shm_names()
    with new_launcher() as launcher:
        talker = launcher.start_module('talker', NODES, 'talker', TOPIC, TALKER_PERIOD_S)
        launcher.wait_for_message(TOPIC, String)  # its segments and ports exist now
        talker.signal_group(signal.SIGKILL)  # no chance to clean up after itself
        launcher.shutdown()
        left_by_kill = {n for n in fastdds_shm_names() - before
                        if n.endswith('_el') and not _lock_is_held(SHM_DIR / n)}
        assert left_by_kill, 'expected the SIGKILL to leave Fast DDS files behind'
    dead_after_close = {n for n in left_by_kill if (SHM_DIR / n).exists()}
    assert not dead_after_close


def _forked_child() -> int:
    print('child says hello', flush=True)
    status.report('progress', t_s=1.5)
    return 7


def test_forked_child_output_status_and_exit_code(new_launcher) -> None:
    with new_launcher() as launcher:
        child = launcher.start_forked('child', _forked_child)
        child.wait_for_output(r'^child says hello$')
        assert child.wait_for_status('progress')['t_s'] == 1.5
        deadline = time.monotonic() + 10.0      # let it return: shutdown()'s SIGINT would
        while child.returncode is None and time.monotonic() < deadline:   # interrupt it (0)
            time.sleep(0.01)
        launcher.shutdown()
        assert child.returncode == 7
        assert os.environ.get(status.STATUS_FD_VAR) is None   # the parent is untouched


def test_exit_descriptions_name_the_signal() -> None:
    assert describe_exit(None) == 'is running'
    assert describe_exit(3) == 'exited with code 3'
    assert describe_exit(-9) == 'killed by SIGKILL'
    assert describe_exit(-15) == 'killed by SIGTERM'
