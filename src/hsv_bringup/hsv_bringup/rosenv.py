"""Environment for ROS 2 processes that keeps all traffic on this host (ROS-free).

Every ROS process of this project -- nodes, tests, benchmarks -- gets its environment from
:func:`ros_environment` (Python) or ``scripts/ros_env.sh`` (shell, which runs this module's
:func:`ros_variables` through ``python -m hsv_bringup.rosenv``), so the two are the same; a
sourced colcon workspace gets the same variables from the package's environment hook
(``hook/ros_env.sh``, :func:`colcon_hook_text`):

=================================  ==========================================================
``ROS_DOMAIN_ID``                  the given id (one per parallel run; :func:`allocate_domain_id`)
``ROS_AUTOMATIC_DISCOVERY_RANGE``  ``SYSTEM_DEFAULT``: rmw_fastrtps leaves the participant to
                                   the profile (see below)
``RMW_IMPLEMENTATION``             ``rmw_fastrtps_cpp``
``FASTRTPS_DEFAULT_PROFILES_FILE`` the package's ``config/fastdds_localhost.xml`` (Fast DDS 2.x)
``FASTDDS_DEFAULT_PROFILES_FILE``  the same file (the Fast DDS 3.x name)
``RCUTILS_COLORIZED_OUTPUT``       ``0`` (no escape codes in captured logs)
``PYTHONUNBUFFERED``               ``1`` (output lines arrive as they are printed)
=================================  ==========================================================

The profile binds every socket to 127.0.0.1: shared memory and one UDPv4 transport whose
interface allowlist is 127.0.0.1, discovery on a unicast locator on 127.0.0.1 (no multicast),
initial peers 127.0.0.1. Why not ``LOCALHOST``: with it, rmw_fastrtps (Jazzy) appends a UDPv4
transport of its own, without allowlist, to the profile's, and that transport binds a socket on
0.0.0.0 and one on every interface's address in every process (they only sent copies of the
discovery datagrams to 127.0.0.1, but they accept datagrams from anywhere).

Variables that could send discovery traffic to another host (``ROS_STATIC_PEERS``,
``ROS_DISCOVERY_SERVER``), the deprecated ``ROS_LOCALHOST_ONLY`` and Fast DDS's
``FASTDDS_BUILTIN_TRANSPORTS`` (which would override the profile's transports) are removed.

``HSV_FASTDDS_PROFILE`` (in ``base``, or in ``os.environ`` when no base is given) overrides
the profile path; the profile then decides everything.

``HSV_DDS_INTERFACE=<IPv4 address of this host>`` is the one opt-in for several hosts (a
controller or any ROS tool on another machine joining a run's domain): the profile is generated
from the shipped one with the allowlist 127.0.0.1 and that address and Fast DDS's own discovery
(metatraffic unicast on both, multicast 239.255.0.1 joined on both), the range is ``SUBNET``
and ``ROS_STATIC_PEERS`` is kept (rmw_fastrtps adds each as an initial peer, for networks
without multicast). Anything but such an address is a one-line ``ValueError``.
"""
from __future__ import annotations

import fcntl
import ipaddress
import os
import re
import shlex
import socket
import stat
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import IO

__all__ = ['PROFILE_OVERRIDE_VAR', 'INTERFACE_VAR', 'DOMAIN_ID_RANGE', 'LOCK_DIR',
           'FIXED_VARIABLES', 'PROFILE_VARIABLES', 'REMOVED_VARIABLES', 'fastdds_profile_path',
           'dds_interface', 'interface_profile_path', 'ros_variables', 'ros_environment',
           'allocate_domain_id', 'release_domain_id', 'check_domain_id',
           'domain_from_environment', 'DOMAIN_ID_ALLOWED', 'choose_domain',
           'apply_ros_environment', 'COLCON_HOOK', 'SHARE_PROFILE', 'colcon_hook_text',
           'installed_hook', 'environment_hint']

