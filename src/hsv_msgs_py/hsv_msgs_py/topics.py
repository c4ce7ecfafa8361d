"""The topic contract of the HSV pitch loop: names, standard message types, QoS, conversions.

Declared once, here; every node, the offline runner, the recorder and the bag tools use it.
This module imports no rclpy at import time (QoS profiles are built by :func:`qos_profile`).

Conventions on the wire
-----------------------
* SI units and radians. The pitch-plane convention of the paper (pitch φ, flight-path θ,
  α = φ − θ, positive nose-up; positive fin deflection gives a nose-up moment) is an aerospace
  convention, not REP-103's body frame; ``frame_id`` is empty on every message.
* Every loop message carries ``header.stamp`` = the simulated time of the sample it belongs to:
  ``t_k = k · T`` as an exact integer number of nanoseconds (:func:`stamp_ns`).
* Named vectors: a ``sensor_msgs/JointState`` whose ``name[i]`` is a field name with its unit
  suffix and ``position[i]`` its value (``velocity``/``effort`` empty) carries records that have
  no better standard type (true state, ESO estimate, controller internals). It is the one
  standard message with a header and named float64 fields.

Encoding
--------
Publishers send pre-serialized CDR built from a fixed per-topic template
(:mod:`hsv_msgs_py.codecs`): the same bytes come from the node graph and the offline runner.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from hsv_msgs_py.codecs import (
    NS_PER_S,
    ClockCodec,
    JointStateCodec,
    PitchTrajectoryCodec,
    StringCodec,
    decode_joint_state,
    decode_pitch_trajectory,
    stamp_of,  # noqa: F401 (re-exported: the header stamp of a serialized loop message)
)

# --------------------------------------------------------------------------------------------
# Time


def stamp_ns(step: int, sample_time_ns: int) -> int:
    """Stamp of sample ``step``: exactly ``step * T`` in integer nanoseconds."""
    return step * sample_time_ns


def seconds(t_ns: int) -> float:
    """The one conversion from a stamp [integer ns] to seconds, t = t_ns / 1e9 (one correctly
    rounded division; also elementwise on an int64 array). Every time of sample k is
    ``seconds(k * T_ns)``, the same float everywhere: the plant (its sample, M_gz, the b0 that
    scores f, the start of its RK4 step), the reference, the ESO, the controller, the metrics
    and the bag readers. Compiled code calls the same function as
    :func:`hsv_msgs_py.kernels.seconds`. Never ``k * T`` in seconds: it differs from this in
    the last bit at 13 % of the samples (k = 35 is the first at 100 Hz)."""
    return t_ns / NS_PER_S


def sample_time_ns(sample_rate_hz: float) -> int:
    """Sample period in integer nanoseconds; the rate must divide 1e9 ns exactly."""
    period = round(NS_PER_S / sample_rate_hz)
    if period <= 0 or abs(period * sample_rate_hz - NS_PER_S) > 1e-3:
        raise ValueError(f'sample_rate_hz = {sample_rate_hz!r} does not give a whole number of '
                         'nanoseconds per sample: allowed rates divide 1e9 ns (e.g. 50, 100, 200)')
    return period


def final_step(duration_s: float, sample_time_ns: int) -> int:
    """Index of a run's last sample: the one at t = duration (rounded to the sample grid)."""
    return round(duration_s * NS_PER_S / sample_time_ns)


def check_timing(sample_rate_hz: float, duration_s: float | None = None) -> None:
    """Config check shared by the scenario and every node: the rate divides 1e9 ns and the run
    holds at least two samples. Raises :class:`hsv_msgs_py.config.ConfigError` (one line)."""
    from hsv_msgs_py.config import ConfigError

    try:
        period = sample_time_ns(sample_rate_hz)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if duration_s is not None and final_step(duration_s, period) < 1:
        raise ConfigError(f'duration_s = {duration_s!r} is shorter than one sample at '
                          f'{sample_rate_hz:g} Hz: allowed >= {period / NS_PER_S:g} s')


