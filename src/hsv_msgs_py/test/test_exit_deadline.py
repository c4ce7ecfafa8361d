"""The deadline on a node's ROS teardown (hsv_msgs_py.exit_deadline): a process stuck in a C
call that holds the interpreter lock (what a stalled middleware teardown looked like) still
ends with the code it was given, after its stacks are dumped; a cancelled deadline does
nothing."""
import subprocess
import sys
import textwrap
import time

import pytest

from hsv_msgs_py.exit_deadline import ExitDeadline

_STUCK = textwrap.dedent('''
    import ctypes, sys
    from hsv_msgs_py.exit_deadline import ExitDeadline
    deadline = ExitDeadline(0.2, 0.5, int(sys.argv[1]))
    assert deadline.armed
    print('armed', flush=True)
    ctypes.PyDLL('libc.so.6').sleep(30)   # holds the GIL: no Python thread can run
    print('woke up', flush=True)
''')


@pytest.mark.parametrize('code', [0, 3])
def test_a_process_stuck_holding_the_gil_exits_with_the_code(code):
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, '-c', _STUCK, str(code)], capture_output=True,
                          text=True, timeout=20)
    elapsed = time.monotonic() - t0
    assert done.returncode == code, done.stderr
    assert done.stdout == 'armed\n'
    assert 'Timeout (0:00:00.200000)!' in done.stderr   # faulthandler's dump names the place
    assert 'in <module>' in done.stderr
    assert elapsed < 15.0                               # not the 30 s sleep


def test_a_cancelled_deadline_neither_dumps_nor_exits():
    done = subprocess.run([sys.executable, '-c', textwrap.dedent('''
        import time
        from hsv_msgs_py.exit_deadline import ExitDeadline
        d = ExitDeadline(0.1, 0.2, 5)
        d.cancel()
        d.cancel()
        time.sleep(0.6)
        print('alive')
    ''')], capture_output=True, text=True, timeout=20)
    assert (done.returncode, done.stdout, done.stderr) == (0, 'alive\n', '')


@pytest.mark.parametrize('dump,exit_,code', [(0.0, 1.0, 0), (2.0, 1.0, 0), (1.0, 2.0, 256),
                                             (1.0, 2.0, -1)])
def test_bad_arguments_are_refused(dump, exit_, code):
    with pytest.raises(ValueError):
        ExitDeadline(dump, exit_, code)
