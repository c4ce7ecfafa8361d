"""rosbag2 bag directories: ``metadata.yaml`` (version 9) beside one MCAP file, as Jazzy writes.

A bag is a directory holding ``metadata.yaml`` and ``bag.mcap`` (:mod:`hsv_bag.mcap_writer`,
:mod:`hsv_bag.mcap_reader`): topics fully qualified, their ``offered_qos_profiles`` in rosbag2's
YAML form (so a player can offer the same QoS), ``type_description_hash`` (RIHS01),
``ros_distro: jazzy`` and the run's ``custom_data``. The message definitions and hashes come
from rosbags' Jazzy typestore.

The MCAP file holds the bag's metadata as Jazzy's MCAP storage plugin writes it
(``MCAPStorage::update_metadata``, rosbag2_storage_mcap 0.26): a Metadata record named
``rosbag2`` with one key, ``serialized_metadata``, the YAML of the bag's ``BagMetadata`` (what
``metadata.yaml`` holds under ``rosbag2_bagfile_information``), written when the file is opened
(no messages yet) and again when it is closed (final counts and times; a reader takes the
last). Beside it, our own ``hsv`` record holds the run's custom data from the start.

Crash safety (docs/bags.md): :class:`BagWriter` builds the directory under a temporary name with
its ``metadata.yaml`` and an MCAP file holding everything but messages, and renames it into
place, so ``bag/`` never exists half made; the custom data is also in the MCAP file (a
Metadata record), so the file alone can be recovered. A disk reserve (``.reserve``, grown as
the bag grows) keeps the space to close the bag: when a write fails for lack of space the
writer truncates the file to its last complete chunk, frees the reserve and closes. A bag whose
writer was killed has no summary; every tool then says so and names
:func:`hsv_bag.recover.recover` (``hsv-bag-recover``), which rebuilds a closed bag from every
intact chunk.
"""
from __future__ import annotations

import dataclasses
import functools
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hsv_bag.mcap_format import Channel, McapError, Schema
from hsv_bag.mcap_reader import McapReader
from hsv_bag.mcap_writer import McapWriter

MCAP_NAME = 'bag.mcap'
METADATA_NAME = 'metadata.yaml'
RESERVE_NAME = '.reserve'
ROS_DISTRO = 'jazzy'
CUSTOM_METADATA = 'hsv'          # name of the MCAP Metadata record holding custom_data
ROSBAG2_METADATA = 'rosbag2'     # rosbag2's own MCAP Metadata record ...
SERIALIZED_METADATA = 'serialized_metadata'   # ... and its key: the BagMetadata YAML
RESERVE_STEP = 64 * 1024         # the disk reserve grows in steps of this many bytes
RECOVER_HINT = 'rebuild it with: scripts/recover.sh {bag}'


class BagError(ValueError):
    """A bag is missing, unreadable, not closed, truncated, corrupt or not a run bag (one line)."""


@dataclasses.dataclass(frozen=True)
class BagTopic:
    """A topic as the bag stores it."""

    name: str                     # fully qualified, e.g. /hsv/measured
    type_name: str                # e.g. sensor_msgs/msg/JointState
    qos: Sequence[Mapping[str, Any]]   # rosbag2 offered_qos_profiles entries


@functools.lru_cache(maxsize=1)
def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@functools.lru_cache(maxsize=32)
def message_definition(type_name: str) -> tuple[str, str]:
    """(ros2msg definition text, RIHS01 type hash) of a ROS 2 Jazzy message type."""
    ts = _typestore()
    text, _md5 = ts.generate_msgdef(type_name, ros_version=2)
    return text, ts.hash_rihs01(type_name)


def _qos_text(qos: Sequence[Mapping[str, Any]]) -> str:
    return yaml.safe_dump([dict(q) for q in qos], sort_keys=False).strip()


