"""The one process supervisor: node processes on a domain of their own, their output and
status captured, shutdown SIGINT → SIGTERM → SIGKILL (ROS-free).

Used by ``hsv-run`` (the node graph), the campaign's node-graph reruns and the tests' launcher
(test/harness.py), in launch_testing's habits: processes start in their own session (so a
signal reaches a node and its children, and a Ctrl-C in the terminal reaches only the
orchestrator), every wait is bounded, exit codes are read after shutdown, and a process killed
by a signal is described by the signal's name.

Two ways to start a process:

* :meth:`Supervisor.start`: ``argv`` through ``subprocess.Popen`` (any program);
* :meth:`Supervisor.start_forked`: a Python callable in a forked child of this process, which
  has imported everything already (rclpy, numpy, the compiled kernels): a node starts in
  tens of milliseconds instead of a second of imports. The child gets its own session, its
  environment, its output pipes and its status pipe, and SIGTERM if this process dies.

Each process's stdout and stderr are captured line by line (tagged), optionally copied to a log
file (a failing log write, e.g. on a full disk, stops the copy with one note instead of a
traceback), and its structured status (:mod:`hsv_msgs_py.status`) arrives as dicts.
"""
from __future__ import annotations

import dataclasses
import fcntl
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from hsv_msgs_py import rosenv
from hsv_msgs_py.status import STATUS_FD_VAR, parse

__all__ = ['Supervisor', 'ManagedProcess', 'OutputLine', 'WaitTimeout', 'describe_exit',
           'remove_dead_fastdds_shm', 'remove_stale_fastdds_ports', 'SIGINT_TIMEOUT_S',
           'SIGTERM_TIMEOUT_S']

SIGINT_TIMEOUT_S = 5.0     # launch's shutdown phases: after SIGINT, after SIGTERM, then SIGKILL
SIGTERM_TIMEOUT_S = 3.0
SIGKILL_TIMEOUT_S = 2.0
POLL_PERIOD_S = 0.02
TAIL_LINES = 20
SHM_DIR = Path('/dev/shm')
_PR_SET_PDEATHSIG, _PR_SET_NAME = 1, 15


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


def _prctl(option: int, arg: Any) -> None:
    try:
        import ctypes
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(option, arg)
    except (OSError, AttributeError):
        pass


def _pdeathsig() -> None:
    _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)     # children stop if the supervisor dies


