"""Stop signals (SIGINT, SIGTERM) as a flag that a program turns into its clean stop at safe
points of its own (ROS-free).

Python's default SIGINT handler raises ``KeyboardInterrupt`` in whatever bytecode runs at that
instant: half-way through an import, inside a numba dispatcher (which then fails with
"CPUDispatcher(...) returned a result with an exception set"), between creating a run
directory and writing its files, inside a node's callback while the middleware still holds its
message. After :func:`defer` a stop signal only records its name; the program asks
:func:`received` (a loop) or calls :func:`check` (between start-up phases, raising
:class:`Interrupted` there) and stops in its own order.

:func:`defer` also unblocks the two signals: ``scripts/run.sh`` starts the orchestrator with
them blocked (``env --block-signal``), so a Ctrl-C during the interpreter's own start-up stays
pending instead of killing it silently or printing a traceback, and is recorded here. A node
started as a program calls :func:`defer` first (``if __name__ == '__main__':``, before its
imports), so a Ctrl-C while it is still importing ends it quietly (exit code 0, no
``KeyboardInterrupt`` traceback) once :func:`hsv_msgs_py.rosnode.run_node` starts, before ROS
does. :func:`ignore` is for a process that is already stopping.
"""
from __future__ import annotations

import signal
from typing import Any

__all__ = ['STOP_SIGNALS', 'Interrupted', 'defer', 'received', 'check', 'restore', 'ignore']

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_received: list[str] = []


class Interrupted(Exception):
    """A stop signal arrived; ``signame`` is its name (``'SIGINT'``)."""

    def __init__(self, signame: str) -> None:
        super().__init__(signame)
        self.signame = signame


def _record(signum: int, _frame: Any) -> None:
    _received.append(signal.Signals(signum).name)


def defer() -> dict[int, Any]:
    """From now on SIGINT and SIGTERM only set the flag (also one that arrived blocked before
    this call). Idempotent; returns the handlers it replaced, for :func:`restore`."""
    old = {s: signal.signal(s, _record) for s in STOP_SIGNALS}
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    return old


def received() -> str | None:
    """The name of the first stop signal since :func:`defer`, or None."""
    return _received[0] if _received else None


def check() -> None:
    """Raise :class:`Interrupted` if a stop signal arrived."""
    if _received:
        raise Interrupted(_received[0])


def restore(old: dict[int, Any]) -> None:
    """Put back the handlers :func:`defer` returned (those that were not already ours) and
    forget the signals received meanwhile: they were this phase's."""
    for sig, handler in old.items():
        if handler is not _record and handler is not None:
            signal.signal(sig, handler)
    _received.clear()


def ignore() -> None:
    """Ignore SIGINT and SIGTERM from here on: the process is already shutting down, and a
    second Ctrl-C must not interrupt closing a bag or printing the error that ended the run."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