PROFILE_OVERRIDE_VAR = 'HSV_FASTDDS_PROFILE'
INTERFACE_VAR = 'HSV_DDS_INTERFACE'
INTERFACE_ALLOWED = ("an IPv4 address of one of this host's interfaces (not 0.0.0.0, loopback, "
                     'multicast or broadcast), or unset for loopback only')
PROFILE_PATH = Path(__file__).resolve().parent / 'config' / 'fastdds_localhost.xml'

# Ids handed out by allocate_domain_id. 0 is left to interactive use; with Fast DDS's default
# port mapping, domains 0..101 fit below the Linux ephemeral port range.
DOMAIN_ID_RANGE = range(1, 101)
# Any id a user may give (Fast DDS's default port mapping keeps 0..101 below the ephemeral range).
DOMAIN_IDS = range(0, 102)
DOMAIN_ID_ALLOWED = '0..101'
LOCK_DIR = Path('/tmp/hsv_domain_locks')

# Set in the environment of every ROS process, besides ROS_DOMAIN_ID and the profile paths.
# SYSTEM_DEFAULT: rmw_fastrtps builds the participant from the profile alone (LOCALHOST would
# add its own UDPv4 transport, bound on 0.0.0.0 and every interface; see the module doc).
FIXED_VARIABLES: Mapping[str, str] = {
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
    'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
    'RCUTILS_COLORIZED_OUTPUT': '0',
    'PYTHONUNBUFFERED': '1',
}
# Both point at the Fast DDS XML profile (2.x reads the first, 3.x the second).
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
# Removed from the environment: each could widen discovery beyond this host or bypass the
# profile.
REMOVED_VARIABLES = ('ROS_STATIC_PEERS', 'ROS_DISCOVERY_SERVER', 'ROS_LOCALHOST_ONLY',
                     'FASTDDS_BUILTIN_TRANSPORTS')
# With HSV_DDS_INTERFACE: Fast DDS's own discovery on the allowed interfaces, and the static
# peers the user names (rmw_fastrtps honours ROS_STATIC_PEERS with SUBNET).
INTERFACE_DISCOVERY_RANGE = 'SUBNET'
INTERFACE_KEPT_VARIABLES = ('ROS_STATIC_PEERS',)
# The parts of the shipped profile that the interface profile changes (see the profile).
_ALLOWLIST = re.compile(r'(<interfaceWhiteList>\s*<address>127\.0\.0\.1</address>)')
_LOOPBACK_DISCOVERY = re.compile(r'\s*<!-- loopback-discovery:start -->.*?'
                                 r'<!-- loopback-discovery:end -->', re.DOTALL)

# Lock files held by this process, by domain id. Holding the open file holds the flock.
_held_locks: dict[int, IO[bytes]] = {}


def fastdds_profile_path(env: Mapping[str, str] | None = None) -> Path:
    """Return the Fast DDS XML profile: ``$HSV_FASTDDS_PROFILE`` or the package's own.

    The profile is package data of ``hsv_bringup`` (also installed to its ``share/`` by
    colcon), so it is found next to this module in the source tree, a pip install or a colcon
    workspace anywhere.
    """
    env = os.environ if env is None else env
    override = env.get(PROFILE_OVERRIDE_VAR)
    if override:
        path = Path(override).expanduser().resolve()
        if not path.is_file():
            raise FileNotFoundError(f'{PROFILE_OVERRIDE_VAR}={override}: no such file')
        return path
    if PROFILE_PATH.is_file():
        return PROFILE_PATH
    raise FileNotFoundError(f'{PROFILE_PATH} is missing from the hsv_bringup installation; '
                            f'set {PROFILE_OVERRIDE_VAR}')


def dds_interface(env: Mapping[str, str] | None = None) -> str | None:
    """``$HSV_DDS_INTERFACE`` checked: None when unset (loopback only), else the IPv4 address;
    ValueError (one line) naming anything else."""
    text = (os.environ if env is None else env).get(INTERFACE_VAR)
    if not text:
        return None
    try:
        address = ipaddress.IPv4Address(text)
    except ValueError:
        address = None
    if address is None or address.is_unspecified or address.is_loopback \
            or address.is_multicast or address == ipaddress.IPv4Address('255.255.255.255') \
            or not _is_local_address(str(address)):
        raise ValueError(f'{INTERFACE_VAR} {text!r} is not allowed: allowed {INTERFACE_ALLOWED}')
    return str(address)