# --------------------------------------------------------------------------------------------
# The roles of a run: one node each, the role is its node name.
RECORDER_ROLE = 'recorder'
REFERENCE_ROLE = 'reference'
ESO_ROLE = 'eso'
CONTROLLER_ROLE = 'controller'
STANDBY_ROLE = 'controller_standby'   # a run with hand-overs: the law that is not flying
PLANT_ROLE = 'plant'
# The order hsv-run starts them in: the plant, which owns /clock, last.
ROLES = (RECORDER_ROLE, REFERENCE_ROLE, ESO_ROLE, CONTROLLER_ROLE, STANDBY_ROLE, PLANT_ROLE)
# The roles the plant waits for on hsv/run/ready before sample 0: all the others.
READY_ROLES = (REFERENCE_ROLE, ESO_ROLE, CONTROLLER_ROLE, RECORDER_ROLE)

# --------------------------------------------------------------------------------------------
# The topics

@dataclass(frozen=True)
class QosSpec:
    """A QoS profile of the contract (names as in rosbag2's ``offered_qos_profiles``)."""

    history: str          # 'keep_all' or 'keep_last'
    depth: int            # KEEP_LAST depth (0 with keep_all)
    reliability: str      # 'reliable' or 'best_effort'
    durability: str       # 'volatile' or 'transient_local'
    why: str


QOS_LOOP = 'loop'
QOS_CLOCK = 'clock'
QOS_LATCHED = 'latched'
QOS_STATUS = 'status'
_LOOP_QOS = QosSpec('keep_all', 0, 'reliable', 'volatile',
                    'lock-step loop data: nothing may drop')
# The named profiles, one line each on why (as rclpy's qos.py does).
QOS_PROFILES = {
    QOS_LOOP: _LOOP_QOS,
    # The loop's profile: the recorder may lag the loop by many samples and must still get
    # every tick; rclpy's best-effort time-source readers match a reliable writer.
    QOS_CLOCK: _LOOP_QOS,
    # Depth 16, not 1: a reader's KEEP_LAST history is shared by all writers of the topic, so
    # with depth 1 ready messages of several nodes arriving together overwrite each other.
    QOS_LATCHED: QosSpec('keep_last', 16, 'reliable', 'transient_local',
                         'readiness announcements, latched for late joiners'),
    # ROS's default profile, as diagnostic_updater publishes /diagnostics: a monitor that
    # joins late sees the next second's status, nothing older.
    QOS_STATUS: QosSpec('keep_last', 10, 'reliable', 'volatile',
                        'status once a wall second, for monitors'),
}


@dataclass(frozen=True)
class Topic:
    """One topic of the contract (``fields`` = joint or named-vector field names)."""

    name: str
    type_name: str
    qos: str
    publisher: str
    subscribers: tuple[str, ...]
    fields: tuple[str, ...]
    doc: str
    on_loop: bool = True


PITCH_JOINT = 'pitch'
FIN_JOINT = 'elevator'

TRUE_STATE_FIELDS = (
    'speed_mps', 'flight_path_rad', 'altitude_m', 'pitch_rate_radps', 'pitch_rad', 'alpha_rad',
    'dynamic_pressure_pa', 'mach', 'disturbance_moment_nm', 'pitch_accel_radps2',
    'fin_applied_rad',
)
ESTIMATE_FIELDS = ('x1_hat_rad', 'x2_hat_radps', 'f_hat_radps2', 'b0_radps2')

CLOCK = Topic('/clock', ClockCodec.type_name, QOS_CLOCK, PLANT_ROLE,
              (RECORDER_ROLE, 'every node (use_sim_time)'), (),
              "simulated time t_k; ticks right after the sample's data, every sample (or every "
              "N samples with run.sh --clock-rate)", on_loop=False)
MEASURED = Topic(
    'hsv/measured', JointStateCodec.type_name, QOS_LOOP, PLANT_ROLE,
    (ESO_ROLE, REFERENCE_ROLE, CONTROLLER_ROLE, RECORDER_ROLE), (PITCH_JOINT, FIN_JOINT),
    'sensors at t_k: position = [pitch φ rad, applied fin σ(δ)δ rad over [t_k−1, t_k]]; '
    'velocity = [pitch rate ω rad/s, fin rate rad/s]')