def _exec_child() -> None:
    """``preexec_fn`` of a started program: SIGTERM if the supervisor dies, and SIGINT/SIGTERM
    at their defaults, unblocked (a supervisor started as a background job inherits SIGINT
    ignored, which a program would keep across exec and then never stop on SIGINT)."""
    _pdeathsig()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))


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

    # -- starting ----------------------------------------------------------------------------
    def _open_log(self) -> None:
        if self.log_path is not None:
            try:
                self._log = open(self.log_path, 'w', encoding='utf-8')  # noqa: SIM115
            except OSError as exc:
                self.log_error = f'cannot write {self.log_path}: {exc.strerror}'

    def _start_readers(self, pipes: Sequence[tuple[str, int]]) -> None:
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
                          f'{self.describe()}; last lines:\n{self.tail()}')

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
                          f'{self.describe()}; status so far: {self.status[-3:]}; last lines:\n'
                          f'{self.tail()}')

    def latest_status(self, kind: str) -> dict[str, Any] | None:
        with self._changed:
            for rec in reversed(self.status):
                if rec['kind'] == kind:
                    return rec
        return None

    def group_alive(self) -> bool:
        """True while the process or any other member of its process group is alive."""
        return self.returncode is None or bool(_group_members(self.pid))

    def signal_group(self, sig: signal.Signals) -> None:
        self.stopped_by = sig.name
        try:
            os.killpg(self.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def finish(self) -> None:
        """Reap the process and let the readers drain the pipes (after the group is gone)."""
        deadline = time.monotonic() + SIGKILL_TIMEOUT_S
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


class Supervisor:
    """The processes of one run (or one test) on one ROS domain.

    ``domain_id`` None reserves a free one (:func:`hsv_msgs_py.rosenv.allocate_domain_id`) and
    releases it at :meth:`close`. ``log_dir`` (optional) receives ``<name>.log`` per process.
    ``pythonpath`` is prepended to the children's PYTHONPATH.
    """

    def __init__(self, domain_id: int | None = None, log_dir: Path | None = None,
                 pythonpath: Sequence[str] = (), cwd: Path | None = None) -> None:
        self._owns_domain = domain_id is None
        self.domain_id = rosenv.allocate_domain_id() if domain_id is None else domain_id
        self.log_dir = log_dir
        self.pythonpath = list(pythonpath)
        self.cwd = cwd
        self.processes: dict[str, ManagedProcess] = {}
        remove_stale_fastdds_ports(self.domain_id)   # before any participant opens one
        self._shm_before = _fastdds_shm_names()
        self._own_fds: set[int] = set()
        self._closed = False

    def environment(self, extra: Mapping[str, str] | None = None) -> dict[str, str]:
        """The children's environment: loopback-only ROS on this domain (see rosenv)."""
        env = rosenv.ros_environment(self.domain_id)
        if self.pythonpath:
            env['PYTHONPATH'] = os.pathsep.join(
                [*self.pythonpath, *filter(None, [env.get('PYTHONPATH')])])
        env.update(extra or {})
        return env

    def _new(self, name: str) -> ManagedProcess:
        if name in self.processes:
            raise ValueError(f'a process named {name!r} was already started')
        log = self.log_dir / f'{name}.log' if self.log_dir is not None else None
        proc = ManagedProcess(name, log)
        proc._open_log()
        self.processes[name] = proc
        return proc

    def start(self, name: str, argv: Sequence[str], env: Mapping[str, str] | None = None,
              cwd: Path | None = None) -> ManagedProcess:
        """Start ``argv`` as process ``name`` (``env`` adds or overrides variables)."""
        proc = self._new(name)
        status_r, status_w = os.pipe()
        environ = self.environment(env)
        environ[STATUS_FD_VAR] = str(status_w)
        proc._popen = subprocess.Popen(
            list(argv), env=environ, cwd=cwd or self.cwd, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
            pass_fds=(status_w,), preexec_fn=_exec_child)
        os.close(status_w)
        proc.pid = proc._popen.pid
        out_fd = os.dup(proc._popen.stdout.fileno())
        err_fd = os.dup(proc._popen.stderr.fileno())
        proc._popen.stdout.close()
        proc._popen.stderr.close()
        proc._start_readers([('stdout', out_fd), ('stderr', err_fd), ('status', status_r)])
        return proc

    def start_module(self, name: str, module: str, *args: str,
                     env: Mapping[str, str] | None = None) -> ManagedProcess:
        """Start ``python -m module args...`` with this interpreter."""
        return self.start(name, [sys.executable, '-m', module, *args], env=env)

    def start_forked(self, name: str, target: Callable[[], int],
                     env: Mapping[str, str] | None = None) -> ManagedProcess:
        """Run ``target()`` (returning an exit code) in a forked child named ``name``."""
        proc = self._new(name)
        pipes = [os.pipe() for _ in range(3)]          # stdout, stderr, status
        environ = self.environment(env)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:                                    # the child
            code = 1
            try:
                os.setsid()
                _pdeathsig()
                _prctl(_PR_SET_NAME, f'hsv-{name}'[:15].encode())
                signal.signal(signal.SIGINT, signal.default_int_handler)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))
                for fd in self._own_fds:                # other children's pipe ends
                    try:
                        os.close(fd)
                    except OSError:
                        pass
                for r, _w in pipes:
                    os.close(r)
                os.dup2(pipes[0][1], 1)
                os.dup2(pipes[1][1], 2)
                os.close(pipes[0][1])
                os.close(pipes[1][1])
                os.environ.clear()
                os.environ.update(environ)
                os.environ[STATUS_FD_VAR] = str(pipes[2][1])
                # Fresh streams on fds 1 and 2 (the parent's may be anything: a test
                # runner's capture, a closed terminal), line-buffered like a terminal.
                sys.stdout = open(1, 'w', buffering=1, encoding='utf-8', closefd=False)  # noqa: SIM115
                sys.stderr = open(2, 'w', buffering=1, encoding='utf-8', closefd=False)  # noqa: SIM115
                if self.cwd is not None:
                    os.chdir(self.cwd)
                code = int(target() or 0)
            except KeyboardInterrupt:
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            except BaseException:
                import traceback
                traceback.print_exc()
                code = 1
            finally:
                try:
                    sys.stdout.flush()
                    sys.stderr.flush()
                except BaseException:
                    pass
                os._exit(code)
        for _r, w in pipes:
            os.close(w)
        proc.pid = pid
        fds = [r for r, _w in pipes]
        self._own_fds.update(fds)
        proc._start_readers(list(zip(('stdout', 'stderr', 'status'), fds)))
        return proc

    # -- shutdown -----------------------------------------------------------------------------
    def shutdown(self, sigint_timeout_s: float = SIGINT_TIMEOUT_S,
                 sigterm_timeout_s: float = SIGTERM_TIMEOUT_S,
                 names: Sequence[str] | None = None) -> dict[str, int | None]:
        """Stop process groups: SIGINT, then SIGTERM, then SIGKILL; return the exit codes.

        Each phase signals the groups still alive and waits for them up to its timeout, so
        well-behaved processes stop in parallel. Idempotent.
        """
        chosen = [self.processes[n] for n in (names or self.processes)]
        pending = [p for p in chosen if p.group_alive()]
        for sig, timeout_s in ((signal.SIGINT, sigint_timeout_s),
                               (signal.SIGTERM, sigterm_timeout_s),
                               (signal.SIGKILL, SIGKILL_TIMEOUT_S)):
            if not pending:
                break
            for process in pending:
                process.signal_group(sig)
            deadline = time.monotonic() + timeout_s
            while pending and time.monotonic() < deadline:
                time.sleep(POLL_PERIOD_S)
                pending = [p for p in pending if p.group_alive()]
        for process in chosen:
            process.finish()
        return self.exit_codes

    @property
    def exit_codes(self) -> dict[str, int | None]:
        return {name: p.returncode for name, p in self.processes.items()}

    def exited(self) -> Iterator[ManagedProcess]:
        """The processes that have ended, in start order."""
        return (p for p in self.processes.values() if p.returncode is not None)

    def close(self) -> None:
        """Shut everything down, remove Fast DDS files of dead processes, free the domain."""
        if self._closed:
            return
        self._closed = True
        try:
            self.shutdown()
            remove_dead_fastdds_shm(_fastdds_shm_names() - self._shm_before)
            remove_stale_fastdds_ports(self.domain_id)
        finally:
            for fd in self._own_fds:
                try:
                    os.close(fd)
                except OSError:
                    pass
            if self._owns_domain:
                rosenv.release_domain_id(self.domain_id)

    def report(self) -> str:
        """One paragraph per process: how it ended and its last lines."""
        return '\n'.join(f'{p.describe()}; last lines:\n{p.tail()}'
                         for p in self.processes.values())

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _fastdds_shm_names() -> set[str]:
    try:
        return {name for name in os.listdir(SHM_DIR)
                if name.startswith(('fastrtps_', 'sem.fastrtps_'))}
    except FileNotFoundError:
        return set()


