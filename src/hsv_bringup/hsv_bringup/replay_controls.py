"""How a person or a program steers ``hsv-replay`` while it plays: stop (Ctrl-C, SIGTERM),
pause, resume and step (ROS-free but for the services, which take the player's node).

* :class:`Controls`: the state the player reads between messages (signal handler, pause flag,
  pending steps);
* :func:`add_services`: ``~/pause``, ``~/resume``, ``~/toggle_paused`` and ``~/play_next``
  (std_srvs/Trigger), the actions ``ros2 bag play`` offers. Not under rosbag2's names
  (``/rosbag2_player/pause`` ...): those use rosbag2_interfaces types, which this environment
  has no wheel for, and a service of another type under the same name would only confuse a
  client that names rosbag2's type;
* :func:`read_keyboard`: space pauses or resumes, s steps one sample (a terminal's stdin).
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

__all__ = ['Stop', 'Controls', 'add_services', 'read_keyboard', 'SLEEP_SLICE_S']

SLEEP_SLICE_S = 0.05         # longest single sleep, so Ctrl-C and pause are seen promptly


class Stop(Exception):
    """Ctrl-C or SIGTERM."""


class Controls:
    """Stop (signals), pause, resume and step (services, keyboard), read by the player."""

    def __init__(self, paused: bool) -> None:
        self.signal: str | None = None
        self.paused = paused
        self.steps = 0
        self._lock = threading.Lock()

    def __call__(self, signum: int, _frame: Any) -> None:
        self.signal = signal.Signals(signum).name

    def check(self) -> None:
        if self.signal is not None:
            raise Stop(self.signal)

    def set_paused(self, paused: bool | None = None) -> bool:
        with self._lock:
            self.paused = (not self.paused) if paused is None else paused
            return self.paused

    def step(self) -> None:
        with self._lock:
            self.steps += 1

    def wait_turn(self) -> None:
        """Block while paused, unless a step was asked for (which it consumes)."""
        while True:
            self.check()
            with self._lock:
                if not self.paused:
                    return
                if self.steps:
                    self.steps -= 1
                    return
            time.sleep(SLEEP_SLICE_S / 5)


def add_services(node: Any, controls: Controls) -> None:
    """The pause/resume/step services of ``node`` (std_srvs/Trigger, in its private
    namespace), acting on ``controls``."""
    from std_srvs.srv import Trigger

    def service(name: str, action: Callable[[], str]) -> None:
        def handle(_req, resp):
            resp.success, resp.message = True, action()
            return resp
        node.create_service(Trigger, f'~/{name}', handle)

    service('pause', lambda: f'paused: {controls.set_paused(True)}')
    service('resume', lambda: f'paused: {controls.set_paused(False)}')
    service('toggle_paused', lambda: f'paused: {controls.set_paused()}')
    service('play_next', lambda: (controls.step(), 'stepping')[1])


def read_keyboard(controls: Controls) -> None:
    """Space: pause/resume; s: step one sample (stdin in cbreak mode while the replay runs)."""
    import termios
    import tty

    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        while controls.signal is None:
            ch = os.read(fd, 1)
            if ch == b' ':
                state = 'paused' if controls.set_paused() else 'playing'
                print(f'replay: {state}', flush=True)
            elif ch in (b's', b'S'):
                controls.step()
            elif not ch:
                return
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)
