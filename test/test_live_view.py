"""The live view (``hsv-run --live-view``): the recorded topics over the Foxglove WebSocket
protocol, checked with a plain WebSocket client (``websockets``).

Verifies: the server advertises every recorded topic, fully qualified, with the bag's schema
(``ros2msg`` text, ``cdr``); a subscriber receives the published CDR bytes unchanged, with the
header stamp as the log time, and the server's time (``time`` capability); a failing publish
never raises into the recorder (one warning); a port in use is a one-line error naming
host:port; the server listens on 127.0.0.1 unless told otherwise (read from /proc/net/tcp*, no
packet leaves loopback); the shipped Foxglove layout names existing topics and the right
fields; end to end, a run with ``--live-view --live-view-port 0`` prints its URL, serves its
loop while it runs, the messages received are the bag's, and the run still completes (exit 0);
the run also serves the nodes' logs (``/rosout``, the start-up lines kept for a late subscriber)
and its ``/diagnostics`` status. test_live_view_js.py checks the same with a third-party client.
"""
from __future__ import annotations

import inspect
import json
import re
import socket
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from hsv_bag.rosbag2 import message_definition, open_bag
from hsv_bringup.liveview import SUBPROTOCOL, LiveView
from hsv_bringup.recording import LIVE_VIEW_HOST, LIVE_VIEW_PORT, RecorderConfig
from hsv_bringup.run import build_run_parser
from hsv_controller.backstepping import BACKSTEPPING_FIELDS
from hsv_msgs_py import topics as T

LAYOUT = (Path(__file__).resolve().parent.parent / 'src' / 'hsv_bringup' / 'hsv_bringup'
          / 'foxglove' / 'hsv_layout.json')
TOPICS = [(t.name, t.type_name) for t in T.RECORDED]
OP_MESSAGE_DATA = 0x01
OP_TIME = 0x02
TIMEOUT_S = 10.0
RUN_TIMEOUT_S = 120.0


class ListLogger:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, message: str) -> None:
        self.warnings.append(message)


# -- a minimal Foxglove WebSocket client ---------------------------------------------------------

def client(url: str) -> ClientConnection:
    """A connection offering the SDK's subprotocol (use it as a context manager)."""
    return connect(url, subprotocols=[SUBPROTOCOL], open_timeout=TIMEOUT_S)


def handshake(ws: ClientConnection) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """serverInfo and the advertised channels by topic."""
    assert ws.subprotocol == SUBPROTOCOL
    info: dict[str, Any] | None = None
    channels: dict[str, dict[str, Any]] = {}
    deadline = time.monotonic() + TIMEOUT_S
    while info is None or not channels:
        frame = ws.recv(timeout=max(0.01, deadline - time.monotonic()))
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg['op'] == 'serverInfo':
                info = msg
            elif msg['op'] == 'advertise':
                channels.update({c['topic']: c for c in msg['channels']})
    return info, channels


def subscribe(ws: ClientConnection, channels: dict[str, dict[str, Any]],
              topics: list[str]) -> dict[int, str]:
    """Subscribe to ``topics``; return subscription id -> topic."""
    subs = {i: topic for i, topic in enumerate(topics, start=1)}
    ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
        {'id': i, 'channelId': channels[topic]['id']} for i, topic in subs.items()]}))
    return subs


def parse_binary(frame: bytes) -> tuple[int, int, int, bytes]:
    """(opcode, subscription id or 0, timestamp ns, payload) of a binary server frame."""
    if frame[0] == OP_MESSAGE_DATA:
        sub, stamp = struct.unpack_from('<IQ', frame, 1)
        return frame[0], sub, stamp, frame[13:]
    if frame[0] == OP_TIME:
        return frame[0], 0, struct.unpack_from('<Q', frame, 1)[0], b''
    return frame[0], 0, 0, frame[1:]


def receive(ws: ClientConnection, until: Any, timeout_s: float = TIMEOUT_S
            ) -> tuple[list[tuple[int, int, bytes]], list[int], bool]:
    """Binary frames until ``until(messages)`` holds, the server closes, or the deadline:
    (messages as (subscription, stamp, payload), time stamps, whether the server closed)."""
    messages: list[tuple[int, int, bytes]] = []
    times: list[int] = []
    deadline = time.monotonic() + timeout_s
    while not until(messages) and time.monotonic() < deadline:
        try:
            frame = ws.recv(timeout=max(0.01, deadline - time.monotonic()))
        except TimeoutError:
            break
        except ConnectionClosed:
            return messages, times, True
        if isinstance(frame, bytes):
            op, sub, stamp, payload = parse_binary(frame)
            if op == OP_MESSAGE_DATA:
                messages.append((sub, stamp, payload))
            elif op == OP_TIME:
                times.append(stamp)
    return messages, times, False


