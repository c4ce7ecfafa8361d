"""The one process supervisor: node processes on a domain of their own, their output and
status captured, shutdown SIGINT → SIGTERM → SIGKILL (ROS-free).

Used by ``hsv-run`` (the node graph), the campaign's node-graph reruns and the tests' launcher
(:mod:`hsv_testing.launch`), in launch_testing's habits: processes start in their own session
(so a signal reaches a node and its children, and a Ctrl-C in the terminal reaches only the
orchestrator), every wait is bounded, exit codes are read after shutdown, and a process killed
by a signal is described by the signal's name.

Two ways to start a process:

* :meth:`Supervisor.start`: ``argv`` through ``subprocess.Popen`` (any program);
* :meth:`Supervisor.start_forked`: a Python callable in a forked child of this process, which
  has imported everything already (rclpy, numpy, the compiled kernels): a node starts in
  tens of milliseconds instead of a second of imports. The child gets its own session, its
  environment, its output pipes and its status pipe, and SIGTERM if this process dies.

Each start returns a :class:`~hsv_bringup.process.ManagedProcess` (its output, status and
waits). Children get the loopback-only ROS environment of :mod:`hsv_bringup.rosenv` on the
supervisor's domain; the Fast DDS files that killed children leave in /dev/shm are removed
(:mod:`hsv_bringup.fastdds_shm`).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from hsv_bringup import fastdds_shm, rosenv
from hsv_bringup.process import POLL_PERIOD_S, ManagedProcess
from hsv_msgs_py.status import STATUS_FD_VAR

__all__ = ['Supervisor', 'SIGINT_TIMEOUT_S', 'SIGTERM_TIMEOUT_S', 'SIGKILL_TIMEOUT_S']

SIGINT_TIMEOUT_S = 5.0     # launch's shutdown phases: after SIGINT, after SIGTERM, then SIGKILL
SIGTERM_TIMEOUT_S = 3.0
SIGKILL_TIMEOUT_S = 2.0
_PR_SET_PDEATHSIG, _PR_SET_NAME = 1, 15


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


class Supervisor:
    """The processes of one run (or one test) on one ROS domain.

    ``domain_id`` None reserves a free one (:func:`hsv_bringup.rosenv.allocate_domain_id`) and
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
        fastdds_shm.remove_stale_fastdds_ports(self.domain_id)   # before a participant opens one
        self._shm_before = fastdds_shm.fastdds_shm_names()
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

    def enter_ros_environment(self) -> None:
        """Give this process the children's ROS environment (the domain apart: pass
        :attr:`domain_id` to ``rclpy.init``), before its first DDS participant: a node in this
        process (a test's probe) then talks to the children."""
        rosenv.apply_ros_environment()

    def _new(self, name: str) -> ManagedProcess:
        if name in self.processes:
            raise ValueError(f'a process named {name!r} was already started')
        log = self.log_dir / f'{name}.log' if self.log_dir is not None else None
        proc = ManagedProcess(name, log)
        self.processes[name] = proc
        return proc

    def start(self, name: str, argv: Sequence[str], env: Mapping[str, str] | None = None,
              cwd: Path | None = None) -> ManagedProcess:
        """Start ``argv`` as process ``name`` (``env`` adds or overrides variables)."""
        proc = self._new(name)
        status_r, status_w = os.pipe()
        environ = self.environment(env)
        environ[STATUS_FD_VAR] = str(status_w)
        popen = subprocess.Popen(
            list(argv), env=environ, cwd=cwd or self.cwd, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
            pass_fds=(status_w,), preexec_fn=_exec_child)
        os.close(status_w)
        out_fd = os.dup(popen.stdout.fileno())
        err_fd = os.dup(popen.stderr.fileno())
        popen.stdout.close()
        popen.stderr.close()
        proc.attach(popen.pid, [('stdout', out_fd), ('stderr', err_fd), ('status', status_r)],
                    popen)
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
        fds = [r for r, _w in pipes]
        self._own_fds.update(fds)
        proc.attach(pid, list(zip(('stdout', 'stderr', 'status'), fds)))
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
            fastdds_shm.remove_dead_fastdds_shm(fastdds_shm.fastdds_shm_names()
                                                - self._shm_before)
            fastdds_shm.remove_stale_fastdds_ports(self.domain_id)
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

