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
refused during the handshake (foxglove_bridge 3.x on Jazzy speaks the same; see
docs/live-view.md for the clients that connect).

Topics named in ``backlog`` (the recorder's ``/rosout``) keep their last messages: a client
that subscribes later gets them first (to it alone, from :meth:`LiveView.poll`), so a log panel
opened mid-run shows the nodes' start-up lines. Publishing costs a dictionary look-up and a
call into the SDK (well under a microsecond; the SDK drops messages nobody subscribed to) and
never raises into the recorder: a failure is logged once, as a warning, and counted.
"""
from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import foxglove
from foxglove.websocket import Capability, ServerListener

from hsv_bag.rosbag2 import message_definition
from hsv_bringup.recording import LIVE_VIEW_HOST, LIVE_VIEW_PORT
from hsv_msgs_py.topics import fully_qualified

__all__ = ['SUBPROTOCOL', 'LiveView']

SUBPROTOCOL = 'foxglove.sdk.v1'
TIME_PERIOD_S = 0.02      # the server's time is announced at most this often (wall clock)
LINGER_S = 0.1            # at close, with a subscriber: time for the last frames to go out


class _Logger(Protocol):
    def warning(self, message: str) -> Any: ...


class _Subscriptions(ServerListener):
    """Who subscribed to a backlog topic, noted on the server's thread for :meth:`poll`."""

    def __init__(self, view: LiveView) -> None:
        self.view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.view._subscribed(client.id, channel.topic)


class LiveView:
    """A Foxglove WebSocket server for ``topics`` [(name, 'pkg/msg/Type'), ...]; ``backlog``
    {name: n}: the last n messages of that topic go to each client that subscribes to it."""

    def __init__(self, host: str = LIVE_VIEW_HOST, port: int = LIVE_VIEW_PORT,
                 topics: Sequence[tuple[str, str]] = (), logger: _Logger | None = None,
                 backlog: Mapping[str, int] | None = None) -> None:
        self.logger = logger
        self.failures = 0
        self._context = foxglove.Context()
        self._lock = threading.Lock()
        self._kept: dict[str, collections.deque[tuple[int, bytes]]] = {
            fully_qualified(name): collections.deque(maxlen=n)
            for name, n in (backlog or {}).items()}
        self._kept_total = {name: 0 for name in self._kept}       # messages ever kept
        self._to_serve: list[tuple[int, str, int]] = []   # (client, topic, kept before it)
        try:
            self._server = foxglove.start_server(
                name='hsv-run live view', host=host, port=port, context=self._context,
                capabilities=[Capability.Time], server_listener=_Subscriptions(self))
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
                if fully_qualified(name) in self._kept:
                    self._log[name] = self._keeper(fully_qualified(name), channel)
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

    def _keeper(self, topic: str, channel: foxglove.Channel) -> Callable[[bytes, int], None]:
        log, kept = channel.base.log, self._kept[topic]

        def keep_and_log(raw: bytes, t_ns: int) -> None:
            with self._lock:
                kept.append((t_ns, raw))
                self._kept_total[topic] += 1
                log(raw, t_ns)
        return keep_and_log

    def _subscribed(self, client_id: int, topic: str) -> None:
        if topic in self._kept:
            with self._lock:
                self._to_serve.append((client_id, topic, self._kept_total[topic]))

    def poll(self) -> None:
        """Send the kept messages to the clients that subscribed since the last call (each
        gets those kept before its subscription; later ones it received live)."""
        if not self._to_serve or self._closed:
            return
        with self._lock:
            todo, self._to_serve = self._to_serve, []
            batches = []
            for client_id, topic, total in todo:
                kept = self._kept[topic]
                first = self._kept_total[topic] - len(kept)     # index of kept[0]
                batches.append((client_id, topic, list(kept)[:max(0, total - first)]))
        channels = {c.topic(): c for c in self._channels}
        for client_id, topic, msgs in batches:
            try:
                for t_ns, raw in msgs:
                    channels[topic].log(raw, log_time=t_ns, sink_id=client_id)
            except Exception as exc:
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