def wait_until(predicate: Any, what: str, timeout_s: float = TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.005)


# -- who listens where: /proc/net/tcp and tcp6 (no packet is sent anywhere) ----------------------

def _address(hex_addr: str) -> str:
    raw = bytes.fromhex(hex_addr)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    words = b''.join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def listening_addresses(port: int) -> set[str]:
    """Local addresses of the TCP sockets in state LISTEN on ``port`` (IPv4 and IPv6)."""
    found = set()
    for table in ('/proc/net/tcp', '/proc/net/tcp6'):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            addr, _, hex_port = fields[1].partition(':')
            if fields[3] == '0A' and int(hex_port, 16) == port:
                found.add(_address(addr))
    return found


# -- LiveView on its own (no ROS) ----------------------------------------------------------------

def sample_messages(n: int = 5) -> dict[str, list[tuple[int, bytes]]]:
    """Real contract messages of ``n`` samples (the codecs' templates), per topic."""
    t_ns = np.arange(n, dtype=np.int64) * T.sample_time_ns(100.0)
    rng = np.random.default_rng(7)
    codecs = {T.MEASURED.name: (T.MEASURED_CODEC, 4), T.REFERENCE.name: (T.REFERENCE_CODEC, 3),
              T.FIN_CMD.name: (T.FIN_CMD_CODEC, 1), T.CLOCK.name: (T.CLOCK_CODEC, 0)}
    out = {}
    for name, (codec, k) in codecs.items():
        raw = codec.encode_many(t_ns, rng.normal(size=(n, k)))
        out[name] = [(int(t), bytes(r)) for t, r in zip(t_ns, raw)]
    return out


@pytest.fixture
def live():
    logger = ListLogger()
    view = LiveView(port=0, topics=TOPICS, logger=logger)    # the default host
    try:
        yield view
    finally:
        view.close()


def test_advertises_every_topic_with_the_bag_schema(live):
    assert re.fullmatch(r'ws://127\.0\.0\.1:\d+', live.url) and live.port > 0
    assert live.url.endswith(f':{live.port}')
    with client(live.url) as ws:
        info, channels = handshake(ws)
        assert 'time' in info['capabilities']
        assert set(channels) == {T.fully_qualified(t.name) for t in T.RECORDED}
        assert '/hsv/measured' in channels and '/clock' in channels
        for name, type_name in TOPICS:
            c = channels[T.fully_qualified(name)]
            assert (c['encoding'], c['schemaName'], c['schemaEncoding']) == \
                ('cdr', type_name, 'ros2msg')
            assert c['schema'] == message_definition(type_name)[0]


def test_subscriber_receives_the_cdr_bytes_unchanged(live):
    msgs = sample_messages()
    with client(live.url) as ws:
        _info, channels = handshake(ws)
        subs = subscribe(ws, channels, ['/hsv/measured', '/hsv/reference', '/clock'])
        for topic in subs.values():
            wait_until(lambda topic=topic: live.subscribed(topic), f'the subscription {topic}')
        for i in range(5):                     # a sample: reference first, as on the loop
            for name in (T.REFERENCE.name, T.MEASURED.name, T.FIN_CMD.name, T.CLOCK.name):
                live.publish(name, *msgs[name][i])
        expected = {topic: msgs[T.contract_topic(topic).name] for topic in subs.values()}
        got, times, closed = receive(ws, lambda m: len(m) >= 15)
    assert not closed
    by_topic: dict[str, list[tuple[int, bytes]]] = {t: [] for t in subs.values()}
    for sub, stamp, payload in got:
        by_topic[subs[sub]].append((stamp, payload))
    assert by_topic == expected                 # fin_cmd was not subscribed: not sent
    assert times and max(times) <= msgs[T.CLOCK.name][-1][0]
    assert times == sorted(times)
    assert live.failures == 0 and not live.logger.warnings


def test_publish_never_raises_and_warns_once(live):
    live.publish(T.MEASURED.name, 0, bytearray(b'not bytes'))   # type: ignore[arg-type]
    live.publish('no/such/topic', 0, b'\x00\x01\x00\x00')
    live.publish(T.MEASURED.name, 10, 'text')                    # type: ignore[arg-type]
    assert live.failures == 3
    assert len(live.logger.warnings) == 1
    assert 'live view: serving hsv/measured failed' in live.logger.warnings[0]
    live.close()
    assert live.logger.warnings[-1] == 'live view: 3 messages were not served'
    live.publish(T.MEASURED.name, 20, b'\x00\x01\x00\x00')       # after close: silent no-op
    live.close()
    assert live.failures == 3 and len(live.logger.warnings) == 2


