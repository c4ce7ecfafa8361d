"""hsv_testing.launch without ROS: the probe's topic recorder waits and fails with what it saw,
and the launcher drives a supervisor (here a stand-in) and asserts exit codes. The launcher
on the product's supervisor, with real processes and the probe, is test/test_harness.py."""
from __future__ import annotations

import threading

import pytest

from hsv_testing.launch import Launcher, ProbeTimeout, TopicRecorder, launch_fixture


class FakeProcess:
    def __init__(self, name, code):
        self.name, self.returncode = name, code

    def describe(self):
        return f'{self.name} exited with code {self.returncode}'

    def tail(self):
        return '    (no output)'

    def wait_for_output(self, pattern, timeout_s, stream):
        return (self.name, pattern, timeout_s, stream)


class FakeSupervisor:
    def __init__(self):
        self.domain_id = 42
        self.processes = {}
        self.calls = []

    def start_module(self, name, module, *args, env=None):
        self.calls.append(('start_module', name, module, args, env))
        self.processes[name] = FakeProcess(name, 0)
        return self.processes[name]

    def shutdown(self, *args, **kwargs):
        self.calls.append(('shutdown', args, kwargs))
        return self.exit_codes

    @property
    def exit_codes(self):
        return {n: p.returncode for n, p in self.processes.items()}

    def report(self):
        return 'report'

    def close(self):
        self.calls.append(('close',))


def test_recorder_returns_the_first_match_from_the_start_index():
    rec = TopicRecorder('/chatter', lambda: 1)
    for text in ('a', 'b1', 'b2'):
        rec._on_message(text)
    assert rec.wait_for(lambda m: m.startswith('b'), timeout_s=0.1) == 'b1'
    assert rec.wait_for(lambda m: m.startswith('b'), timeout_s=0.1, start_index=2) == 'b2'
    assert rec.messages == ['a', 'b1', 'b2']


def test_recorder_wakes_up_on_a_message_from_another_thread():
    rec = TopicRecorder('/chatter', lambda: 1)
    threading.Timer(0.05, rec._on_message, args=('late',)).start()
    assert rec.wait_for(timeout_s=5.0) == 'late'


def test_recorder_timeout_says_what_was_seen():
    rec = TopicRecorder('/chatter', lambda: 3)
    with pytest.raises(ProbeTimeout, match=r"/chatter: no a message within 0.05 s; none "
                                           r"received; publishers on the topic now: 3"):
        rec.wait_for(timeout_s=0.05)
    rec._on_message('hello 1')
    with pytest.raises(ProbeTimeout, match=r"matching the predicate within 0.05 s; 1 received,"
                                           r" the last: 'hello 1'"):
        rec.wait_for(lambda m: m == 'bye', timeout_s=0.05)
    assert issubclass(ProbeTimeout, AssertionError)          # a failed wait fails the test


def test_launcher_drives_its_supervisor_and_asserts_exit_codes():
    sup = FakeSupervisor()
    with Launcher(sup) as launch:
        assert launch.domain_id == 42
        proc = launch.start_module('talker', 'my_pkg.talker', '--fast', env={'A': '1'})
        assert launch.wait_for_output('talker', 'ready', 2.0) == ('talker', 'ready', 2.0, None)
        assert launch.wait_for_output(proc, 'x')[0] == 'talker'
        launch.shutdown(1.0, 0.5)
        launch.assert_exit_codes()
        proc.returncode = -9
        with pytest.raises(AssertionError, match=r'talker: expected exit code 0, but talker '
                                                 r'exited with code -9'):
            launch.assert_exit_codes()
        with pytest.raises(AssertionError, match=r'listener: never started'):
            launch.assert_exit_codes({'listener': 0})
    assert sup.calls == [('start_module', 'talker', 'my_pkg.talker', ('--fast',), {'A': '1'}),
                         ('shutdown', (1.0, 0.5), {}), ('shutdown', (), {}), ('close',)]
    launch.close()                                           # idempotent
    assert sup.calls[-1] == ('close',) and len(sup.calls) == 4


my_launch = launch_fixture(FakeSupervisor, name='my_launch')
SEEN: list[Launcher] = []


def test_launch_fixture_gives_a_launcher_on_a_new_supervisor(my_launch):
    assert isinstance(my_launch, Launcher) and isinstance(my_launch.supervisor, FakeSupervisor)
    assert my_launch.supervisor.calls == []
    SEEN.append(my_launch)


def test_launch_fixture_closed_the_last_one(my_launch):
    assert SEEN and SEEN[0].supervisor.calls[-1] == ('close',)
    assert my_launch.supervisor is not SEEN[0].supervisor