def mcap_layout(topics: Sequence[BagTopic]) -> tuple[list[Schema], list[Channel]]:
    """Schemas (one per type) and channels (ids from 1, in topic order) as rosbag2 writes them."""
    schemas: dict[str, Schema] = {}
    channels = []
    for i, t in enumerate(topics, start=1):
        text, digest = message_definition(t.type_name)
        if t.type_name not in schemas:
            schemas[t.type_name] = Schema(len(schemas) + 1, t.type_name, 'ros2msg', text.encode())
        channels.append(Channel(i, schemas[t.type_name].id, t.name, 'cdr',
                                {'offered_qos_profiles': _qos_text(t.qos),
                                 'topic_type_hash': digest}))
    return list(schemas.values()), channels


def metadata_info(topics: Sequence[BagTopic], counts: Sequence[int], start_ns: int,
                  end_ns: int, custom_data: Mapping[str, str]) -> dict[str, Any]:
    """The bag's ``BagMetadata`` (rosbag2 version 9), as ``rosbag2_bagfile_information``."""
    total = int(sum(counts))
    duration = max(0, end_ns - start_ns) if total else 0
    start = start_ns if total else 0
    info = {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(duration)},
        'starting_time': {'nanoseconds_since_epoch': int(start)},
        'message_count': total,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.type_name, 'serialization_format': 'cdr',
                                'offered_qos_profiles': [dict(q) for q in t.qos],
                                'type_description_hash': message_definition(t.type_name)[1]},
             'message_count': int(n)} for t, n in zip(topics, counts)],
        'compression_format': '',             # MCAP compresses its chunks itself
        'compression_mode': '',
        'relative_file_paths': [MCAP_NAME],
        'files': [{'path': MCAP_NAME, 'starting_time': {'nanoseconds_since_epoch': int(start)},
                   'duration': {'nanoseconds': int(duration)}, 'message_count': total}],
        'custom_data': dict(custom_data) or None,
        'ros_distro': ROS_DISTRO,
    }
    return info


def metadata_yaml(topics: Sequence[BagTopic], counts: Sequence[int], start_ns: int,
                  end_ns: int, custom_data: Mapping[str, str], compression: str) -> str:
    """The text of ``metadata.yaml`` (rosbag2 version 9)."""
    info = metadata_info(topics, counts, start_ns, end_ns, custom_data)
    return ('# rosbag2 bag (MCAP storage, chunk compression '
            f'{compression or "none"}); written by hsv_bag\n'
            + yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False,
                             allow_unicode=True, width=100))


def rosbag2_record(info: Mapping[str, Any]) -> tuple[str, dict[str, str]]:
    """The ``rosbag2`` MCAP Metadata record of a ``BagMetadata`` (see the module docstring)."""
    return ROSBAG2_METADATA, {SERIALIZED_METADATA: yaml.safe_dump(
        dict(info), sort_keys=False, allow_unicode=True, width=100)}


