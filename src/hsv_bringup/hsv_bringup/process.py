"""One supervised process as its supervisor sees it: its output lines and structured status
captured, bounded waits on them, its process group signalled, its end described (ROS-free).

:class:`ManagedProcess` is what :meth:`hsv_bringup.supervisor.Supervisor.start` and
``start_forked`` return: stdout and stderr are read line by line (tagged) by a thread each,
optionally copied to a log file (a failing log write, e.g. on a full disk, stops the copy with
one note instead of a traceback), and the status pipe's records (:mod:`hsv_msgs_py.status`)
arrive as dicts. Every wait is bounded and fails with :class:`WaitTimeout` saying what was seen
instead; a process killed by a signal is described by the signal's name (:func:`describe_exit`).
"""
from __future__ import annotations

import dataclasses
import os
import re
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

from hsv_msgs_py.status import parse

__all__ = ['ManagedProcess', 'OutputLine', 'WaitTimeout', 'describe_exit', 'POLL_PERIOD_S']

POLL_PERIOD_S = 0.02
TAIL_LINES = 20
EXIT_AFTER_EOF_S = 1.0   # a process that closed its output is reaped moments later
REAP_TIMEOUT_S = 2.0     # finish(): how long an ended process group may take to be reaped


class WaitTimeout(AssertionError):
    """A bounded wait failed; the message says what was seen instead."""


@dataclasses.dataclass(frozen=True)
class OutputLine:
    stream: str  # 'stdout' or 'stderr'
    text: str    # without the line ending


def describe_exit(code: int | None) -> str:
    """'is running', 'exited with code 3', 'killed by SIGKILL' ..."""
    if code is None:
        return 'is running'
    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    return f'exited with code {code}'