def remove_dead_fastdds_shm(candidates: set[str]) -> list[str]:
    """Delete those of ``candidates`` (names in /dev/shm) left behind by dead Fast DDS processes.

    Each Fast DDS segment ``fastrtps_<id>`` and port ``fastrtps_port<N>`` has a lock file
    ``<name>_el`` that its owner keeps flock-ed while it lives. When that lock is free we take
    it ourselves while deleting the files (and a port's ``sem.<name>_mutex``), so a process
    that starts meanwhile sees the port as busy instead of losing it. Pass only names that
    appeared during your own run: this never looks at anything else.
    """
    removed = []
    for lock_name in sorted(n for n in candidates if n.startswith('fastrtps_')
                            and n.endswith('_el')):
        base = lock_name[:-len('_el')]
        try:
            fd = os.open(SHM_DIR / lock_name, os.O_RDONLY)
        except FileNotFoundError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # the owner is alive
            os.close(fd)
            continue
        try:
            for name in (base, f'sem.{base}_mutex', lock_name):
                if name in candidates:
                    try:
                        (SHM_DIR / name).unlink()
                        removed.append(name)
                    except FileNotFoundError:
                        pass
        finally:
            os.close(fd)
    return removed


def _mapped_shm_names() -> set[str]:
    """Names of the /dev/shm files that some live process (that we may inspect) has mapped."""
    mapped: set[str] = set()
    for maps in Path('/proc').glob('[0-9]*/maps'):
        try:
            text = maps.read_text()
        except OSError:            # gone meanwhile, or not ours to read
            continue
        for line in text.splitlines():
            at = line.find(str(SHM_DIR) + '/')
            if at >= 0:
                mapped.add(line[at + len(str(SHM_DIR)) + 1:].split(' ')[0])
    return mapped


def fastdds_ports(domain_id: int) -> range:
    """The port numbers Fast DDS gives the participants of ``domain_id`` (its shared-memory
    ports carry the numbers of the UDP unicast ports: 7400 + 250 d + 10 + 2 p (+1))."""
    base = 7400 + 250 * domain_id
    return range(base + 10, base + 250)


def remove_stale_fastdds_ports(domain_id: int) -> list[str]:
    """Delete this domain's Fast DDS shared-memory ports that no live process has mapped.

    A port ``fastrtps_port<N>`` (and its ``sem.fastrtps_port<N>_mutex``) outlives its
    processes, and one left by a killed process can hold its mutex forever: a participant
    of a later run that gets the same number then stalls on it (seen here: a graph that never
    moved past t = 0, or steps of 0.2 s and a watchdog trip, after a test that SIGKILLed a
    node). Called with the domain reserved, before the run's first participant and at its end;
    files of other users are left alone.
    """
    names = _fastdds_shm_names()
    ports = [f'fastrtps_port{n}' for n in fastdds_ports(domain_id)]
    files = {port: [n for n in (port, f'sem.{port}_mutex') if n in names] for port in ports}
    files = {port: found for port, found in files.items() if found}
    if not files:
        return []
    mapped = _mapped_shm_names()
    removed = []
    for found in files.values():          # a port and its mutex go together, or not at all
        try:
            if any(n in mapped or (SHM_DIR / n).stat().st_uid != os.getuid() for n in found):
                continue
        except FileNotFoundError:
            continue
        for name in found:
            try:
                (SHM_DIR / name).unlink()
                removed.append(name)
            except FileNotFoundError:
                pass
    return removed
