"""Open a recorded run and decode the topics the analysis needs into numpy arrays, without ROS.

The bag library :mod:`sea_bagfile` finds the files (:func:`~sea_bagfile.reader.locate_bag`),
reads each channel's messages at once (through the summary of a complete file, record after
record up to the last complete chunk of one a crash cut short, with a warning) and decodes
the fixed-layout messages of the stack in bulk (:func:`sea_bagfile.columnar.columns`);
``/parameter_events`` and ``/rosout`` are decoded message by message (mcap-ros2-support).

Time series follow one convention: 1-D arrays sorted by time, SI units, times in seconds of
the recorded clock (sim time in a lockstep run).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sea_bagfile.columnar import ColumnarError, columns, decode_each
from sea_bagfile.cutfile import CUT_ERRORS, PARAMETER_SNAPSHOT
from sea_bagfile.reader import MAGIC, BagError, BagFiles, Payloads, first_line, locate_bag, \
    read_file

__all__ = ['BagError', 'BagFiles', 'ParameterChange', 'ParameterSnapshot', 'LogEntry',
           'RecordedRun', 'MAGIC',
           'TOPIC_TYPES', 'REQUIRED', 'locate_bag', 'read_run']

#: Topics the analysis reads (relative names take ``namespace``), with their types.
TOPIC_TYPES = {
    'joint_states': 'sensor_msgs/msg/JointState',
    'controller_state': 'sea_msgs/msg/ControllerState',
    'impedance_reference': 'sea_msgs/msg/ImpedanceReference',
    'external_torque': 'geometry_msgs/msg/WrenchStamped',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    '/rosout': 'rcl_interfaces/msg/Log',
}

#: Topics without which there is nothing to analyse.
REQUIRED = ('joint_states', 'controller_state')

_WARN = 30      # rcl_interfaces/msg/Log level WARN; ERROR is 40, FATAL 50


@dataclass(frozen=True)
class ParameterChange:
    """Parameters of one node set (or declared) at one time, from ``/parameter_events``.

    Attributes
    ----------
    time : float
        Log time of the event [s]: the recorded clock when the change took effect.
    node : str
        Fully qualified node name, e.g. ``/sea_control_node``.
    values : dict
        Parameter name to its new value (bool, int, float, str or list).
    declared : bool
        True for ``new_parameters`` (values at declaration, i.e. at the node's start).
    """

    time: float
    node: str
    values: dict[str, Any]
    declared: bool = False


@dataclass(frozen=True)
class ParameterSnapshot:
    """Every parameter of one node as sea_record asked for it (an MCAP Metadata record).

    Attributes
    ----------
    node : str
        Fully qualified node name.
    time : float
        The recorder's ROS time when it wrote them [s] (sim time in lockstep; 0 before the
        first /clock).
    values : dict
        Parameter name to value.
    """

    node: str
    time: float
    values: dict[str, Any]


@dataclass(frozen=True)
class LogEntry:
    """One ``/rosout`` line of level WARN or worse: ``time`` [s], ``level``, ``node``, ``text``."""

    time: float
    level: int
    node: str
    text: str


@dataclass
class RecordedRun:
    """The decoded topics of one run, as numpy arrays sorted by time.

    Attributes
    ----------
    joint_states : dict of ndarray
        ``time`` (header stamp) [s], ``position`` [rad], ``velocity`` [rad/s], ``effort``
        (spring torque) [N*m] of the joint; duplicates of a stamp (re-sent samples) dropped.
    controller_state : dict of ndarray
        ``time`` [s], ``reference_position`` [rad], ``current_command`` [A],
        ``disturbance_estimate`` [N*m], ``kpi`` [N*m/rad], ``kdi`` [N*m*s/rad], and the bool
        arrays ``dob_enabled`` and ``saturated``.
    impedance_reference : dict of ndarray
        ``time`` [s] from which each reference applies (its stamp; its log time when the
        stamp is 0, "at once"), ``position`` [rad], ``velocity`` [rad/s],
        ``feedforward_torque`` [N*m]; empty arrays when the topic is not in the bag.
    external_torque : dict of ndarray
        ``time`` [s], ``torque`` (torque.z) [N*m]; empty when the topic is not in the bag.
    parameter_changes : list of ParameterChange
        Every ``/parameter_events`` message, in time order.
    log : list of LogEntry
        ``/rosout`` lines of level WARN or worse, in time order.
    topics : dict
        Every topic in the bag to its type.
    joint_name : str or None
        The joint read from ``joint_states`` (its first name unless one was asked for).
    cut_short : bool
        A file ended before its footer; what its complete chunks hold was read.
    warnings : list of str
        One line each (cut short, no metadata.yaml, ...).
    messages_read : int
        Messages in the bag (every topic) that were read past [-].
    messages_decoded : int
        Messages decoded (the topics above) [-].
    bytes_read : int
        Size of the files [bytes].
    seconds : float
        Wall time the reading and decoding took [s].
    parameter_snapshots : list of ParameterSnapshot
        The recorder's snapshots of each node's parameters (the start values no topic has).
    """

    joint_states: dict[str, np.ndarray]
    controller_state: dict[str, np.ndarray]
    impedance_reference: dict[str, np.ndarray]
    external_torque: dict[str, np.ndarray]
    parameter_changes: list[ParameterChange]
    log: list[LogEntry]
    topics: dict[str, str]
    joint_name: str | None
    cut_short: bool
    warnings: list[str]
    messages_read: int
    messages_decoded: int
    bytes_read: int
    seconds: float
    parameter_snapshots: list[ParameterSnapshot] = field(default_factory=list)

    def start_parameters(self, node: str) -> dict[str, Any]:
        """The first snapshot of the node whose name ends with ``node`` (empty: none)."""
        for snapshot in self.parameter_snapshots:
            if snapshot.node.rstrip('/').endswith(node):
                return dict(snapshot.values)
        return {}

    @property
    def end_time(self) -> float:
        """Last time both the joint states and the controller state cover [s]."""
        return float(min(self.joint_states['time'][-1], self.controller_state['time'][-1]))


# -- reading the messages ----------------------------------------------------------------------

def _normal_type(name: str) -> str:
    parts = name.split('/')
    return f'{parts[0]}/msg/{parts[-1]}' if len(parts) in (2, 3) else name


def _resolve(topic: str, namespace: str) -> str:
    if topic.startswith('/'):
        return topic
    return '/'.join(['', *[p for p in namespace.split('/') if p], topic])


def _parameter_value(value) -> Any:
    """The Python value of an rcl_interfaces/ParameterValue (None when not set)."""
    return {1: lambda v: bool(v.bool_value), 2: lambda v: int(v.integer_value),
            3: lambda v: float(v.double_value), 4: lambda v: str(v.string_value),
            5: lambda v: bytes(v.byte_array_value), 6: lambda v: list(v.bool_array_value),
            7: lambda v: list(v.integer_array_value), 8: lambda v: list(v.double_array_value),
            9: lambda v: list(v.string_array_value)}.get(int(value.type), lambda v: None)(value)


def _by_time(times_ns, columns: dict, dedupe: bool) -> dict[str, np.ndarray]:
    """Arrays sorted by time [s]; with ``dedupe`` the last sample of each repeated stamp."""
    stamps = np.asarray(times_ns, dtype=np.int64)
    order = np.argsort(stamps, kind='stable')
    stamps = stamps[order]
    keep = np.ones(stamps.shape, dtype=bool)
    if dedupe and stamps.size:
        keep[:-1] = stamps[1:] != stamps[:-1]
    result = {'time': stamps[keep] * 1e-9}
    for name, values in columns.items():
        array = np.asarray(values)
        result[name] = array[order][keep] if array.size else array
    return result


def _stamps(cols: dict, prefix: str = 'header.stamp') -> np.ndarray:
    return cols[f'{prefix}.sec'].astype(np.int64) * 1_000_000_000 + \
        cols[f'{prefix}.nanosec'].astype(np.int64)


def _joint_names(cols: dict) -> list[str]:
    """The joint names of the first message of ``joint_states`` columns."""
    names, index = [], 0
    while f'name[{index}]' in cols and cols[f'name[{index}]'][0] is not None:
        names.append(bytes(cols[f'name[{index}]'][0]).decode('utf-8'))
        index += 1
    return names


def _joint_column(column: np.ndarray, index: int) -> np.ndarray:
    """Element ``index`` of each message's sequence (NaN where it is shorter)."""
    if column.dtype != object:
        if column.shape[1] > index:
            return column[:, index].astype(np.float64)
        return np.full(len(column), np.nan)
    return np.array([values[index] if values is not None and len(values) > index else np.nan
                     for values in column], dtype=np.float64)


