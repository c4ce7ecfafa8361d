"""Live view of a run: the recorded topics served over the Foxglove WebSocket protocol.

``hsv-run --live-view`` makes the recorder (the one process that already receives every loop
message, serialized) hand each message to :class:`LiveView` as well, so the loop pays no extra
delivery: no additional DDS reader, no re-serialization. Each message goes out unchanged, as
the CDR bytes rclpy handed over, on a channel with the schema the run's bag carries
(``ros2msg`` text of :func:`hsv_bag.rosbag2.message_definition`, encoding ``cdr``), under its
fully qualified topic name and with its header stamp (simulated time) as the log time; the
server also announces that stamp as its time (the protocol's ``time`` capability). Foxglove then
shows a live run and a recorded bag on the same clock, and one layout
(``hsv_bringup/foxglove/hsv_layout.json``) opens both.

The server is the foxglove-sdk's (``import foxglove``) on a context of its own, so nothing is
logged to the SDK's global context. It listens on 127.0.0.1 unless the user names another
address. Note that this SDK speaks the subprotocol ``foxglove.sdk.v1`` (the same messages as
``foxglove.websocket.v1``, only the name differs): clients that offer only the old name are
refused during the handshake. Publishing costs a dictionary look-up and a call into the SDK
(well under a microsecond; the SDK drops messages nobody subscribed to) and never raises into
the recorder: a failure is logged once, as a warning, and counted.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import foxglove
from foxglove.websocket import Capability

from hsv_bag.rosbag2 import message_definition
from hsv_bringup.recording import LIVE_VIEW_HOST, LIVE_VIEW_PORT
from hsv_msgs_py.topics import fully_qualified

__all__ = ['SUBPROTOCOL', 'LiveView']

SUBPROTOCOL = 'foxglove.sdk.v1'
TIME_PERIOD_S = 0.02      # the server's time is announced at most this often (wall clock)
LINGER_S = 0.1            # at close, with a subscriber: time for the last frames to go out


class _Logger(Protocol):
    def warning(self, message: str) -> Any: ...


class LiveView:
    """A Foxglove WebSocket server for ``topics`` [(name, 'pkg/msg/Type'), ...]."""

    def __init__(self, host: str = LIVE_VIEW_HOST, port: int = LIVE_VIEW_PORT,
                 topics: Sequence[tuple[str, str]] = (), logger: _Logger | None = None) -> None:
        self.logger = logger
        self.failures = 0
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name='hsv-run live view', host=host, port=port, context=self._context,
                capabilities=[Capability.Time])
        except (RuntimeError, OverflowError) as exc:
            text = str(exc).removeprefix('FoxgloveError: ').removeprefix('Failed to bind port: ')
            if 'os error 98' in text:
                text = 'the port is in use (choose another port, or 0 for any free port)'
            raise ValueError(f'live view: cannot listen on {host}:{port}: {text}') from None
        self.host = host
        self.port: int = self._server.port
        self._channels: list[foxglove.Channel] = []
        self._log: dict[str, Callable[[bytes, int], None]] = {}
        try:
            for name, type_name in topics:
                text, _hash = message_definition(type_name)
                channel = foxglove.Channel(
                    fully_qualified(name), message_encoding='cdr', context=self._context,
                    schema=foxglove.Schema(name=type_name, encoding='ros2msg',
                                           data=text.encode()))
                self._channels.append(channel)
                # The channel's own log(), without the Python wrapper's type dispatch (0.3 µs).
                self._log[name] = channel.base.log
        except BaseException:
            self._server.stop()
            raise
        self._now_ns = -1
        self._next_time_wall = 0.0
        self._closed = False

    @property
    def url(self) -> str:
        """'ws://HOST:PORT' with the port actually bound (port 0 asks for any free one)."""
        host = f'[{self.host}]' if ':' in self.host else self.host
        return f'ws://{host}:{self.port}'

    def publish(self, topic: str, t_ns: int, raw: bytes) -> None:
        """Serve one message (``topic`` as given to the constructor, stamp ``t_ns``)."""
        try:
            self._log[topic](raw, t_ns)
            if t_ns > self._now_ns:
                self._now_ns = t_ns
                now = time.monotonic()
                if now >= self._next_time_wall:
                    self._next_time_wall = now + TIME_PERIOD_S
                    self._server.broadcast_time(t_ns)
        except Exception as exc:
            if not self._closed:
                self._failed(topic, exc)

    def subscribed(self, topic: str) -> bool:
        """Whether a client subscribes to ``topic`` (as given to the constructor)."""
        name = fully_qualified(topic)
        return any(c.topic() == name and c.has_sinks() for c in self._channels)

    def close(self) -> None:
        """Stop the server (clients see the connection close); idempotent."""
        if self._closed:
            return
        self._closed = True
        self._log = {}
        try:
            if self._now_ns >= 0:
                self._server.broadcast_time(self._now_ns)
            if any(c.has_sinks() for c in self._channels):
                time.sleep(LINGER_S)      # stop() drops what is still queued for a client
            self._server.stop()
            for channel in self._channels:
                channel.close()
        except Exception as exc:
            self._failed('', exc)
        self._channels = []
        if self.failures > 1 and self.logger is not None:
            self.logger.warning(f'live view: {self.failures} messages were not served')

    def _failed(self, topic: str, exc: Exception) -> None:
        self.failures += 1
        if self.failures == 1 and self.logger is not None:
            what = f'serving {topic}' if topic else 'closing'
            self.logger.warning(f'live view: {what} failed ({type(exc).__name__}: {exc}); the '
                                'run and its bag are not affected, further failures are only '
                                'counted')