TRUE_STATE = Topic(
    'hsv/true_state', JointStateCodec.type_name, QOS_LOOP, PLANT_ROLE,
    (ESO_ROLE, RECORDER_ROLE),
    TRUE_STATE_FIELDS,
    'named vector: full true state at t_k, physical quantities only (ω̇ is the left limit at '
    't_k, with the fin applied over [t_k−1, t_k]); the lumped disturbance f of eq. (7)-(8) '
    'that f̂ is scored against is a metric of the run, ω̇ − b0 δ with the b0 of '
    'hsv/eso/estimate')
REFERENCE = Topic(
    'hsv/reference', PitchTrajectoryCodec.type_name, QOS_LOOP, REFERENCE_ROLE,
    (CONTROLLER_ROLE, RECORDER_ROLE), (PITCH_JOINT,),
    'reference at t_k (sent while sample k−1 runs: it depends on time only), one point: '
    'positions [φ_r rad], velocities [φ̇_r rad/s], accelerations [φ̈_r rad/s²]')
ESTIMATE = Topic(
    'hsv/eso/estimate', JointStateCodec.type_name, QOS_LOOP, ESO_ROLE,
    (CONTROLLER_ROLE, RECORDER_ROLE),
    ESTIMATE_FIELDS,
    'named vector: ESO (eq. 15) estimates x̂1 ≈ φ, x̂2 ≈ ω, f̂ = x̂3 ≈ f at t_k, and the input '
    'gain b0 (= a4) the observer used')
FIN_CMD = Topic(
    'hsv/fin_cmd', JointStateCodec.type_name, QOS_LOOP, CONTROLLER_ROLE,
    (PLANT_ROLE, RECORDER_ROLE),
    (FIN_JOINT,),
    'fin command δ_z for [t_k, t_k+1]: position = [δ rad], unsaturated (the plant applies '
    'σ(δ)δ, eq. 9)')
INTERNALS = Topic(
    'hsv/controller/internals', JointStateCodec.type_name, QOS_LOOP, CONTROLLER_ROLE,
    (RECORDER_ROLE,), (),
    'named vector: control-law internals at t_k (fields depend on the law, see '
    'hsv_controller)', on_loop=False)
READY = Topic('hsv/run/ready', 'std_msgs/msg/String', QOS_LATCHED, 'every node', (PLANT_ROLE,),
              (), f"the node's role ({', '.join(READY_ROLES)}), published once all of its "
              "endpoints are matched; the plant starts when every role is in", on_loop=False)

RUN_END = Topic('hsv/run/end', 'std_msgs/msg/String', QOS_LATCHED, RECORDER_ROLE,
                ('any node (e.g. a user\'s controller)',), (),
                "the end of the run, latched: 'complete' once the final sample is recorded, or "
                "'failed: <reason>'; a node on the loop topics can exit when it arrives",
                on_loop=False)

DIAGNOSTICS = Topic(
    '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', QOS_STATUS, RECORDER_ROLE,
    ('any monitor (rqt_robot_monitor, Foxglove)',), (),
    "once a wall second, not recorded: one status 'recorder: loop' with the simulated time, "
    'samples written, real-time factor, watchdog, and fit box (level WARN outside it, ERROR '
    'once the run failed)', on_loop=False)

RECORDED = (CLOCK, MEASURED, TRUE_STATE, REFERENCE, ESTIMATE, FIN_CMD, INTERNALS)
# What the tools need of a run (compare, inspect, metrics): recorded unless the user insists.
REQUIRED = (MEASURED, TRUE_STATE, REFERENCE, ESTIMATE, FIN_CMD)
LOOP = tuple(t for t in RECORDED if t.on_loop)
BY_NAME = {t.name: t for t in RECORDED}
UNRECORDED = (READY, RUN_END, DIAGNOSTICS)   # the run's own topics: in no bag