def _is_local_address(address: str) -> bool:
    """Whether ``address`` belongs to one of this host's interfaces (a socket can be bound to
    it; nothing is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((address, 0))
        except OSError:
            return False
    return True


def _private_dir() -> Path:
    """This user's directory for generated profiles (mode 0700, checked: /tmp is shared)."""
    path = Path(tempfile.gettempdir()) / f'hsv_fastdds_{os.getuid()}'
    path.mkdir(mode=0o700, exist_ok=True)
    info = path.lstat()
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o077:
        raise OSError(f'{path} is not a private directory of this user')
    return path


def interface_profile_path(address: str) -> Path:
    """Write (atomically, same content for the same address) and return the profile for
    ``HSV_DDS_INTERFACE=address``: the shipped profile with ``address`` added to the UDPv4
    allowlist and without its loopback-only discovery (Fast DDS's defaults then apply: unicast
    locators on the allowed interfaces, multicast discovery on 239.255.0.1)."""
    text, allowed = _ALLOWLIST.subn(rf'\1\n          <address>{address}</address>',
                                    fastdds_profile_path({}).read_text())
    text, pinned = _LOOPBACK_DISCOVERY.subn('', text)
    if (allowed, pinned) != (1, 1):
        raise RuntimeError(f'{PROFILE_PATH}: the allowlist or the loopback discovery block '
                           'is not where interface_profile_path expects it')
    text = text.replace('?>\n', f'?>\n<!-- Generated by hsv_bringup.rosenv for {INTERFACE_VAR}='
                        f'{address}: UDPv4 on 127.0.0.1 and {address}, Fast DDS discovery. -->\n',
                        1)
    path = _private_dir() / f'fastdds_{address}.xml'
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix='.tmp')
    with os.fdopen(fd, 'w') as f:
        f.write(text)
    os.replace(tmp, path)
    return path


def ros_variables(base: Mapping[str, str] | None = None) -> tuple[dict[str, str], tuple[str, ...]]:
    """(variables to set, variables to remove) for a ROS process started from ``base``
    (default ``os.environ``), the domain apart: the one rule of :func:`ros_environment` and
    ``scripts/ros_env.sh``. ValueError (one line) for a bad ``HSV_DDS_INTERFACE``."""
    env = os.environ if base is None else base
    address = dds_interface(env)
    variables = dict(FIXED_VARIABLES)
    removed = REMOVED_VARIABLES
    if address is None:
        profile = fastdds_profile_path(env)
    else:
        if env.get(PROFILE_OVERRIDE_VAR):
            raise ValueError(f'{INTERFACE_VAR} and {PROFILE_OVERRIDE_VAR} are both set: set one '
                             '(an own profile decides the interfaces itself)')
        profile = interface_profile_path(address)
        variables['ROS_AUTOMATIC_DISCOVERY_RANGE'] = INTERFACE_DISCOVERY_RANGE
        removed = tuple(n for n in REMOVED_VARIABLES if n not in INTERFACE_KEPT_VARIABLES)
    variables.update(dict.fromkeys(PROFILE_VARIABLES, str(profile)))
    return variables, removed


def check_domain_id(domain_id: object, what: str = 'ROS_DOMAIN_ID') -> int:
    """``domain_id`` as an int if it is allowed, else ValueError naming it (the one check)."""
    try:
        value = int(str(domain_id).strip())
    except ValueError:
        value = -1
    if value not in DOMAIN_IDS or isinstance(domain_id, bool):
        raise ValueError(f'{what} {domain_id!r} is not allowed: allowed {DOMAIN_ID_ALLOWED}')
    return value


