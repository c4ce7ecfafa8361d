"""The run's health on ``/diagnostics`` (``diagnostic_msgs/msg/DiagnosticArray``), as
rqt_robot_monitor, the diagnostic aggregator and Foxglove's diagnostics panels read it.

The recorder (the node that watches the loop) publishes one status once a wall second
(:data:`PERIOD_S`), named ``<node>: loop`` (``recorder: loop``, as diagnostic_updater names
a node's task) with hardware id ``hsv-run``:

* level OK while the loop runs inside the winged-cone fit box, WARN once it has left the box,
  ERROR once the run failed (the watchdog fired, a protocol violation, a full disk);
* the values (all text, as the message wants): ``sim time [s]``, ``samples written``, ``final
  sample``, ``real-time factor`` (simulated over wall seconds since the previous status),
  ``real-time factor (run)`` (since the first loop message), ``watchdog`` (``waiting for the
  first loop message``, ``armed: last loop message 0.01 s ago, limit 5 s`` or ``fired``),
  ``fit box`` (``inside`` or what was left and when) and ``outcome``.

:func:`loop_status` is ROS-free (the numbers to the status); :func:`diagnostic_array` builds the
message. Not recorded in the bag: a wall-clock status is not part of the simulated run.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ['PERIOD_S', 'STATUS_NAME', 'HARDWARE_ID', 'OK', 'WARN', 'ERROR', 'LoopStatus',
           'loop_status', 'diagnostic_array']

PERIOD_S = 1.0                 # wall seconds between two statuses
STATUS_NAME = 'loop'
HARDWARE_ID = 'hsv-run'
OK, WARN, ERROR = 0, 1, 2      # diagnostic_msgs/DiagnosticStatus levels


@dataclass(frozen=True)
class LoopStatus:
    level: int
    message: str
    values: tuple[tuple[str, str], ...]


def _rtf(sim_s: float, wall_s: float) -> str:
    return f'{sim_s / wall_s:.3g}' if wall_s > 0 and sim_s >= 0 else 'n/a'


def loop_status(*, t_s: float | None, samples: int, final_samples: int,
                sim_delta_s: float, wall_delta_s: float, sim_run_s: float, wall_run_s: float,
                since_last_s: float | None, watchdog_s: float, box_events: Sequence[str],
                failure: str | None, outcome: str) -> LoopStatus:
    """The status of the loop: ``t_s`` the newest sample written (None before the first),
    ``since_last_s`` wall seconds since the last loop message (None before the first)."""
    if failure is not None:
        watchdog = 'fired' if failure.startswith(('watchdog', 'no loop data')) else \
            'stopped (the run failed)'
    elif since_last_s is None:
        watchdog = 'waiting for the first loop message'
    else:
        watchdog = f'armed: last loop message {since_last_s:.2f} s ago, limit {watchdog_s:g} s'
    box = 'inside' if not box_events else 'left: ' + '; '.join(box_events)
    if failure is not None:
        level, message = ERROR, f'run failed: {failure}'
    elif box_events:
        level, message = WARN, 'outside the winged-cone fit box'
    elif outcome == 'complete':
        level, message = OK, 'run complete'
    elif t_s is None:
        level, message = OK, 'waiting for the loop'
    else:
        level, message = OK, 'running'
    values = (('sim time [s]', 'n/a' if t_s is None else f'{t_s:.6g}'),
              ('samples written', str(samples)),
              ('final sample', str(final_samples)),
              ('real-time factor', _rtf(sim_delta_s, wall_delta_s)),
              ('real-time factor (run)', _rtf(sim_run_s, wall_run_s)),
              ('watchdog', watchdog),
              ('fit box', box),
              ('outcome', outcome))
    return LoopStatus(level, message, values)


def diagnostic_array(status: LoopStatus, stamp: Any, node_name: str) -> Any:
    """A ``diagnostic_msgs/msg/DiagnosticArray`` with the one status, header stamp ``stamp``
    (a builtin_interfaces/Time)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [DiagnosticStatus(
        level=bytes([status.level]), name=f'{node_name.lstrip("/")}: {STATUS_NAME}',
        message=status.message, hardware_id=HARDWARE_ID,
        values=[KeyValue(key=k, value=v) for k, v in status.values])]
    return msg