def _concat(parts: list[np.ndarray], dtype=None) -> np.ndarray:
    if not parts:
        return np.asarray([], dtype=dtype)
    return np.concatenate(parts) if len(parts) > 1 else parts[0]


class _Columns:
    """The analysis' columns of one topic, gathered over its channels and files."""

    def __init__(self, names: tuple[str, ...]):
        self.times: list[np.ndarray] = []
        self.values: dict[str, list[np.ndarray]] = {name: [] for name in names}

    def add(self, times: np.ndarray, **values: np.ndarray) -> None:
        self.times.append(times)
        for name, column in values.items():
            self.values[name].append(column)

    def by_time(self, dedupe: bool) -> dict[str, np.ndarray]:
        return _by_time(_concat(self.times, np.int64),
                        {name: _concat(parts) for name, parts in self.values.items()}, dedupe)


_CS_FIELDS = ('reference_position', 'current_command', 'disturbance_estimate', 'kpi', 'kdi',
              'dob_enabled', 'saturated')


def read_run(bag: BagFiles, namespace: str = '', joint: str | None = None) -> RecordedRun:
    """Read and decode the topics of a run (see the module docstring for a cut file).

    Parameters
    ----------
    bag : BagFiles
        From :func:`locate_bag`.
    namespace : str
        Namespace of the actuator's topics (``/left_hip``); ``''`` for none.
    joint : str, optional
        Joint to read from ``joint_states``; its first name when omitted.

    Returns
    -------
    RecordedRun

    Raises
    ------
    BagError
        If a file is empty or not MCAP, a needed topic is missing, has another type or no
        message, or a message cannot be decoded.
    """
    started = time.perf_counter()
    names = {key: _resolve(key, namespace) for key in TOPIC_TYPES}
    expected = {names[key]: TOPIC_TYPES[key] for key in names}
    warnings = list(bag.warnings)
    js = _Columns(('position', 'velocity', 'effort'))
    cs = _Columns(_CS_FIELDS)
    ref = _Columns(('position', 'velocity', 'feedforward_torque'))
    ext = _Columns(('torque',))
    changes: list[ParameterChange] = []
    log: list[LogEntry] = []
    topics: dict[str, str] = {}
    snapshots: list[ParameterSnapshot] = []
    joint_index, joint_name = None, joint
    read = decoded = size_total = 0
    cut_short = False
    for path in bag.files:
        contents = read_file(path, expected)
        warnings += contents.warnings
        size_total += contents.size
        for channel in contents.channels.values():
            type_name = contents.type_of(channel)
            topics[channel.topic] = type_name
            want = expected.get(channel.topic)
            if want is not None and type_name and _normal_type(type_name) != want:
                raise BagError(f'{channel.topic} in {path!r} has type {type_name!r}, '
                               f'expected {want!r}')
        for record in contents.metadata:
            snapshot = _snapshot(record.name, record.metadata)
            if snapshot is not None:
                snapshots.append(snapshot)
        for payloads in contents.payloads.values():
            topic = payloads.channel.topic
            decoded += len(payloads)
            if topic == names['/parameter_events']:
                changes += _parameter_changes(payloads)
                continue
            if topic == names['/rosout']:
                log += _log_entries(payloads)
                continue
            try:
                cols = columns(payloads)
            except CUT_ERRORS as error:
                raise BagError(f'{topic} in {path!r}: {first_line(error)}') from None
            if topic == names['joint_states']:
                if joint_index is None:
                    first = _joint_names(cols)
                    joint_index = 0
                    if joint is not None:
                        if joint not in first:
                            raise BagError(f'{topic} has no joint {joint!r} (joints: '
                                           f'{", ".join(first) or "none"})')
                        joint_index = first.index(joint)
                    elif first:
                        joint_name = first[0]
                js.add(_stamps(cols), **{name: _joint_column(cols[name], joint_index)
                                         for name in ('position', 'velocity', 'effort')})
            elif topic == names['controller_state']:
                cs.add(_stamps(cols), **{name: cols[name] for name in _CS_FIELDS})
            elif topic == names['impedance_reference']:
                stamps = _stamps(cols)
                # A stamp of 0 means "at once": the reference applies from its log time.
                applies = np.where(stamps > 0, stamps, payloads.log_times)
                ref.add(applies, position=cols['position'], velocity=cols['velocity'],
                        feedforward_torque=cols['feedforward_torque'])
            elif topic == names['external_torque']:
                ext.add(_stamps(cols), torque=cols['wrench.torque.z'])
        read += contents.message_count
        if contents.damage is not None:
            warnings.append(f'{path!r} is damaged ({contents.damage}); analysed the '
                            'messages before the damage')
        if not contents.complete:
            until = ('' if contents.last_log_time is None
                     else f', up to t = {contents.last_log_time * 1e-9:.4f} s')
            warnings.append(f'{path!r} was cut short (no footer: the recorder did not '
                            f'finish it); analysed the {contents.message_count} messages of its '
                            f'complete chunks{until}')
        cut_short = cut_short or contents.cut or not contents.complete
    cut = ' in its complete chunks (the file was cut short)' if cut_short else ''
    for key in REQUIRED:
        topic = names[key]
        if topic not in topics:
            present = ', '.join(sorted(topics)) or 'none'
            raise BagError(f'the bag has no topic {topic}{cut} (topics: {present})')
    if not js.times or not cs.times:
        topic = names['joint_states'] if not js.times else names['controller_state']
        raise BagError(f'the bag has no {topic} message{cut}')
    changes.sort(key=lambda change: change.time)
    log.sort(key=lambda entry: entry.time)
    return RecordedRun(
        joint_states=js.by_time(dedupe=True),
        controller_state=cs.by_time(dedupe=True),
        impedance_reference=ref.by_time(dedupe=False),
        external_torque=ext.by_time(dedupe=True),
        parameter_changes=changes, log=log, topics=topics, joint_name=joint_name,
        cut_short=cut_short, warnings=warnings, messages_read=read, messages_decoded=decoded,
        bytes_read=size_total, seconds=time.perf_counter() - started,
        parameter_snapshots=sorted(snapshots, key=lambda snapshot: snapshot.time))