def write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + '.tmp')
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class BagWriter:
    """Write a bag directory (see the module docstring): chunks in, a closed bag out."""

    def __init__(self, path: Path | str, topics: Sequence[BagTopic],
                 custom_data: Mapping[str, str], compression: str = 'zstd') -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'bag path {self.path} exists already: choose a new output path')
        self.topics = list(topics)
        self.custom_data = dict(custom_data)
        self.compression = compression
        schemas, self.channels = mcap_layout(self.topics)
        self.channel_ids = {t.name: c.id for t, c in zip(self.topics, self.channels)}
        parent = self.path.parent
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f'.{self.path.name}.', dir=parent))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        try:
            first = self._metadata([0] * len(self.topics), 0, 0)
            # Closing rewrites it with counts and times: at most ~100 bytes more per topic;
            # the final rosbag2 record holds the same text again.
            self._metadata_size = 2 * (len(first.encode()) + 100 * len(self.topics))
            write_atomic(tmp / METADATA_NAME, first)
            self._mcap = McapWriter(tmp / MCAP_NAME, schemas, self.channels,
                                    [rosbag2_record(self._info([0] * len(self.topics), 0, 0)),
                                     (CUSTOM_METADATA, self.custom_data)], compression)
            self._reserve_size = 0
            self._grow_reserve(tmp / RESERVE_NAME)
            os.rename(tmp, self.path)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        self._mcap.path = self.path / MCAP_NAME
        self.closed = False
        self.error: OSError | None = None

    def _metadata(self, counts: Sequence[int], start: int, end: int) -> str:
        return metadata_yaml(self.topics, counts, start, end, self.custom_data, self.compression)

    def _info(self, counts: Sequence[int], start: int, end: int) -> dict[str, Any]:
        return metadata_info(self.topics, counts, start, end, self.custom_data)

    def _final_record(self) -> list[tuple[str, dict[str, str]]]:
        """The closing ``rosbag2`` record: the metadata of what the file holds."""
        m = self._mcap
        counts = [m.channel_count(c.id) for c in self.channels]
        return [rosbag2_record(self._info(counts, m.start_time_ns, m.end_time_ns))]

    def _grow_reserve(self, path: Path | None = None) -> None:
        """Keep the reserve at least as large as closing the bag needs (summary + metadata)."""
        need = self._mcap.summary_size_estimate() + self._metadata_size + 8192
        if need <= self._reserve_size:
            return
        size = (need // RESERVE_STEP + 1) * RESERVE_STEP
        path = path or self.path / RESERVE_NAME
        fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            os.posix_fallocate(fd, 0, size)
        finally:
            os.close(fd)
        self._reserve_size = size

    @property
    def message_count(self) -> int:
        return self._mcap.message_count

    def write_chunk(self, records: bytes, index: Mapping[int, Sequence[tuple[int, int]]],
                    start_ns: int, end_ns: int) -> None:
        """Append one chunk (see :meth:`hsv_bag.mcap_writer.McapWriter.add_chunk`). On a failed
        write (disk full, I/O error) the bag is closed with what was complete and the OSError
        is raised again."""
        self._write(lambda: self._mcap.add_chunk(records, index, start_ns, end_ns))

    def write_chunks(self, chunks: Iterable[tuple[bytes, Mapping[int, Sequence[tuple[int, int]]],
                                                  int, int]]) -> None:
        """:meth:`write_chunk` for many chunks at once, compressed on every core."""
        self._write(lambda: self._mcap.add_chunks(chunks))

    def _write(self, append: Callable[[], None]) -> None:
        if self.closed:
            raise BagError(f'bag {self.path} is closed')
        try:
            append()
            self._grow_reserve()
        except OSError as exc:
            self.error = exc
            self._close_after_error()
            raise

    def _close_after_error(self) -> None:
        (self.path / RESERVE_NAME).unlink(missing_ok=True)
        try:
            self._mcap.finish_after_error(self._final_record())
            self._write_metadata()
        except OSError:
            self._mcap.abandon()        # the bag stays recoverable from its chunks
        self.closed = True

    def _write_metadata(self) -> None:
        counts = [self._mcap.channel_count(c.id) for c in self.channels]
        write_atomic(self.path / METADATA_NAME,
                     self._metadata(counts, self._mcap.start_time_ns, self._mcap.end_time_ns))

    def close(self, custom_data: Mapping[str, str] | None = None) -> None:
        """Write the summary and the final ``metadata.yaml`` (``custom_data`` updates keys,
        e.g. the run's outcome). Safe to call twice; after a write error it does nothing."""
        if self.closed:
            return
        if custom_data:
            self.custom_data.update(custom_data)
        (self.path / RESERVE_NAME).unlink(missing_ok=True)
        try:
            self._mcap.close(self._final_record())
            self._write_metadata()
        except OSError as exc:
            self.error = exc
            self._mcap.abandon()
            self.closed = True
            raise
        self.closed = True


# ---------------------------------------------------------------------------------------------
# Reading


def resolve_bag(path: Path | str) -> Path:
    """The bag directory for ``path``: a bag dir, a run dir holding ``bag/``, or the .mcap file.

    Raises :class:`BagError` (one line) saying what is missing.
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f'{p} does not exist')
    if p.is_file():
        if p.suffix == '.mcap' or (p.parent / METADATA_NAME).is_file():
            return p.parent
        raise BagError(f'{p} is a file, not a rosbag2 bag directory (no {METADATA_NAME} next to '
                       'it)')
    if (p / METADATA_NAME).is_file() or (p / MCAP_NAME).is_file():
        return p
    if (p / 'bag').is_dir():
        return resolve_bag(p / 'bag')
    raise BagError(f'{p} is not a rosbag2 bag: no {METADATA_NAME} (give a bag directory or a '
                   'run directory holding bag/)')


def read_metadata(bag: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a bag directory."""
    try:
        meta = yaml.safe_load((bag / METADATA_NAME).read_text()) or {}
        info = meta['rosbag2_bagfile_information']
        if not isinstance(info, dict):
            raise TypeError('not a mapping')
    except FileNotFoundError:
        raise BagError(f'{bag} has no {METADATA_NAME}; '
                       + RECOVER_HINT.format(bag=bag)) from None
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f'{bag}/{METADATA_NAME} is not a rosbag2 metadata file ({exc}); '
                       + RECOVER_HINT.format(bag=bag)) from None
    return info