class ManagedProcess:
    """A child process in its own session, its output and status captured."""

    def __init__(self, name: str, log_path: Path | None) -> None:
        self.name = name
        self.stopped_by: str | None = None    # the last signal sent by shutdown()
        self.log_path = log_path
        self._log: IO[str] | None = None
        self.log_error: str | None = None
        self._lines: list[OutputLine] = []
        self.status: list[dict[str, Any]] = []
        self._open_streams = 3
        self._changed = threading.Condition()
        self._readers: list[threading.Thread] = []
        self._popen: subprocess.Popen | None = None
        self.pid = -1
        self._returncode: int | None = None
        if log_path is not None:
            try:
                self._log = open(log_path, 'w', encoding='utf-8')  # noqa: SIM115
            except OSError as exc:
                self.log_error = f'cannot write {log_path}: {exc.strerror}'

    # -- starting ----------------------------------------------------------------------------
    def attach(self, pid: int, pipes: Sequence[tuple[str, int]],
               popen: subprocess.Popen | None = None) -> None:
        """Take over the started process ``pid`` (its ``Popen``, if started by one; a forked
        child is reaped by pid) and read its pipes: (``'stdout'``, ``'stderr'`` or
        ``'status'``, read end) each."""
        self.pid, self._popen = pid, popen
        for stream, fd in pipes:
            t = threading.Thread(target=self._read, args=(stream, fd), daemon=True,
                                 name=f'{self.name}-{stream}')
            t.start()
            self._readers.append(t)

    def _read(self, stream: str, fd: int) -> None:
        with os.fdopen(fd, 'rb') as pipe:
            for raw in iter(pipe.readline, b''):
                text = raw.decode('utf-8', 'replace').rstrip('\r\n')
                if stream == 'status':
                    record = parse(text)
                    if record is None:
                        continue
                    with self._changed:
                        self.status.append(record)
                        self._changed.notify_all()
                    continue
                self._write_log(f'[{stream}] {text}\n' if stream == 'stderr' else text + '\n')
                with self._changed:
                    self._lines.append(OutputLine(stream, text))
                    self._changed.notify_all()
        with self._changed:
            self._open_streams -= 1
            self._changed.notify_all()

    def _write_log(self, text: str) -> None:
        if self._log is None:
            return
        try:
            self._log.write(text)
            self._log.flush()
        except OSError as exc:        # disk full: keep the lines in memory, say so once
            self.log_error = f'stopped writing {self.log_path}: {exc.strerror}'
            try:
                self._log.close()
            except OSError:
                pass
            self._log = None

    # -- state --------------------------------------------------------------------------------
    @property
    def returncode(self) -> int | None:
        """Exit code (negative: killed by that signal), or None while running."""
        if self._returncode is None:
            if self._popen is not None:
                self._returncode = self._popen.poll()
            else:
                try:
                    pid, status = os.waitpid(self.pid, os.WNOHANG)
                except ChildProcessError:
                    pid, status = self.pid, 0
                if pid == self.pid:
                    self._returncode = os.waitstatus_to_exitcode(status)
        return self._returncode

    def lines(self, stream: str | None = None) -> list[str]:
        """Output lines so far, of one stream or (default) both in arrival order."""
        with self._changed:
            return [line.text for line in self._lines if stream in (None, line.stream)]

    def output(self, stream: str | None = None) -> str:
        return '\n'.join(self.lines(stream))

    def tail(self, n: int = TAIL_LINES) -> str:
        """The last ``n`` lines, tagged with their stream, for failure messages."""
        with self._changed:
            last = self._lines[-n:]
        if not last:
            return '    (no output)'
        return '\n'.join(f'    [{line.stream}] {line.text}' for line in last)

    def error_line(self) -> str | None:
        """The process's own one-line error ('<name>: error: ...'), if it printed one."""
        for line in reversed(self.lines()):
            if ': error: ' in line:
                return line
        return None

    def describe(self) -> str:
        how = f' after {self.stopped_by}' if self.stopped_by and self.returncode is not None \
            else ''
        return f'{self.name} (pid {self.pid}) {describe_exit(self.returncode)}{how}'

    def _describe_failed_wait(self) -> str:
        """:meth:`describe` for a failed wait: once the output is closed, first give the exit
        (the pipes close a moment before the process can be reaped) up to EXIT_AFTER_EOF_S."""
        if self._open_streams == 0:
            deadline = time.monotonic() + EXIT_AFTER_EOF_S
            while self.returncode is None and time.monotonic() < deadline:
                time.sleep(POLL_PERIOD_S)
        return self.describe()

    def wait_for_output(self, pattern: str | re.Pattern[str], timeout_s: float = 10.0,
                        stream: str | None = None) -> re.Match[str]:
        """The first match of ``pattern`` in an output line since the start, waiting up to
        ``timeout_s``; fails early if the process closes its output without a match."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        checked = 0
        with self._changed:
            while True:
                for line in self._lines[checked:]:
                    match = regex.search(line.text) if stream in (None, line.stream) else None
                    if match:
                        return match
                checked = len(self._lines)
                remaining = deadline - time.monotonic()
                if self._open_streams == 0 or remaining <= 0:
                    break
                self._changed.wait(remaining)
        why = ('its output closed before a match' if self._open_streams == 0
               else f'no match within {timeout_s:g} s')
        raise WaitTimeout(f'{self.name}: waiting for output {regex.pattern!r}: {why}; '
                          f'{self._describe_failed_wait()}; last lines:\n{self.tail()}')

    def wait_for_status(self, kind: str, timeout_s: float = 10.0,
                        predicate: Callable[[dict], bool] | None = None) -> dict[str, Any]:
        """The first status record of ``kind`` (matching ``predicate``), waiting up to
        ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                for rec in self.status:
                    if rec['kind'] == kind and (predicate is None or predicate(rec)):
                        return rec
                remaining = deadline - time.monotonic()
                if self._open_streams == 0 or remaining <= 0:
                    break
                self._changed.wait(remaining)
        raise WaitTimeout(f'{self.name}: no {kind!r} status within {timeout_s:g} s; '
                          f'{self._describe_failed_wait()}; status so far: {self.status[-3:]}; '
                          f'last lines:\n{self.tail()}')

    def group_alive(self) -> bool:
        """True while the process or any other member of its process group is alive."""
        return self.returncode is None or bool(_group_members(self.pid))

    def signal_group(self, sig: signal.Signals) -> None:
        self.stopped_by = sig.name
        try:
            os.killpg(self.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def finish(self, timeout_s: float = REAP_TIMEOUT_S) -> None:
        """Reap the process (waiting up to ``timeout_s``) and let the readers drain the pipes
        (after the group is gone)."""
        deadline = time.monotonic() + timeout_s
        while self.returncode is None and time.monotonic() < deadline:
            time.sleep(POLL_PERIOD_S)
        for reader in self._readers:
            reader.join(timeout=1.0)
        if self._log is not None:
            try:
                self._log.close()
            except OSError:
                pass
            self._log = None


def _group_members(pgid: int) -> list[int]:
    """Pids of the live (non-zombie) processes in process group ``pgid`` (Linux /proc)."""
    members = []
    for entry in os.scandir('/proc'):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, 'stat').read_text()
        except OSError:
            continue
        state, _ppid, pgrp = stat[stat.rindex(')') + 2:].split()[:3]
        if int(pgrp) == pgid and state not in ('Z', 'X'):
            members.append(int(entry.name))
    return members