MEASURED_CODEC = JointStateCodec(MEASURED.fields, 2, 2)
TRUE_STATE_CODEC = JointStateCodec(TRUE_STATE_FIELDS, len(TRUE_STATE_FIELDS))
ESTIMATE_CODEC = JointStateCodec(ESTIMATE_FIELDS, len(ESTIMATE_FIELDS))
FIN_CMD_CODEC = JointStateCodec(FIN_CMD.fields, 1)
REFERENCE_CODEC = PitchTrajectoryCodec(PITCH_JOINT)
CLOCK_CODEC = ClockCodec()
STRING_CODEC = StringCodec()


def internals_codec(fields: Sequence[str]) -> JointStateCodec:
    """The codec of ``hsv/controller/internals`` for a law's fields."""
    return JointStateCodec(tuple(fields), len(fields))


def _qos_spec(kind: str) -> QosSpec:
    try:
        return QOS_PROFILES[kind]
    except KeyError:
        raise ValueError(f'unknown QoS kind {kind!r}: allowed '
                         + ', '.join(QOS_PROFILES)) from None


def qos_profile(kind: str) -> Any:
    """The rclpy QoSProfile of a contract QoS name (imports rclpy lazily)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    q = _qos_spec(kind)
    return QoSProfile(history=HistoryPolicy[q.history.upper()], depth=q.depth,
                      reliability=ReliabilityPolicy[q.reliability.upper()],
                      durability=DurabilityPolicy[q.durability.upper()])


# rosbag2 writes RMW's "infinite" durations (deadline, lifespan, lease) as LLONG_MAX ns.
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}


def qos_rosbag2(kind: str) -> dict[str, Any]:
    """One entry of rosbag2's ``offered_qos_profiles`` (metadata version 9) for a QoS name."""
    q = _qos_spec(kind)
    return {'history': q.history, 'depth': q.depth, 'reliability': q.reliability,
            'durability': q.durability, 'deadline': dict(_INFINITE),
            'lifespan': dict(_INFINITE), 'liveliness': 'automatic',
            'liveliness_lease_duration': dict(_INFINITE),
            'avoid_ros_namespace_conventions': False}


def message_class(type_name: str) -> Any:
    """The rclpy message class for 'pkg/msg/Name' (imports lazily)."""
    import importlib

    pkg, _, cls = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), cls)


# --------------------------------------------------------------------------------------------
# Decoding the loop's serialized messages (raw=True subscriptions), checked


class LoopDataError(ValueError):
    """A loop message is malformed or carries a non-finite value (names topic, field, step)."""


def _finite(topic: str, field: str, value: float, t_ns: int) -> float:
    if not math.isfinite(value):
        raise LoopDataError(f'non-finite value on {topic}: {field} = {float(value)!r} at '
                            f't = {seconds(t_ns):.6f} s')
    return float(value)


# Fast paths for the nodes: decode serialized loop messages (raw=True subscriptions) directly.


def _pick(topic: Topic, t_ns: int, names: Sequence[str], values: Sequence[float],
          wanted: Sequence[str], array: str) -> tuple[float, ...]:
    try:
        picked = [values[names.index(w)] for w in wanted]
    except (ValueError, IndexError):
        raise LoopDataError(f'malformed {topic.name} at t = {seconds(t_ns):.6f} s: need '
                            f'{array} for {", ".join(wanted)} (names {list(names)})') from None
    return tuple(_finite(topic.name, f'{array}[{w}]', v, t_ns) for w, v in zip(wanted, picked))


def _decode(topic: Topic, raw: bytes, fn: Any) -> Any:
    try:
        return fn(raw)
    except (ValueError, struct.error, IndexError, UnicodeDecodeError) as exc:
        raise LoopDataError(f'malformed {topic.name} message: {exc}') from None


def unrecorded_names(unrecorded: str) -> set[str]:
    """The contract topic names of a comma-separated list (as nodes get it), resolved like
    every other topic name (:func:`contract_topic`)."""
    topics = (contract_topic(n.strip()) for n in unrecorded.split(',') if n.strip())
    return {t.name for t in topics if t is not None}


