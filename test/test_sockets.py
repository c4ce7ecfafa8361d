"""Every socket of the product binds loopback only, read from /proc (nothing is sent anywhere).

Verifies: during a real ``hsv-run --live-view`` (plant, reference, ESO, controller, recorder
and the live view's WebSocket server in the recorder) every UDP socket and every TCP socket of
every node process is bound to 127.0.0.1 or ::1; so is every socket of a plain rclpy node
started under ``scripts/ros_env.sh`` as docs/own-controller.md tells users; the shell and the
Python environment are the same; the shipped Fast DDS profile pins discovery, the allowlist
and the initial peers to 127.0.0.1; the ``HSV_DDS_INTERFACE`` opt-in's environment and
generated profile (checked as files only: no process is started on another interface, the
address used is from the documentation range 192.0.2.0/24), and its bad values: one line naming
the value, exit 2, before anything is written.
"""
from __future__ import annotations

import ipaddress
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from hsv_bringup import rosenv

REPO_ROOT = Path(__file__).resolve().parents[1]
ROS_ENV_SH = REPO_ROOT / 'scripts' / 'ros_env.sh'
RUN_TIMEOUT_S = 120.0
SAMPLE_PERIOD_S = 0.02
NODE_ROLES = ('plant', 'reference', 'eso', 'controller', 'recorder')
OTHER_ADDRESS = '192.0.2.77'      # TEST-NET-1 (RFC 5737): never a real peer
NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
SOCKET_TABLES = ('udp', 'udp6', 'tcp', 'tcp6')
TCP_LISTEN = '0A'


# -- sockets of a process: /proc/<pid>/fd inodes matched against /proc/net/{udp,tcp}[6] ---------

def _address(hex_addr: str) -> str:
    raw = bytes.fromhex(hex_addr)
    if len(raw) == 4:
        return str(ipaddress.IPv4Address(raw[::-1]))
    return str(ipaddress.IPv6Address(b''.join(raw[i:i + 4][::-1] for i in range(0, 16, 4))))


def _socket_table() -> dict[str, tuple[str, str, int, str]]:
    """inode -> (table, local address, local port, state) of every socket of this network
    namespace."""
    table = {}
    for name in SOCKET_TABLES:
        try:
            lines = Path(f'/proc/net/{name}').read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            addr, _, port = fields[1].partition(':')
            table[fields[9]] = (name, _address(addr), int(port, 16), fields[3])
    return table


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    try:
        fds = os.listdir(f'/proc/{pid}/fd')
    except OSError:
        return inodes
    for fd in fds:
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[len('socket:['):-1])
    return inodes


def process_sockets(pids: list[int]) -> dict[int, set[tuple[str, str, int, str]]]:
    """The UDP and TCP sockets each process holds: (table, address, port, state)."""
    table = _socket_table()
    return {pid: {table[i] for i in _socket_inodes(pid) if i in table} for pid in pids}


def _children(pid: int) -> dict[int, str]:
    """pid -> name (``comm``, which the supervisor sets to ``hsv-<role>``) of ``pid``'s
    children."""
    found = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f'/proc/{entry}/stat').read_text()
            comm = Path(f'/proc/{entry}/comm').read_text().strip()
        except OSError:
            continue
        if int(stat[stat.rindex(')') + 2:].split()[1]) == pid:
            found[int(entry)] = comm
    return found


def is_loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address)
    mapped = getattr(ip, 'ipv4_mapped', None)
    return ip.is_loopback or (mapped is not None and mapped.is_loopback)


def not_loopback(sockets: dict[str, set[tuple[str, str, int, str]]]) -> dict[str, list]:
    """The sockets bound elsewhere than 127.0.0.1/::1 (0.0.0.0 and :: included), by owner."""
    return {who: sorted(s for s in socks if not is_loopback(s[1]))
            for who, socks in sockets.items() if any(not is_loopback(s[1]) for s in socks)}


# -- a real run ------------------------------------------------------------------------------------

@pytest.mark.ros
def test_every_socket_of_a_live_view_run_is_on_loopback(ros_launch, tmp_path):
    run = ros_launch.start_module('run', 'hsv_bringup.run', '--live-view', '--live-view-port',
                                  '0', '--real-time-factor', '2', '--duration', '3', '--out',
                                  str(tmp_path / 'run'), '--domain-id',
                                  str(ros_launch.domain_id))
    seen: dict[str, set[tuple[str, str, int, str]]] = {}
    deadline = time.monotonic() + RUN_TIMEOUT_S
    # Sampled over the whole run: a socket opened late (a new peer's locator) is seen too.
    while run.returncode is None and time.monotonic() < deadline:
        names = {run.pid: 'hsv-run', **_children(run.pid)}
        for pid, socks in process_sockets(list(names)).items():
            seen.setdefault(names[pid], set()).update(socks)
        time.sleep(SAMPLE_PERIOD_S)
    ros_launch.shutdown()
    assert ros_launch.exit_codes['run'] == 0, run.tail()
    for role in NODE_ROLES:       # each node was measured, with its DDS sockets
        assert any(s[0].startswith('udp') for s in seen.get(f'hsv-{role}', ())), (role, seen)
    assert any(s[0].startswith('tcp') and s[3] == TCP_LISTEN for s in seen['hsv-recorder']), \
        'the live view server was not seen listening'
    assert not_loopback(seen) == {}


