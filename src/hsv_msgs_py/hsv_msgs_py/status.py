"""Structured status from a node process to its supervisor: JSON lines on a pipe (ROS-free).

The supervisor (:mod:`hsv_bringup.supervisor`) opens a pipe per process and passes its write
end as the file descriptor named by ``$HSV_STATUS_FD``; a node reports what the orchestrator
needs to know (progress, warnings, the end of the run, a failure) with :func:`report`, one JSON
object per line, never mixed with its log output. Without the variable (a node started by hand)
:func:`report` does nothing.

Kinds used in this project: ``progress`` {t_s, messages, wall_s}, ``warning`` {text},
``complete`` {t_s, loop_wall_s, messages}, ``failed`` {reason, code}, ``bag`` {path, readable,
t_last_s, messages, error}, ``ready`` {role}.

Also the exit codes of every process (one table), :class:`ArgumentParser`, the command-line
parser of every command (a usage error is one line and exit code ``EXIT_CONFIG``), and the tail
every command shares: :func:`command_error` (an error it names: one line, its exit code) and
:func:`console_entry` (the entry point that exits without the interpreter's teardown).
"""
from __future__ import annotations

import argparse
import json
import os
import re
from collections.abc import Callable
from typing import Any

__all__ = ['STATUS_FD_VAR', 'report', 'parse', 'EXIT_OK', 'EXIT_FAILED', 'EXIT_CONFIG',
           'EXIT_LOOP', 'EXIT_WATCHDOG', 'EXIT_INTERRUPTED', 'EXIT_PIPE', 'exit_now',
           'ArgumentParser', 'usage_error_line', 'one_line', 'command_error', 'console_entry']

# The exit codes of every process of the product (nodes, run.sh, the tools), one table:
EXIT_OK = 0              # done, or a clean external shutdown (Ctrl-C of a node, SIGTERM)
EXIT_FAILED = 1          # the run failed (the orchestrator: a node died, the watchdog fired)
EXIT_CONFIG = 2          # bad configuration, parameter, usage, or an unreadable bag
EXIT_LOOP = 3            # malformed or non-finite loop data, a protocol violation; replay:
                         # the subscribers stopped taking messages
EXIT_WATCHDOG = 4        # a loop topic went silent or start-up timed out; replay: the wait
                         # for subscribers timed out
EXIT_INTERRUPTED = 130   # the orchestrator (run.sh, simulate.sh, campaign.sh) on Ctrl-C
EXIT_PIPE = 141          # a command whose reader closed the pipe (`hsv-trim ... | head -1`):
                         # 128 + SIGPIPE, what the shell reports for coreutils in that case

STATUS_FD_VAR = 'HSV_STATUS_FD'
_stream = None
_disabled = False


def report(kind: str, **fields: Any) -> None:
    """Send ``{"kind": kind, **fields}`` to the supervisor (no-op without a status pipe)."""
    global _stream, _disabled
    if _disabled:
        return
    if _stream is None:
        fd = os.environ.get(STATUS_FD_VAR)
        if not fd:
            _disabled = True
            return
        try:
            _stream = os.fdopen(int(fd), 'w', buffering=1, encoding='utf-8', closefd=False)
        except (OSError, ValueError):
            _disabled = True
            return
    try:
        _stream.write(json.dumps({'kind': kind, **fields}, allow_nan=True) + '\n')
        _stream.flush()
    except (OSError, ValueError):
        _disabled = True           # the supervisor is gone: nobody to tell


def parse(line: str) -> dict[str, Any] | None:
    """A status line back as a dict (None for a line that is not one)."""
    try:
        out = json.loads(line)
    except ValueError:
        return None
    return out if isinstance(out, dict) and 'kind' in out else None


def exit_now(code: int) -> None:
    """End a command-line process with ``code`` right away, after flushing its output: the
    interpreter's teardown with the compiled kernels loaded takes about 0.35 s here (numba and
    LLVM objects), which a command that is done does not need. For ``__main__`` and console
    entry points only (never inside a library call or a test)."""
    import sys
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code if isinstance(code, int) else 1)


# -- the command line of every command --------------------------------------------------------
# What argparse's type errors mean for a person ("invalid int value: 'abc'").
_ALLOWED_OF_TYPE = {'int': 'a whole number', 'float': 'a number'}


def usage_error_line(prog: str, message: str) -> str:
    """``<prog>: error: <argparse's message> (<what is allowed>; see --help)``, one line:
    the bad value as argparse names it, what a value of that type may be, and where the
    options are listed."""
    text = ' '.join(message.split())
    hint = 'see --help'
    m = re.search(r'invalid (\w+) value: ', text)
    if m and m.group(1) in _ALLOWED_OF_TYPE:
        hint = f'allowed {_ALLOWED_OF_TYPE[m.group(1)]}; {hint}'
    return f'{prog}: error: {text} ({hint})'


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with the product's rule for bad input: a bad option value, an unknown
    option or a missing argument is one line on stderr (:func:`usage_error_line`, no usage
    block) and exit code ``EXIT_CONFIG``, before anything is written; ``--help`` prints the
    full help. Every command builds its parser from this class."""

    def error(self, message: str):           # argparse: print the usage and message, exit 2
        self.exit(EXIT_CONFIG, usage_error_line(self.prog, message) + '\n')


def one_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's message (its type's name if it has none)."""
    lines = [line.strip() for line in str(exc).strip().splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


def command_error(prog: str, exc: BaseException | str, code: int = EXIT_CONFIG) -> int:
    """The tail of every command's ``main`` on an error it names: ``<prog>: error: <one
    line>`` on stderr (:func:`one_line` of an exception), and the exit code to return
    (``EXIT_CONFIG`` unless told)."""
    import sys
    print(f'{prog}: error: {exc if isinstance(exc, str) else one_line(exc)}', file=sys.stderr)
    return code


def _stdout_closed() -> bool:
    """Whether stdout's reader is gone: flushing it raises BrokenPipeError (EPIPE)."""
    import sys
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        return True
    except (OSError, ValueError):
        pass
    return False


def console_entry(main: Callable[[], int]) -> Callable[[], None]:
    """The console entry point ``cli`` of a command (its console script and its ``python -m``
    both call it): its ``main()``, then :func:`exit_now` with the code it returned (no
    interpreter teardown).

    In a pipe whose reader has stopped reading (``hsv-trim ... | head -1``) the command ends
    quietly with ``EXIT_PIPE`` (141 = 128 + SIGPIPE, what the shell reports for ``cat`` or
    ``yes`` there, so ``set -o pipefail`` treats it alike): a write to stdout, or the flush
    of what is left at the end, raises BrokenPipeError, and neither a traceback nor Python's
    "Exception ignored" line at teardown is printed. Python ignores SIGPIPE, so the write
    fails with EPIPE instead of ending the process; restoring SIGPIPE's default is not done,
    because it would also end a process on a socket whose peer has gone (the live view)."""
    def cli() -> None:
        """The console entry point: main(), then exit without the interpreter's teardown."""
        try:
            code = main()
        except BrokenPipeError:
            code = EXIT_PIPE
        if code != EXIT_PIPE and _stdout_closed():
            code = EXIT_PIPE
        exit_now(code)
    return cli