def _snapshot(name: str, values: dict) -> ParameterSnapshot | None:
    """A recorder's parameter snapshot (an MCAP Metadata record); None for other records."""
    if name != PARAMETER_SNAPSHOT:
        return None
    try:
        parameters = json.loads(values['parameters'])
        return ParameterSnapshot(str(values['node']), int(values['time_ns']) * 1e-9,
                                 dict(parameters))
    except (KeyError, ValueError, TypeError):
        return None


def _decoded(payloads: Payloads) -> list:
    try:
        return decode_each(payloads)
    except ColumnarError as error:
        raise BagError(str(error)) from None
    except CUT_ERRORS as error:
        raise BagError(f'{payloads.channel.topic}: {first_line(error)}') from None


def _parameter_changes(payloads: Payloads) -> list[ParameterChange]:
    changes = []
    for msg, log_time in zip(_decoded(payloads), payloads.log_times.tolist()):
        for group, declared in ((msg.new_parameters, True), (msg.changed_parameters, False)):
            values = {p.name: _parameter_value(p.value) for p in group}
            if values:
                changes.append(ParameterChange(log_time * 1e-9, msg.node, values, declared))
    return changes


def _log_entries(payloads: Payloads) -> list[LogEntry]:
    return [LogEntry(log_time * 1e-9, int(msg.level), msg.name, msg.msg)
            for msg, log_time in zip(_decoded(payloads), payloads.log_times.tolist())
            if msg.level >= _WARN]