def domain_from_environment(env: Mapping[str, str] | None = None) -> int | None:
    """``$ROS_DOMAIN_ID`` checked, or None when it is not set."""
    text = (os.environ if env is None else env).get('ROS_DOMAIN_ID', '').strip()
    return check_domain_id(text, 'ROS_DOMAIN_ID') if text else None


def choose_domain(given: int | None, what: str = '--domain-id', default: int | None = None
                  ) -> int:
    """The one rule of every tool: ``given`` (an option), else ``$ROS_DOMAIN_ID``, else
    ``default`` (the replay joins ROS's default domain 0), else a free id reserved for this
    process (a run's graph is its own). Raises ValueError (one line) for a bad id, or for a bad
    ``$HSV_DDS_INTERFACE`` (checked here too: every tool calls this before it writes
    anything)."""
    dds_interface()
    if given is not None:
        return check_domain_id(given, what)
    env = domain_from_environment()
    if env is not None:
        return env
    return default if default is not None else allocate_domain_id()


def ros_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Return a copy of ``base`` (default ``os.environ``) set up for a localhost-only ROS run
    (or one on ``$HSV_DDS_INTERFACE`` too, see :func:`ros_variables`)."""
    check_domain_id(domain_id, 'domain_id')
    env = dict(os.environ if base is None else base)
    variables, removed = ros_variables(env)
    for name in removed:
        env.pop(name, None)
    env.update(variables)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    return env


def apply_ros_environment(domain_id: int | None = None) -> None:
    """Give this process the environment of :func:`ros_environment`, before its first DDS
    participant (Fast DDS reads its profile once per process): a process that hosts a node
    itself (the replay, a test's probe). ``domain_id`` None leaves ``ROS_DOMAIN_ID`` as it is
    (``rclpy.init(domain_id=...)`` then chooses the domain)."""
    variables, removed = ros_variables()
    for name in removed:
        os.environ.pop(name, None)
    os.environ.update(variables)
    if domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(check_domain_id(domain_id, 'domain_id'))


_allocations = 0


def allocate_domain_id() -> int:
    """Reserve a domain id no other process (or earlier call) holds, and return it.

    The reservation is an exclusive ``flock`` on ``/tmp/hsv_domain_locks/<id>.lock``, kept by
    an open file until :func:`release_domain_id` or the end of this process (the kernel drops
    it even on SIGKILL, so a crash leaks nothing). Child processes do not inherit the lock;
    they run inside the parent's reservation. ``scripts/ros_env.sh`` takes the same locks.
    """
    LOCK_DIR.mkdir(exist_ok=True)
    # Start at a pid-dependent id so parallel runners rarely probe the same files, and move on
    # with every call: a process running graph after graph (the tests, a campaign's reruns)
    # never takes the id it just gave back. A node killed on that domain may have left its
    # Fast DDS shared-memory ports in a state that stalls the next participant opening them
    # (seen: steps slowed to ~0.2 s, then a watchdog trip, in the run after a SIGKILL).
    global _allocations
    start = (os.getpid() + 37 * _allocations) % len(DOMAIN_ID_RANGE)
    _allocations += 1
    for offset in range(len(DOMAIN_ID_RANGE)):
        domain_id = DOMAIN_ID_RANGE[(start + offset) % len(DOMAIN_ID_RANGE)]
        if domain_id in _held_locks:
            continue
        lock_file = open(LOCK_DIR / f'{domain_id}.lock', 'ab')  # noqa: SIM115 (held open)
        try:
            fcntl.flock(lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock_file.close()
            continue
        _held_locks[domain_id] = lock_file
        return domain_id
    raise RuntimeError(f'all ROS domain ids {DOMAIN_ID_RANGE.start}..{DOMAIN_ID_RANGE.stop - 1} '
                       f'are reserved (locks in {LOCK_DIR})')


def release_domain_id(domain_id: int) -> None:
    """Give back an id from :func:`allocate_domain_id` (no-op if this process does not hold it)."""
    lock_file = _held_locks.pop(domain_id, None)
    if lock_file is not None:
        lock_file.close()  # closing the last descriptor drops the flock


# The colcon environment hook of hsv_bringup (installed to share/hsv_bringup/hook/, registered
# in the package's colcon.pkg): ``source install/setup.bash`` runs it. Generated from the
# variables above by colcon_hook_text(); a unit test checks the shipped file equals it.
COLCON_HOOK = 'hook/ros_env.sh'
SHARE_PROFILE = 'share/hsv_bringup/config/fastdds_localhost.xml'


def colcon_hook_text() -> str:
    """The shell hook that gives a sourced colcon workspace the loopback environment of
    :func:`ros_variables` (no ``$HSV_DDS_INTERFACE``, no ``$HSV_FASTDDS_PROFILE``): the same
    variables, the profile installed in the package's ``share/`` (colcon sets
    ``$COLCON_CURRENT_PREFIX`` to the package's prefix while it sources a hook), the same
    variables removed. ``ROS_DOMAIN_ID`` is left as it is."""
    lines = ['# shellcheck shell=sh',
             '# Generated by `python -m hsv_bringup.rosenv --colcon-hook` from '
             'hsv_bringup/rosenv.py: do not edit.',
             '# colcon environment hook of hsv_bringup (colcon.pkg): the loopback-only DDS '
             'environment of',
             '# every ROS process of this project (docs/colcon.md). ROS_DOMAIN_ID is left as '
             'it is.']
    lines += [f'export {name}={shlex.quote(value)}' for name, value in FIXED_VARIABLES.items()]
    lines += [f'export {name}="$COLCON_CURRENT_PREFIX/{SHARE_PROFILE}"'
              for name in PROFILE_VARIABLES]
    lines.append('unset ' + ' '.join(REMOVED_VARIABLES))
    return '\n'.join(lines) + '\n'


def installed_hook(env: Mapping[str, str] | None = None) -> Path | None:
    """The colcon hook of the sourced workspace that holds hsv_bringup (the first prefix of
    ``$AMENT_PREFIX_PATH`` with it), or None: not run from a sourced install tree."""
    text = (os.environ if env is None else env).get('AMENT_PREFIX_PATH', '')
    for prefix in filter(None, text.split(os.pathsep)):
        hook = Path(prefix) / 'share' / 'hsv_bringup' / COLCON_HOOK
        if hook.is_file():
            return hook
    return None


def environment_hint(env: Mapping[str, str] | None = None) -> str:
    """How a user's own process gets this environment: the installed way (the workspace's
    setup script) when running from a sourced install tree, else the checkout's script."""
    hook = installed_hook(env)
    if hook is not None:
        # <install>/<pkg>/share/<pkg>/hook/ (isolated) or <install>/share/<pkg>/hook/ (merged)
        where = next((p / 'setup.bash' for p in hook.parents[3:5] if (p / 'setup.bash').is_file()),
                     'install/setup.bash')
        return f'{where} sourced (it sets the loopback DDS environment)'
    return 'scripts/ros_env.sh sourced (see README)'


def main(argv: list[str] | None = None) -> int:
    """``python -m hsv_bringup.rosenv``: the environment of :func:`ros_variables` as shell
    ``export``/``unset`` lines (what ``scripts/ros_env.sh`` evaluates); exit 2 on bad input.
    ``--colcon-hook``: the text of the package's colcon hook (:func:`colcon_hook_text`)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv == ['--colcon-hook']:
        print(colcon_hook_text(), end='')
        return 0
    if argv:
        print(f'rosenv: error: {" ".join(argv)!r} is not allowed: allowed no argument or '
              '--colcon-hook', file=sys.stderr)
        return 2
    try:
        variables, removed = ros_variables()
    except (ValueError, OSError) as exc:
        print(f'ros_env.sh: error: {exc}', file=sys.stderr)
        return 2
    for name, value in variables.items():
        print(f'export {name}={shlex.quote(value)}')
    print('unset ' + ' '.join(removed))
    return 0


if __name__ == '__main__':
    sys.exit(main())