def mcap_file(bag: Path, info: Mapping[str, Any] | None = None) -> Path:
    files = (info or {}).get('relative_file_paths') or [MCAP_NAME]
    path = bag / str(files[0])
    if not path.is_file():
        raise BagError(f'{bag}: its storage file {files[0]} is missing')
    if str(info.get('storage_identifier', 'mcap') if info else 'mcap') != 'mcap':
        raise BagError(f'{bag}: storage {info.get("storage_identifier")!r} is not supported '
                       '(only mcap)')
    return path


@dataclasses.dataclass
class Bag:
    """An open, closed-and-intact bag: metadata, the MCAP reader, topics by channel id."""

    path: Path
    info: dict[str, Any]
    reader: McapReader
    topics: dict[int, tuple[str, str]]       # channel id -> (topic, type)

    @property
    def custom_data(self) -> dict[str, str]:
        return {str(k): str(v) for k, v in (self.info.get('custom_data') or {}).items()}

    def iter_raw(self, topics: Sequence[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, serialized message) in file order, CRCs checked."""
        wanted = None if topics is None else {cid for cid, (t, _) in self.topics.items()
                                              if t in topics}
        try:
            for cid, log, _pub, data in self.reader.iter_messages(wanted):
                topic = self.topics.get(cid)
                if topic is None:
                    raise BagError(f'{self.path}: a message on unknown channel {cid}; '
                                   + RECOVER_HINT.format(bag=self.path))
                yield topic[0], log, data
        except McapError as exc:
            raise BagError(str(exc)) from None

    def topic_arrays(self, topics: Sequence[str] | None = None
                     ) -> dict[str, tuple[np.ndarray, list[np.ndarray]]]:
        """{topic: (log times ns, per chunk its payloads)} (see McapReader.message_arrays):
        the fast path of the bag tools, same messages and checks as :meth:`iter_raw`."""
        wanted = None if topics is None else {cid for cid, (t, _) in self.topics.items()
                                              if t in topics}
        try:
            found = self.reader.message_arrays(wanted)
        except McapError as exc:
            raise BagError(str(exc)) from None
        unknown = [cid for cid in found if cid not in self.topics]
        if unknown:
            raise BagError(f'{self.path}: a message on unknown channel {unknown[0]}; '
                           + RECOVER_HINT.format(bag=self.path))
        return {self.topics[cid][0]: v for cid, v in found.items()}


def open_bag(path: Path | str) -> Bag:
    """Open a bag for reading, with a one-line :class:`BagError` for every way it can be bad."""
    bag = resolve_bag(path)
    hint = RECOVER_HINT.format(bag=bag)
    info = read_metadata(bag)
    try:
        reader = McapReader(mcap_file(bag, info), hint=hint)
        reader.verify_data()      # every byte before the summary; chunks are checked as read
    except McapError as exc:
        raise BagError(str(exc)) from None
    except OSError as exc:
        raise BagError(f'{bag}: cannot read ({exc.strerror})') from None
    topics = {cid: (c.topic, reader.contents.schemas[c.schema_id].name
                    if c.schema_id in reader.contents.schemas else '?')
              for cid, c in reader.contents.channels.items()}
    return Bag(bag, info, reader, topics)


def verify(path: Path | str) -> Bag:
    """:func:`open_bag` and check every CRC of the file (its data section and chunks)."""
    bag = open_bag(path)
    try:
        bag.reader.verify()
    except McapError as exc:
        raise BagError(str(exc)) from None
    return bag
