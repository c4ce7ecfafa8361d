"""The live view checked by a client nobody here wrote: ``@foxglove/ws-protocol``'s
``FoxgloveClient`` under node, over the ``ws`` package's WebSocket offering ``foxglove.sdk.v1``
(test/js/live_view_client.mjs; the packages are pinned in test/js/package-lock.json and
installed by scripts/node_deps.sh, which scripts/test.sh runs).

Verifies: the client connects with the SDK's subprotocol, sees every recorded topic plus
``/rosout`` and ``/diagnostics`` with the bag's schemas, subscribes to every channel, and
receives the bag's messages byte for byte (every message from the first one received on, none
lost), with the header stamps as log times; the nodes' logs arrive on ``/rosout``. Skips, saying
why, where node or the installed packages are absent.
"""
from __future__ import annotations

import base64
import json
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from hsv_bag.rosbag2 import message_definition, open_bag
from hsv_bringup.liveview import SUBPROTOCOL, LiveView
from hsv_msgs_py import topics as T

JS = Path(__file__).resolve().parent / 'js'
CLIENT = JS / 'live_view_client.mjs'
TOPICS = [(t.name, t.type_name) for t in T.RECORDED]
EXTRA = {'/rosout': 'rcl_interfaces/msg/Log', '/diagnostics': T.DIAGNOSTICS.type_name}
TIMEOUT_S = 120.0


def _why_not() -> str | None:
    if shutil.which('node') is None:
        return 'node is not installed (the third-party Foxglove client runs under node)'
    if not (JS / 'node_modules' / '@foxglove' / 'ws-protocol').is_dir() or \
            not (JS / 'node_modules' / 'ws').is_dir():
        return 'the node packages are not installed: run scripts/node_deps.sh'
    return None


pytestmark = pytest.mark.skipif(_why_not() is not None, reason=str(_why_not()))


def start_client(url: str, out: Path) -> subprocess.Popen:
    """The node client on ``url``; returns once it has subscribed to what was advertised."""
    proc = subprocess.Popen(['node', str(CLIENT), url, str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=JS)
    opened = proc.stdout.readline().split()
    subscribed = proc.stdout.readline().split()
    assert opened == ['open', SUBPROTOCOL], (opened, proc.stderr.read() if proc.poll() else '')
    assert subscribed and subscribed[0] == 'subscribed', subscribed
    return proc


def finish_client(proc: subprocess.Popen, out: Path) -> dict:
    """What the client received, once the server closed the connection."""
    try:
        stdout, stderr = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert proc.returncode == 0, (stdout, stderr)
    got = json.loads(out.read_text())
    got['messages'] = {topic: [(int(t), base64.b64decode(b)) for t, b in msgs]
                       for topic, msgs in got['messages'].items()}
    got['times'] = [int(t) for t in got['times']]
    return got


def check_channels(channels: list[dict], expected: dict[str, str]) -> None:
    assert sorted(c['topic'] for c in channels) == sorted(expected)
    for c in channels:
        assert (c['encoding'], c['schemaName'], c['schemaEncoding']) == \
            ('cdr', expected[c['topic']], 'ros2msg'), c['topic']
        assert c['schema'] == message_definition(c['schemaName'])[0], c['topic']


def test_the_client_receives_the_published_bytes_unchanged(tmp_path):
    view = LiveView(port=0, topics=TOPICS)
    try:
        proc = start_client(view.url, tmp_path / 'got.json')
        for name, _type in TOPICS:           # the server knows the subscriptions first
            deadline = time.monotonic() + 10.0
            while not view.subscribed(name):
                assert time.monotonic() < deadline, f'the client never subscribed to {name}'
                time.sleep(0.005)
        t_ns = np.arange(5, dtype=np.int64) * T.sample_time_ns(100.0)
        sent = {T.fully_qualified(T.MEASURED.name): T.MEASURED_CODEC.encode_many(
                    t_ns, np.random.default_rng(3).normal(size=(5, 4))),
                '/clock': T.CLOCK_CODEC.encode_many(t_ns, np.zeros((5, 0)))}
        for i, t in enumerate(t_ns):
            view.publish(T.MEASURED.name, int(t), bytes(sent['/hsv/measured'][i]))
            view.publish(T.CLOCK.name, int(t), bytes(sent['/clock'][i]))
    finally:
        view.close()
    got = finish_client(proc, tmp_path / 'got.json')
    assert got['protocol'] == SUBPROTOCOL and 'time' in got['serverInfo']['capabilities']
    check_channels(got['channels'], {T.fully_qualified(n): t for n, t in TOPICS})
    for topic, raws in sent.items():
        assert got['messages'][topic] == [(int(t), bytes(r)) for t, r in zip(t_ns, raws)]
    assert got['times'] and max(got['times']) == int(t_ns[-1])


@pytest.mark.ros
def test_the_client_sees_a_run_as_its_bag_records_it(ros_launch, tmp_path):
    run_dir = tmp_path / 'run'
    run = ros_launch.start_module('run', 'hsv_bringup.run', '--live-view', '--live-view-port',
                                  '0', '--real-time-factor', '2', '--duration', '3', '--out',
                                  str(run_dir), '--domain-id', str(ros_launch.domain_id))
    url = ros_launch.wait_for_output(run, r'live view: (ws://\S+) ', 60.0).group(1)
    proc = start_client(url, tmp_path / 'got.json')
    got = finish_client(proc, tmp_path / 'got.json')     # the server closes at the end
    deadline = time.monotonic() + TIMEOUT_S
    while run.returncode is None and time.monotonic() < deadline:
        time.sleep(0.05)
    ros_launch.shutdown()
    assert ros_launch.exit_codes['run'] == 0, run.tail()
    check_channels(got['channels'], {**{T.fully_qualified(n): t for n, t in TOPICS}, **EXTRA})
    bag = list(open_bag(run_dir / 'bag').iter_raw())
    for name, _type in TOPICS:
        topic = T.fully_qualified(name)
        msgs = got['messages'][topic]
        in_bag = [(t, raw) for n, t, raw in bag if n == topic]
        assert msgs, f'nothing received on {topic}'
        assert msgs[0] in in_bag, topic
        # Every message from the first one received on: the bag's, byte for byte, none lost.
        assert msgs == in_bag[in_bag.index(msgs[0]):], topic
    assert T.measured_from_raw(got['messages']['/hsv/measured'][-1][1])[0] == 3 * T.NS_PER_S
    from rclpy.serialization import deserialize_message

    from hsv_msgs_py.topics import message_class
    logs = [deserialize_message(raw, message_class(EXTRA['/rosout']))
            for _t, raw in got['messages']['/rosout']]
    assert logs, 'no log message arrived on /rosout'
    assert {log.name for log in logs} & {'recorder', 'plant', 'eso', 'reference', 'controller'}
    assert got['messages']['/diagnostics'], 'no status arrived on /diagnostics'
