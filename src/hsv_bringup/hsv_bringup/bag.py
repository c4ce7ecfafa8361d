"""Run bags: rosbag2 (version 9, MCAP) written and read with rosbags.

A run bag holds every topic of :data:`hsv_msgs_py.topics.RECORDED`, each message stamped in the
bag with its header stamp (simulated time), so offline and node-graph bags of the same scenario
are comparable message by message, and the scenario that produced it (YAML) in the bag's
``custom_data`` under :data:`SCENARIO_KEY`. Written by the offline runner and by the recorder node.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from hsv_msgs_py import topics as T

SCENARIO_KEY = 'hsv.scenario'      # custom_data: scenario YAML
RUN_KEY = 'hsv.run'                # custom_data: run info YAML (controller, law, source)


class BagError(ValueError):
    """A bag is missing, unreadable, truncated or not a run bag (one-line message)."""


def typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


class RunBagWriter:
    """Write a run bag; always closed (readable) on exit of the ``with`` block."""

    def __init__(self, path: Path | str, custom_data: Mapping[str, str],
                 topics: tuple[T.Topic, ...] = T.RECORDED) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'bag path {self.path} exists already: choose a new output path')
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        ts = typestore()
        self._conns = {t.name: self._writer.add_connection(t.name, t.type_name, typestore=ts)
                       for t in topics}
        for key, value in custom_data.items():
            self._writer.set_custom_data(key, value)
        self.count = 0

    def write(self, topic: str, t_ns: int, raw: bytes) -> None:
        self._writer.write(self._conns[topic], t_ns, raw)
        self.count += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> 'RunBagWriter':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Reading


@dataclasses.dataclass(frozen=True)
class RunData:
    """A run bag as arrays on the sample grid (SI, rad). ``t_s`` is the sample time vector."""

    path: Path
    custom_data: dict[str, str]
    t_s: np.ndarray
    reference: dict[str, np.ndarray]      # phi_r_rad, phi_r_dot_radps, phi_r_ddot_radps2
    measured: dict[str, np.ndarray]       # pitch_rad, pitch_rate_radps, fin_applied_rad, ...
    true_state: dict[str, np.ndarray]     # TRUE_STATE_FIELDS
    estimate: dict[str, np.ndarray]       # ESTIMATE_FIELDS
    fin_cmd_rad: np.ndarray
    internals: dict[str, np.ndarray]      # law-dependent
    counts: dict[str, int]


def open_reader(path: Path | str) -> Any:
    from rosbags.rosbag2 import Reader

    p = Path(path)
    if not p.exists():
        raise BagError(f'bag {p} does not exist')
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # rosbags raises several types for broken bags
        raise BagError(f'bag {p} is not a readable rosbag2 bag: {exc}') from None
    return reader


def custom_data_of(path: Path | str) -> dict[str, str]:
    """The bag's ``custom_data`` (rosbags' Reader does not expose it; read metadata.yaml)."""
    import yaml

    meta_path = Path(path) / 'metadata.yaml'
    try:
        meta = yaml.safe_load(meta_path.read_text()) or {}
        info = meta.get('rosbag2_bagfile_information', {}) or {}
        return {str(k): str(v) for k, v in (info.get('custom_data', {}) or {}).items()}
    except (OSError, yaml.YAMLError, AttributeError):
        return {}


def iter_messages(path: Path | str, topics: tuple[str, ...] | None = None
                  ) -> Iterator[tuple[str, int, Any]]:
    """(topic, bag time ns, deserialized message) in bag order."""
    reader = open_reader(path)
    ts = typestore()
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, t_ns, raw in reader.messages(connections=conns):
            yield conn.topic, t_ns, ts.deserialize_cdr(raw, conn.msgtype)
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f'bag {path} is truncated or corrupt: {exc}') from None
    finally:
        reader.close()


def _stack(rows: list[dict[str, float]], steps: list[int], n: int) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    if not rows:
        return out
    for key in rows[0]:
        arr = np.full(n, np.nan)
        for k, row in zip(steps, rows):
            arr[k] = row[key]
        out[key] = arr
    return out


def load_run(path: Path | str) -> RunData:
    """Read a run bag into arrays; a bag missing run topics gets an error naming them."""
    reader = open_reader(path)
    custom = custom_data_of(path)
    present = {c.topic for c in reader.connections}
    reader.close()
    required = [t.name for t in (T.MEASURED, T.TRUE_STATE, T.REFERENCE, T.ESTIMATE, T.FIN_CMD)]
    missing = [t for t in required if t not in present]
    if missing:
        raise BagError(f'{path} is not a run bag: missing topics {", ".join(missing)}')
    per_topic: dict[str, list[tuple[int, Any]]] = {t: [] for t in required + [T.INTERNALS.name]}
    for topic, _t_ns, msg in iter_messages(path, tuple(per_topic)):
        per_topic[topic].append((T.msg_stamp_ns(msg), msg))
    stamps = sorted({s for s, _ in per_topic[T.MEASURED.name]})
    if len(stamps) < 2:
        raise BagError(f'{path} holds fewer than two samples: not a usable run bag')
    dt = stamps[1] - stamps[0]
    index = {s: i for i, s in enumerate(stamps)}
    n = len(stamps)

    def grid(topic: T.Topic, conv: Any) -> dict[str, np.ndarray]:
        rows, steps = [], []
        for s, msg in per_topic[topic.name]:
            if s in index:
                rows.append(conv(msg))
                steps.append(index[s])
        return _stack(rows, steps, n)

    def measured(msg: Any) -> dict[str, float]:
        return {'pitch_rad': T.joint_value(T.MEASURED, msg, T.PITCH_JOINT),
                'pitch_rate_radps': T.joint_value(T.MEASURED, msg, T.PITCH_JOINT, 'velocity'),
                'fin_applied_rad': T.joint_value(T.MEASURED, msg, T.FIN_JOINT),
                'fin_rate_radps': T.joint_value(T.MEASURED, msg, T.FIN_JOINT, 'velocity')}

    def reference(msg: Any) -> dict[str, float]:
        r, rd, rdd = T.reference_values(msg)
        return {'phi_r_rad': r, 'phi_r_dot_radps': rd, 'phi_r_ddot_radps2': rdd}

    def fin(msg: Any) -> dict[str, float]:
        return {'fin_cmd_rad': T.joint_value(T.FIN_CMD, msg, T.FIN_JOINT)}

    fin_grid = grid(T.FIN_CMD, fin)
    return RunData(
        path=Path(path), custom_data=custom,
        t_s=np.array([T.seconds(s) for s in stamps]),
        reference=grid(T.REFERENCE, reference),
        measured=grid(T.MEASURED, measured),
        true_state=grid(T.TRUE_STATE, lambda m: T.named_values(T.TRUE_STATE, m)),
        estimate=grid(T.ESTIMATE, lambda m: T.named_values(T.ESTIMATE, m)),
        fin_cmd_rad=fin_grid.get('fin_cmd_rad', np.full(n, np.nan)),
        internals=grid(T.INTERNALS, lambda m: T.named_values(T.INTERNALS, m, ())),
        counts={t: len(v) for t, v in per_topic.items()} | {'sample_time_ns': dt},
    )
