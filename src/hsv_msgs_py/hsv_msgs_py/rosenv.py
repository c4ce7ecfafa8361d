"""Environment for ROS 2 processes that keeps all traffic on this host (ROS-free).

Every ROS process of this project -- nodes, tests, benchmarks -- gets its environment from
:func:`ros_environment` (Python) or ``scripts/ros_env.sh`` (shell); the two set the same
variables:

=================================  ==========================================================
``ROS_DOMAIN_ID``                  the given id (one per parallel run; :func:`allocate_domain_id`)
``ROS_AUTOMATIC_DISCOVERY_RANGE``  ``LOCALHOST``: no multicast, discovery peer 127.0.0.1
``RMW_IMPLEMENTATION``             ``rmw_fastrtps_cpp``
``FASTRTPS_DEFAULT_PROFILES_FILE`` the package's ``config/fastdds_localhost.xml`` (Fast DDS 2.x)
``FASTDDS_DEFAULT_PROFILES_FILE``  the same file (the Fast DDS 3.x name)
``RCUTILS_COLORIZED_OUTPUT``       ``0`` (no escape codes in captured logs)
``PYTHONUNBUFFERED``               ``1`` (output lines arrive as they are printed)
=================================  ==========================================================

Variables that could send discovery traffic to another host (``ROS_STATIC_PEERS``,
``ROS_DISCOVERY_SERVER``), the deprecated ``ROS_LOCALHOST_ONLY`` and Fast DDS's
``FASTDDS_BUILTIN_TRANSPORTS`` (which would override the profile's transports) are removed.

``HSV_FASTDDS_PROFILE`` (in ``base``, or in ``os.environ`` when no base is given) overrides
the profile path.
"""
from __future__ import annotations

import fcntl
import os
import signal
from collections.abc import Mapping
from pathlib import Path
from typing import IO

__all__ = ['PROFILE_OVERRIDE_VAR', 'DOMAIN_ID_RANGE', 'LOCK_DIR', 'FIXED_VARIABLES',
           'PROFILE_VARIABLES', 'REMOVED_VARIABLES', 'fastdds_profile_path',
           'ros_environment', 'allocate_domain_id', 'release_domain_id', 'check_domain_id',
           'domain_from_environment', 'DOMAIN_ID_ALLOWED', 'choose_domain']

PROFILE_OVERRIDE_VAR = 'HSV_FASTDDS_PROFILE'
PROFILE_PATH = Path(__file__).resolve().parent / 'config' / 'fastdds_localhost.xml'

# Ids handed out by allocate_domain_id. 0 is left to interactive use; with Fast DDS's default
# port mapping, domains 0..101 fit below the Linux ephemeral port range.
DOMAIN_ID_RANGE = range(1, 101)
# Any id a user may give (Fast DDS's default port mapping keeps 0..101 below the ephemeral range).
DOMAIN_IDS = range(0, 102)
DOMAIN_ID_ALLOWED = '0..101'
LOCK_DIR = Path('/tmp/hsv_domain_locks')

# Set in the environment of every ROS process, besides ROS_DOMAIN_ID and the profile paths.
FIXED_VARIABLES: Mapping[str, str] = {
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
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

# Lock files held by this process, by domain id. Holding the open file holds the flock.
_held_locks: dict[int, IO[bytes]] = {}


def fastdds_profile_path(env: Mapping[str, str] | None = None) -> Path:
    """Return the Fast DDS XML profile: ``$HSV_FASTDDS_PROFILE`` or the package's own.

    The profile is package data of ``hsv_msgs_py`` (also installed to its ``share/`` by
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
    raise FileNotFoundError(f'{PROFILE_PATH} is missing from the hsv_msgs_py installation; '
                            f'set {PROFILE_OVERRIDE_VAR}')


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
    process (a run's graph is its own). Raises ValueError (one line) for a bad id."""
    if given is not None:
        return check_domain_id(given, what)
    env = domain_from_environment()
    if env is not None:
        return env
    return default if default is not None else allocate_domain_id()


def ros_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Return a copy of ``base`` (default ``os.environ``) set up for a localhost-only ROS run."""
    check_domain_id(domain_id, 'domain_id')
    env = dict(os.environ if base is None else base)
    profile = str(fastdds_profile_path(env))
    for name in REMOVED_VARIABLES:
        env.pop(name, None)
    env.update(FIXED_VARIABLES)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.update(dict.fromkeys(PROFILE_VARIABLES, profile))
    return env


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


def ignore_stop_signals() -> None:
    """Ignore SIGINT and SIGTERM from here on: the process is already shutting down, and a
    second Ctrl-C must not interrupt closing a bag or printing the error that ended the run."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