def expected_subscribers(topic: Topic, unrecorded: str = '', count: int | None = None,
                         controllers: int = 1) -> int:
    """Subscriptions a publisher of ``topic`` waits for before the start: the contract's
    subscriber roles (or ``count``), less the recorder when the run does not record the topic
    (``unrecorded``: comma-separated topic names, from ``--record-topics/--record-exclude``),
    plus the controller on standby of a run with hand-overs (``controllers`` = 2)."""
    n = len(topic.subscribers) if count is None else count
    if CONTROLLER_ROLE in topic.subscribers:
        n += controllers - 1
    if RECORDER_ROLE in topic.subscribers and topic.name in unrecorded_names(unrecorded):
        n -= 1
    return max(n, 0)


UNRECORDED_DOC = ('comma-separated contract topics this run does not record (the ready gate '
                  'then waits for no recorder subscription on them)')


def fully_qualified(name: str, namespace: str = '/') -> str:
    """A contract topic name resolved in ``namespace`` ('hsv/measured' -> '/hsv/measured')."""
    if name.startswith('/'):
        return name
    return namespace.rstrip('/') + '/' + name


def contract_topic(name: str) -> Topic | None:
    """The contract topic a (possibly namespaced, fully qualified) bag topic name is, if any:
    '/hsv/measured' and '/run1/hsv/measured' are both ``MEASURED``; '/clock' is ``CLOCK``."""
    for t in RECORDED + UNRECORDED:
        if t.name.startswith('/'):
            if name == t.name:
                return t
        elif name == t.name or name.endswith('/' + t.name):
            return t
    return None


def measured_from_raw(raw: bytes) -> tuple[int, float, float, float, float]:
    """(t_ns, pitch φ, pitch rate ω, applied fin, fin rate) of ``hsv/measured``, checked."""
    t_ns, names, pos, vel, _ = _decode(MEASURED, raw, decode_joint_state)
    phi, fin = _pick(MEASURED, t_ns, names, pos, (PITCH_JOINT, FIN_JOINT), 'position')
    rate, fin_rate = _pick(MEASURED, t_ns, names, vel, (PITCH_JOINT, FIN_JOINT), 'velocity')
    return t_ns, phi, rate, fin, fin_rate


def fin_cmd_from_raw(raw: bytes) -> tuple[int, float]:
    """(t_ns, δ command) of ``hsv/fin_cmd``, checked."""
    t_ns, names, pos, _, _ = _decode(FIN_CMD, raw, decode_joint_state)
    return t_ns, _pick(FIN_CMD, t_ns, names, pos, (FIN_JOINT,), 'position')[0]


def named_from_raw(topic: Topic, raw: bytes, fields: Sequence[str]
                   ) -> tuple[int, tuple[float, ...]]:
    """(t_ns, values of ``fields`` in that order) of a named-vector topic, checked."""
    t_ns, names, pos, _, _ = _decode(topic, raw, decode_joint_state)
    return t_ns, _pick(topic, t_ns, names, pos, fields, 'position')


def reference_from_raw(raw: bytes) -> tuple[int, tuple[float, float, float]]:
    """(t_ns, (φ_r, φ̇_r, φ̈_r)) of ``hsv/reference``, checked."""
    t_ns, ref = _decode(REFERENCE, raw, decode_pitch_trajectory)
    names = ('positions[0]', 'velocities[0]', 'accelerations[0]')
    return t_ns, tuple(_finite(REFERENCE.name, n, v, t_ns) for n, v in zip(names, ref))


def topic_table_markdown() -> str:
    """The README's topic table, generated from the contract."""
    rows = ['| topic | type | QoS | publisher | subscribers | content (SI, rad) |',
            '|---|---|---|---|---|---|']
    for t in RECORDED + UNRECORDED:
        rows.append(f'| `{t.name}` | `{t.type_name}` | {t.qos} | {t.publisher} | '
                    f'{", ".join(t.subscribers)} | {t.doc}'
                    + (f'; fields: {", ".join(t.fields)}' if t.fields and t.type_name.endswith(
                        'JointState') and len(t.fields) > 2 else '') + ' |')
    return '\n'.join(rows)


if __name__ == '__main__':
    print(topic_table_markdown())