@pytest.mark.ros
def test_a_plain_rclpy_node_under_ros_env_sh_is_on_loopback(ros_launch):
    """docs/own-controller.md: ``source scripts/ros_env.sh`` then the user's own node."""
    env = {k: v for k, v in os.environ.items()
           if k not in (*rosenv.REMOVED_VARIABLES, *rosenv.FIXED_VARIABLES,
                        *rosenv.PROFILE_VARIABLES, rosenv.INTERFACE_VAR)}
    env.update(ROS_DOMAIN_ID=str(ros_launch.domain_id),         # the launcher's children's
               PYTHONPATH=ros_launch.environment()['PYTHONPATH'])  # (test/ for the node)
    topic = 'sockets_probe'
    node = subprocess.Popen(
        ['bash', '-c', f'source {ROS_ENV_SH} && exec "$0" -m _harness_nodes talker {topic} 0.1',
         sys.executable], env=env, cwd=REPO_ROOT, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    try:
        assert node.stdout.readline().strip() == 'talker ready', node.stderr.read()
        from std_msgs.msg import String
        ros_launch.wait_for_message(topic, String, lambda m: m.data.startswith('hello '))
        sockets = process_sockets([node.pid])[node.pid]
    finally:
        node.send_signal(signal.SIGINT)
        _out, err = node.communicate(timeout=RUN_TIMEOUT_S)
    assert node.returncode == 0, err
    assert any(s[0] == 'udp' for s in sockets), sockets
    assert not_loopback({'talker': sockets}) == {}


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)   # a background job inherits it ignored


# -- the environment and the profiles (no process joins a network) -----------------------------

def _shell_environment(extra: dict[str, str]) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != rosenv.INTERFACE_VAR}
    env.update(extra)
    return subprocess.run(['bash', '-c', f'source {ROS_ENV_SH} && env -0'], env=env,
                          capture_output=True, text=True)


def _variables(env_0: str) -> dict[str, str]:
    return dict(item.split('=', 1) for item in env_0.split('\0') if '=' in item)


def _profile(path: str) -> ET.Element:
    return ET.parse(path).getroot()


def _addresses(root: ET.Element, path: str) -> list[str]:
    return [e.text for e in root.iterfind(f'.//{path}')]


def test_shipped_profile_pins_everything_to_loopback():
    env = rosenv.ros_environment(1, {})
    # rmw_fastrtps leaves the participant to the profile only with SYSTEM_DEFAULT (with
    # LOCALHOST it adds a UDPv4 transport of its own, bound on 0.0.0.0 and every interface).
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    root = _profile(env['FASTRTPS_DEFAULT_PROFILES_FILE'])
    participant = root.find(f'.//{NS}participant')
    assert participant.get('is_default_profile') == 'true'
    rtps = participant.find(f'{NS}rtps')
    assert rtps.findtext(f'{NS}useBuiltinTransports') == 'false'
    kinds = {t.findtext(f'{NS}transport_id'): t
             for t in root.iterfind(f'.//{NS}transport_descriptor')}
    used = [kinds[e.text] for e in rtps.iterfind(f'{NS}userTransports/{NS}transport_id')]
    assert sorted(t.findtext(f'{NS}type') for t in used) == ['SHM', 'UDPv4']
    udp = next(t for t in used if t.findtext(f'{NS}type') == 'UDPv4')
    assert _addresses(udp, f'{NS}interfaceWhiteList/{NS}address') == ['127.0.0.1']
    builtin = rtps.find(f'{NS}builtin')
    for where in ('metatrafficUnicastLocatorList', 'initialPeersList'):
        assert _addresses(builtin, f'{NS}{where}/{NS}locator/{NS}udpv4/{NS}address') == \
            ['127.0.0.1'], where
    assert builtin.find(f'{NS}metatrafficMulticastLocatorList') is None
    assert rtps.find(f'{NS}defaultMulticastLocatorList') is None


def test_shell_and_python_environments_are_the_same():
    proc = _shell_environment({'ROS_STATIC_PEERS': '10.0.0.1', 'ROS_LOCALHOST_ONLY': '1'})
    assert proc.returncode == 0, proc.stderr
    shell = _variables(proc.stdout)
    python = rosenv.ros_environment(1, {})
    for name in (*rosenv.FIXED_VARIABLES, *rosenv.PROFILE_VARIABLES):
        assert shell[name] == python[name], name
    assert not set(rosenv.REMOVED_VARIABLES) & set(shell)


