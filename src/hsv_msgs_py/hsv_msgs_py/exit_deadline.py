"""A deadline on a process's last phase that ends it with a chosen exit code even when the
interpreter is stuck in a C call (ROS-free; Linux, glibc).

A node's stop closes its work first (a recorder's bag is closed and readable), then tears ROS
down: executor, node, context. That teardown is the middleware's, and under full CPU load we
have seen it stall for good inside ``Node.destroy_node`` (Fast DDS destroying the node's
participant entities, the interpreter lock held: no Python thread could run). Its stacks were
dumped by :mod:`faulthandler`; the supervisor then had to SIGKILL a process whose work was
complete.

:class:`ExitDeadline` arms a POSIX timer (``timer_create`` with ``SIGEV_THREAD``) whose expiry
runs ``_exit(code)`` in a new C thread: no interpreter lock, no Python. Before that,
:mod:`faulthandler` dumps every Python thread's stack (its own C watchdog thread), so the log
names the place that stalled. :meth:`ExitDeadline.cancel` disarms both once the phase ends.
Where ``timer_create`` is not available the deadline only dumps (the supervisor's SIGKILL stays
the last resort).
"""
from __future__ import annotations

import ctypes
import faulthandler

__all__ = ['ExitDeadline']

_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1


class _Sigevent(ctypes.Structure):
    # struct sigevent (glibc, 64-bit Linux): sigval, signo, notify, then the SIGEV_THREAD
    # function and its attributes; padded to the kernel's 64 bytes.
    _fields_ = [('sigev_value', ctypes.c_void_p), ('sigev_signo', ctypes.c_int),
                ('sigev_notify', ctypes.c_int), ('sigev_notify_function', ctypes.c_void_p),
                ('sigev_notify_attributes', ctypes.c_void_p),
                ('_pad', ctypes.c_byte * (64 - 32))]


class _Timespec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [('it_interval', _Timespec), ('it_value', _Timespec)]


def _libc() -> ctypes.CDLL | None:
    try:
        libc = ctypes.CDLL('libc.so.6', use_errno=True)
        libc.timer_create, libc.timer_settime, libc.timer_delete, libc._exit   # noqa: B018
        return libc
    except (OSError, AttributeError):
        return None


class ExitDeadline:
    """If not cancelled within ``dump_after_s`` seconds, dump every thread's stack to stderr;
    within ``exit_after_s`` (> ``dump_after_s``), end the process with ``_exit(code)``."""

    def __init__(self, dump_after_s: float, exit_after_s: float, code: int) -> None:
        if not 0.0 < dump_after_s < exit_after_s:
            raise ValueError(f'need 0 < dump_after_s < exit_after_s, got {dump_after_s!r}, '
                             f'{exit_after_s!r}')
        if not 0 <= code <= 255:
            raise ValueError(f'exit code {code!r} is not in 0..255')
        faulthandler.dump_traceback_later(dump_after_s)
        self._timer = ctypes.c_void_p()
        self._libc = _libc()
        if self._libc is None:
            return
        ev = _Sigevent()
        ev.sigev_notify = _SIGEV_THREAD
        # _exit(int) gets the sigval: the code, in the argument register.
        ev.sigev_value = ctypes.c_void_p(code)
        ev.sigev_notify_function = ctypes.cast(self._libc._exit, ctypes.c_void_p)
        if self._libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(ev),
                                   ctypes.byref(self._timer)) != 0:
            self._libc = None
            return
        whole = int(exit_after_s)
        spec = _Itimerspec(it_value=_Timespec(whole, int((exit_after_s - whole) * 1e9)))
        if self._libc.timer_settime(self._timer, 0, ctypes.byref(spec), None) != 0:
            self._libc.timer_delete(self._timer)
            self._libc = None

    @property
    def armed(self) -> bool:
        """Whether the exit timer is set (False where ``timer_create`` is unavailable)."""
        return self._libc is not None

    def cancel(self) -> None:
        """Disarm the dump and the exit (idempotent)."""
        faulthandler.cancel_dump_traceback_later()
        if self._libc is not None:
            self._libc.timer_delete(self._timer)
            self._libc = None
