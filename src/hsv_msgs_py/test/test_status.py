"""The tail every command shares (hsv_msgs_py.status): an error it names is one line
``<prog>: error: ...`` on stderr and the exit code it returns; the console entry point exits
with main()'s code."""
import pytest

from hsv_msgs_py import status


def test_an_error_is_its_first_line_and_the_code_returned(capsys):
    assert status.command_error('hsv-x', ValueError('bad value\n  detail')) == status.EXIT_CONFIG
    assert status.command_error('hsv-x', 'writing out: disk full', status.EXIT_FAILED) == 1
    assert status.command_error('hsv-x', OSError()) == status.EXIT_CONFIG
    out, err = capsys.readouterr()
    assert out == '' and err.splitlines() == ['hsv-x: error: bad value',
                                             'hsv-x: error: writing out: disk full',
                                             'hsv-x: error: OSError']


def test_the_console_entry_exits_with_main_s_code(monkeypatch):
    codes = []
    monkeypatch.setattr(status, 'exit_now', codes.append)
    status.console_entry(lambda: 3)()
    assert codes == [3]


@pytest.mark.parametrize('message,line', [('first\nsecond', 'first'), ('\n  x  \n', 'x'),
                                          ('', 'KeyError')])
def test_one_line(message, line):
    exc = KeyError() if not message else RuntimeError(message)
    assert status.one_line(exc) == line