def _canonical(root: ET.Element) -> bytes:
    """The element tree without layout whitespace (comments are dropped by the parser)."""
    for e in root.iter():
        e.text = e.text.strip() if e.text and e.text.strip() else None
        e.tail = None
    return ET.tostring(root)


def _a_local_address() -> str:
    """A non-loopback IPv4 address of this host (from the kernel's table; nothing is sent)."""
    lines = Path('/proc/net/fib_trie').read_text().splitlines()
    local = {lines[i - 1].split()[-1] for i, line in enumerate(lines)
             if line.strip() == '/32 host LOCAL'}
    local = sorted(a for a in local if not ipaddress.IPv4Address(a).is_loopback)
    if not local:
        pytest.skip('this host has no non-loopback IPv4 address')
    return local[0]


def test_interface_opt_in_environment_and_profile(monkeypatch):
    monkeypatch.setattr(rosenv, '_is_local_address', lambda a: a == OTHER_ADDRESS)
    env = rosenv.ros_environment(1, {rosenv.INTERFACE_VAR: OTHER_ADDRESS,
                                     'ROS_STATIC_PEERS': 'other-host'})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert env['ROS_STATIC_PEERS'] == 'other-host'       # kept: unicast discovery of hosts
    assert env['FASTDDS_DEFAULT_PROFILES_FILE'] == env['FASTRTPS_DEFAULT_PROFILES_FILE']
    profile = Path(env['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert profile != rosenv.fastdds_profile_path({}) and profile.stat().st_mode & 0o077 == 0
    # The shipped profile with the address allowed and Fast DDS's own discovery (unicast on
    # the allowed interfaces, multicast 239.255.0.1 on them), nothing else changed.
    expected = _profile(str(rosenv.fastdds_profile_path({})))
    ET.SubElement(expected.find(f'.//{NS}interfaceWhiteList'), f'{NS}address').text = \
        OTHER_ADDRESS
    builtin = expected.find(f'.//{NS}participant/{NS}rtps/{NS}builtin')
    for where in ('metatrafficUnicastLocatorList', 'initialPeersList'):
        builtin.remove(builtin.find(f'{NS}{where}'))
    assert _canonical(_profile(str(profile))) == _canonical(expected)


def test_interface_opt_in_from_the_shell_is_the_same():
    address = _a_local_address()     # only files are written: no process is started
    base = {rosenv.INTERFACE_VAR: address, 'ROS_STATIC_PEERS': 'other-host'}
    proc = _shell_environment(base)
    assert proc.returncode == 0, proc.stderr
    shell = _variables(proc.stdout)
    env = rosenv.ros_environment(1, base)
    for name in (*rosenv.FIXED_VARIABLES, *rosenv.PROFILE_VARIABLES, 'ROS_STATIC_PEERS'):
        assert shell[name] == env[name], name
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'


@pytest.mark.parametrize('value', ['eth0', '192.0.2', '300.1.2.3', '0.0.0.0', '127.0.0.1',
                                   '239.255.0.1', '255.255.255.255', '::1', f'{OTHER_ADDRESS} ',
                                   '198.51.100.7'])
def test_bad_interface_is_one_line_naming_it(value):
    with pytest.raises(ValueError) as info:
        rosenv.ros_environment(1, {rosenv.INTERFACE_VAR: value})
    text = str(info.value)
    assert '\n' not in text and repr(value) in text and 'allowed' in text
    proc = _shell_environment({rosenv.INTERFACE_VAR: value})
    assert proc.returncode == 2
    assert proc.stderr.strip() == f'ros_env.sh: error: {text}'


def test_bad_interface_stops_hsv_run_before_anything_is_written(tmp_path):
    run = subprocess.run([sys.executable, '-m', 'hsv_bringup.run', '--out',
                          str(tmp_path / 'run')], env={**os.environ, rosenv.INTERFACE_VAR: 'eth0'},
                         capture_output=True, text=True)
    assert run.returncode == 2
    assert run.stderr.strip() == (f"hsv-run: error: {rosenv.INTERFACE_VAR} 'eth0' is not "
                                  f'allowed: allowed {rosenv.INTERFACE_ALLOWED}')
    assert not (tmp_path / 'run').exists()


def test_interface_and_own_profile_together_are_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(rosenv, '_is_local_address', lambda a: a == OTHER_ADDRESS)
    own = tmp_path / 'own.xml'
    own.write_text('<dds/>')
    with pytest.raises(ValueError, match=rosenv.PROFILE_OVERRIDE_VAR):
        rosenv.ros_environment(1, {rosenv.INTERFACE_VAR: OTHER_ADDRESS,
                                   rosenv.PROFILE_OVERRIDE_VAR: str(own)})
