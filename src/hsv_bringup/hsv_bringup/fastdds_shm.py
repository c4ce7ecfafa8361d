"""The Fast DDS files in /dev/shm that dead processes leave behind, and removing them
(ROS-free; Linux).

Fast DDS keeps its shared-memory transport in ``/dev/shm``: a segment ``fastrtps_<id>`` per
participant and a port ``fastrtps_port<N>`` per locator, each with a lock file ``<name>_el``
that its owner holds flock-ed while it lives, and a port with its ``sem.fastrtps_port<N>_mutex``.
A process killed by SIGKILL cannot remove them. The supervisor (:mod:`hsv_bringup.supervisor`)
calls :func:`remove_stale_fastdds_ports` for its domain before a run's first participant and at
its end, and :func:`remove_dead_fastdds_shm` for the files that appeared during its lifetime
(:func:`fastdds_shm_names` before and after).
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path

__all__ = ['SHM_DIR', 'fastdds_shm_names', 'remove_dead_fastdds_shm', 'fastdds_ports',
           'remove_stale_fastdds_ports']

SHM_DIR = Path('/dev/shm')


def fastdds_shm_names() -> set[str]:
    """The names of the Fast DDS files in /dev/shm now (segments, ports, locks, mutexes)."""
    try:
        return {name for name in os.listdir(SHM_DIR)
                if name.startswith(('fastrtps_', 'sem.fastrtps_'))}
    except FileNotFoundError:
        return set()


def remove_dead_fastdds_shm(candidates: set[str]) -> list[str]:
    """Delete those of ``candidates`` (names in /dev/shm) left behind by dead Fast DDS processes.

    Each Fast DDS segment ``fastrtps_<id>`` and port ``fastrtps_port<N>`` has a lock file
    ``<name>_el`` that its owner keeps flock-ed while it lives. When that lock is free we take
    it ourselves while deleting the files (and a port's ``sem.<name>_mutex``), so a process
    that starts meanwhile sees the port as busy instead of losing it. Pass only names that
    appeared during your own run: this never looks at anything else.
    """
    removed = []
    for lock_name in sorted(n for n in candidates if n.startswith('fastrtps_')
                            and n.endswith('_el')):
        base = lock_name[:-len('_el')]
        try:
            fd = os.open(SHM_DIR / lock_name, os.O_RDONLY)
        except FileNotFoundError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # the owner is alive
            os.close(fd)
            continue
        try:
            for name in (base, f'sem.{base}_mutex', lock_name):
                if name in candidates:
                    try:
                        (SHM_DIR / name).unlink()
                        removed.append(name)
                    except FileNotFoundError:
                        pass
        finally:
            os.close(fd)
    return removed


def _mapped_shm_names() -> set[str]:
    """Names of the /dev/shm files that some live process (that we may inspect) has mapped."""
    mapped: set[str] = set()
    for maps in Path('/proc').glob('[0-9]*/maps'):
        try:
            text = maps.read_text()
        except OSError:            # gone meanwhile, or not ours to read
            continue
        for line in text.splitlines():
            at = line.find(str(SHM_DIR) + '/')
            if at >= 0:
                mapped.add(line[at + len(str(SHM_DIR)) + 1:].split(' ')[0])
    return mapped


def fastdds_ports(domain_id: int) -> range:
    """The port numbers Fast DDS gives the participants of ``domain_id`` (its shared-memory
    ports carry the numbers of the UDP unicast ports: 7400 + 250 d + 10 + 2 p (+1))."""
    base = 7400 + 250 * domain_id
    return range(base + 10, base + 250)


def remove_stale_fastdds_ports(domain_id: int) -> list[str]:
    """Delete this domain's Fast DDS shared-memory ports that no live process has mapped.

    A port ``fastrtps_port<N>`` (and its ``sem.fastrtps_port<N>_mutex``) outlives its
    processes, and one left by a killed process can hold its mutex forever: a participant
    of a later run that gets the same number then stalls on it (seen here: a graph that never
    moved past t = 0, or steps of 0.2 s and a watchdog trip, after a test that SIGKILLed a
    node). Called with the domain reserved, before the run's first participant and at its end;
    files of other users are left alone.
    """
    names = fastdds_shm_names()
    ports = [f'fastrtps_port{n}' for n in fastdds_ports(domain_id)]
    files = {port: [n for n in (port, f'sem.{port}_mutex') if n in names] for port in ports}
    files = {port: found for port, found in files.items() if found}
    if not files:
        return []
    mapped = _mapped_shm_names()
    removed = []
    for found in files.values():          # a port and its mutex go together, or not at all
        try:
            if any(n in mapped or (SHM_DIR / n).stat().st_uid != os.getuid() for n in found):
                continue
        except FileNotFoundError:
            continue
        for name in found:
            try:
                (SHM_DIR / name).unlink()
                removed.append(name)
            except FileNotFoundError:
                pass
    return removed