def test_a_late_subscriber_gets_the_kept_messages_first_and_only_once():
    view = LiveView(port=0, topics=[('/rosout', 'rcl_interfaces/msg/Log')], backlog={'/rosout': 3})
    try:
        for i in range(3):                    # before anyone subscribed: kept (the last 3)
            view.publish('/rosout', i, b'\x00\x01\x00\x00' + bytes([i]))
        with client(view.url) as ws, client(view.url) as other:
            _info, channels = handshake(ws)
            handshake(other)
            subs = subscribe(ws, channels, ['/rosout'])
            wait_until(lambda: view.subscribed('/rosout'), 'the subscription')
            # Live, and kept (pushing out 0): it is not sent twice.
            view.publish('/rosout', 3, b'\x00\x01\x00\x00\x03')
            wait_until(lambda: view._to_serve, 'the subscription noted')
            view.poll()
            view.poll()                              # nothing left to send
            got, _times, _closed = receive(ws, lambda m: len(m) >= 3)
            late, _t, _c = receive(other, lambda m: False, 0.3)  # not subscribed: nothing
        assert [(s, t, p[-1]) for s, t, p in got] == [(1, 3, 3), (1, 1, 1), (1, 2, 2)]
        assert set(subs) == {1} and late == []
    finally:
        view.close()


def test_closing_the_view_closes_the_connection(live):
    with client(live.url) as ws:
        handshake(ws)
        live.close()
        _msgs, _times, closed = receive(ws, lambda m: False)
    assert closed
    assert listening_addresses(live.port) == set()


def test_port_in_use_is_a_one_line_error_naming_host_and_port(live):
    with pytest.raises(ValueError) as err:
        LiveView('127.0.0.1', live.port, TOPICS, ListLogger())
    text = str(err.value)
    assert '\n' not in text
    assert text.startswith(f'live view: cannot listen on 127.0.0.1:{live.port}: ')
    assert 'in use' in text


def test_listens_on_loopback_only_by_default(live):
    # The defaults everywhere the product opens it: LiveView, the recorder, hsv-run.
    assert LIVE_VIEW_HOST == '127.0.0.1'
    assert inspect.signature(LiveView).parameters['host'].default == '127.0.0.1'
    assert RecorderConfig().live_view_host == '127.0.0.1'
    assert build_run_parser().parse_args([]).live_view_host == '127.0.0.1'
    assert listening_addresses(live.port) == {'127.0.0.1'}


def _has_ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_STREAM) as s:
            s.bind(('::1', 0))
        return True
    except OSError:
        return False


@pytest.mark.skipif(not _has_ipv6_loopback(), reason='no IPv6 loopback on this machine')
def test_listens_where_the_user_says():
    view = LiveView('::1', 0, TOPICS[:1], ListLogger())
    try:
        assert view.url == f'ws://[::1]:{view.port}'
        assert listening_addresses(view.port) == {'::1'}
    finally:
        view.close()


# -- the shipped layout --------------------------------------------------------------------------

def _panels(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node['first']) + _panels(node['second'])


def test_layout_plots_existing_topics_and_the_right_fields():
    layout = json.loads(LAYOUT.read_text())
    config = layout['configById']
    assert sorted(_panels(layout['layout'])) == sorted(config)
    scripts = {}
    for node in layout['userNodes'].values():
        src = node['sourceCode']
        output = re.search(r'export const output = "([^"]+)"', src).group(1)
        inputs = json.loads(re.search(r'export const inputs = (\[[^\]]*\])', src).group(1))
        assert all(T.contract_topic(t) is not None for t in inputs), inputs
        scripts[output] = src
        # A named-vector field a script looks up by name is a field of one of its inputs.
        named = {f for t in inputs for f in T.contract_topic(t).fields}
        for field in re.findall(r'm\.name\.indexOf\("(\w+)"\)', src):
            assert field in named, (output, field)
    fields = {'/hsv/true_state': T.TRUE_STATE_FIELDS, '/hsv/eso/estimate': T.ESTIMATE_FIELDS,
              '/hsv/measured': T.MEASURED.fields, '/hsv/fin_cmd': T.FIN_CMD.fields,
              '/hsv/controller/internals': BACKSTEPPING_FIELDS}
    plotted = set()
    for panel_id, panel in config.items():
        assert panel_id.startswith('Plot!') and panel['paths']
        for path in panel['paths']:
            value = path['value']
            plotted.add(value)
            m = re.fullmatch(r'(/[\w/]+?)\.position\[(\d+)\]', value)
            if m:                                  # a named vector: the label names the field
                field = fields[m.group(1)][int(m.group(2))]
                assert f'[{field}]' in path['label'], (value, path['label'])
            elif value.startswith('/foxglove_script/'):
                topic, _, member = value.partition('.')
                assert topic in scripts and f'{member}:' in scripts[topic], value
            else:
                assert value == '/hsv/reference.points[0].positions[0]', value
    # What the issue asks for: pitch vs reference, error, fin with limits, f-hat vs f, η̂, γ̂.
    for value in ('/hsv/true_state.position[4]', '/hsv/reference.points[0].positions[0]',
                  '/foxglove_script/hsv_tracking_error.error_rad', '/hsv/fin_cmd.position[0]',
                  '/hsv/measured.position[1]', '/foxglove_script/hsv_fin_limits.upper_rad',
                  '/foxglove_script/hsv_fin_limits.lower_rad', '/hsv/eso/estimate.position[2]',
                  '/foxglove_script/hsv_lumped_disturbance.f_radps2',
                  '/hsv/controller/internals.position[4]',
                  '/hsv/controller/internals.position[5]'):
        assert value in plotted, value
    assert layout['globalVariables']['fin_limit_rad'] == pytest.approx(np.radians(30.0))


# -- end to end: hsv-run --live-view ---------------------------------------------------------------

@pytest.mark.ros
def test_run_serves_its_loop_live_and_still_completes(ros_launch, tmp_path):
    run_dir = tmp_path / 'run'
    run = ros_launch.start_module('run', 'hsv_bringup.run', '--live-view', '--live-view-port',
                                  '0', '--real-time-factor', '2', '--duration', '3', '--out',
                                  str(run_dir), '--domain-id', str(ros_launch.domain_id))
    url = ros_launch.wait_for_output(run, r'live view: (ws://\S+) ', 60.0).group(1)
    port = int(url.rsplit(':', 1)[1])
    assert port not in (0, LIVE_VIEW_PORT) and url == f'ws://127.0.0.1:{port}'
    assert listening_addresses(port) == {'127.0.0.1'}
    with client(url) as ws:
        _info, channels = handshake(ws)
        assert set(channels) == {T.fully_qualified(t.name) for t in T.RECORDED} | \
            {'/rosout', '/diagnostics'}
        assert channels['/rosout']['schemaName'] == 'rcl_interfaces/msg/Log'
        assert channels['/diagnostics']['schemaName'] == T.DIAGNOSTICS.type_name
        for c in channels.values():
            assert c['schema'] == message_definition(c['schemaName'])[0]
        subs = subscribe(ws, channels, ['/hsv/measured', '/hsv/fin_cmd', '/rosout',
                                        '/diagnostics'])
        got, times, closed = receive(ws, lambda m: False, RUN_TIMEOUT_S)   # until it closes
    assert closed, 'the live view did not close at the end of the run'
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while run.returncode is None and time.monotonic() < deadline:
        time.sleep(0.05)
    ros_launch.shutdown()
    assert ros_launch.exit_codes['run'] == 0, run.tail()
    assert got, 'no message was received'
    received: dict[str, list[tuple[int, bytes]]] = {t: [] for t in subs.values()}
    for sub, stamp, payload in got:
        received[subs[sub]].append((stamp, payload))
    bag = list(open_bag(run_dir / 'bag').iter_raw())
    from rclpy.serialization import deserialize_message
    logs = [deserialize_message(raw, T.message_class('rcl_interfaces/msg/Log'))
            for _t, raw in received.pop('/rosout')]
    # The nodes' start-up lines, kept by the recorder and sent on subscribing.
    assert {(log.name, log.msg) for log in logs} >= {(n, 'started') for n in
                                                    ('plant', 'reference', 'eso', 'recorder')}
    statuses = [deserialize_message(raw, T.message_class(T.DIAGNOSTICS.type_name)).status[0]
                for _t, raw in received.pop('/diagnostics')]
    assert statuses and statuses[0].name == 'recorder: loop'
    assert {kv.key for kv in statuses[0].values} >= {'real-time factor', 'watchdog', 'fit box'}
    for topic, msgs in received.items():
        in_bag = [(t, raw) for name, t, raw in bag if name == topic]
        assert msgs, f'nothing received on {topic}'
        # Every message from the first one received on: the bag's, byte for byte, none lost.
        assert msgs == in_bag[in_bag.index(msgs[0]):], topic
    assert T.measured_from_raw(received['/hsv/measured'][-1][1])[0] == 3 * T.NS_PER_S
    # The server's time follows the stamps (announced at most every 20 ms of wall time, and
    # once more at the end), so Foxglove's clock is the simulated one, as with the bag.
    final_ns = max(t for _n, t, _r in bag)
    assert times == sorted(times) and 0 <= final_ns - max(times) <= 0.25 * T.NS_PER_S
