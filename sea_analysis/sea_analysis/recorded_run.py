"""Open a recorded run and decode the topics the analysis needs into numpy arrays, without ROS.

The bag library :mod:`sea_bagfile` finds the files (:func:`~sea_bagfile.reader.locate_bag`),
reads each channel's messages at once (through the summary of a complete file, record after
record up to the last complete chunk of one a crash cut short, with a warning) and decodes
the fixed-layout messages of the stack in bulk (:func:`sea_bagfile.columnar.columns`);
``/parameter_events`` and ``/rosout`` are decoded message by message (mcap-ros2-support).

Every topic names its joints (``name[]``, entry i of each array for ``name[i]``); a run is
read for all of them and shown one joint at a time (:meth:`RecordedRun.for_joint`). Time
series: 1-D arrays sorted by time, SI units, seconds of the recorded clock (sim time in a
lockstep run).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sea_bagfile.columnar import ColumnarError, columns, decode_each
from sea_bagfile.cutfile import CUT_ERRORS, PARAMETER_SNAPSHOT
from sea_bagfile.definitions import DefinitionError, parse_definition
from sea_bagfile.reader import MAGIC, BagError, BagFiles, Payloads, first_line, locate_bag, \
    read_file

__all__ = ['BagError', 'BagFiles', 'ParameterChange', 'ParameterSnapshot', 'LogEntry',
           'RecordedRun', 'MAGIC',
           'TOPIC_TYPES', 'REQUIRED', 'LAYOUT_TYPES', 'locate_bag', 'read_run',
           'joint_parameters']

#: Topics the analysis reads (relative names take ``namespace``), with their types.
TOPIC_TYPES = {
    'joint_states': 'sensor_msgs/msg/JointState',
    'controller_state': 'sea_msgs/msg/ControllerState',
    'impedance_reference': 'sea_msgs/msg/ImpedanceReference',
    'external_torque': 'sea_msgs/msg/JointTorque',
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
        (spring torque) [N*m] of the joint ``joint_name``; duplicates of a stamp (re-sent
        samples) dropped. Every topic below is that joint's entry of each message.
    controller_state : dict of ndarray
        ``time`` [s], ``reference_position`` [rad], ``current_command`` [A],
        ``disturbance_estimate`` [N*m], ``kpi`` [N*m/rad], ``kdi`` [N*m*s/rad], and the bool
        arrays ``dob_enabled`` and ``saturated``.
    impedance_reference : dict of ndarray
        ``time`` [s] from which each reference applies (its stamp; its log time when the
        stamp is 0, "at once"), ``position`` [rad], ``velocity`` [rad/s],
        ``feedforward_torque`` [N*m]; empty arrays when the topic is not in the bag.
    external_torque : dict of ndarray
        ``time`` [s], ``torque`` [N*m]; empty when the topic is not in the bag.
    parameter_changes : list of ParameterChange
        Every ``/parameter_events`` message, in time order; in a bag of several joints as
        the joint sees them (:func:`joint_parameters`: ``knee.Kpi`` as ``Kpi``, the other
        joints' rows left out, a change left with none dropped).
    log : list of LogEntry
        ``/rosout`` lines of level WARN or worse, in time order.
    topics : dict
        Every topic in the bag to its type.
    joint_name : str or None
        The joint shown (the first of ``joint_states`` unless one was asked for).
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
        The recorder's snapshots of each node's parameters (the start values no topic has),
        as the joint sees them (like ``parameter_changes``).
    joints : tuple of str
        Every joint of the bag, in the order of ``joint_states``.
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
    joints: tuple[str, ...] = ()
    _topics: dict = field(default_factory=dict, repr=False)
    _all_changes: list | None = field(default=None, repr=False)
    _all_snapshots: list | None = field(default=None, repr=False)

    def for_joint(self, joint: str) -> 'RecordedRun':
        """The same run showing ``joint`` (a name of :attr:`joints`).

        Raises
        ------
        BagError
            If the bag has no such joint.
        """
        if joint not in self.joints:
            raise BagError(f'the bag has no joint {joint!r} (joints: '
                           f'{", ".join(self.joints) or "none"})')
        changes = self.parameter_changes if self._all_changes is None else self._all_changes
        snapshots = self.parameter_snapshots if self._all_snapshots is None \
            else self._all_snapshots
        seen = []
        for change in changes:
            values = joint_parameters(change.values, joint, self.joints)
            if values:
                seen.append(dataclasses.replace(change, values=values))
        topics = self._topics
        state = topics['controller_state'].joint(joint, dedupe=True)
        for name in _CS_BOOLS:
            state[name] = state[name] > 0.5
        return dataclasses.replace(
            self, joint_name=joint,
            joint_states=topics['joint_states'].joint(joint, dedupe=True),
            controller_state=state,
            impedance_reference=topics['impedance_reference'].joint(joint, dedupe=False),
            external_torque=topics['external_torque'].joint(joint, dedupe=True),
            parameter_changes=seen, warnings=list(self.warnings),
            parameter_snapshots=[dataclasses.replace(
                snapshot, values=joint_parameters(snapshot.values, joint, self.joints))
                for snapshot in snapshots],
            _all_changes=changes, _all_snapshots=snapshots)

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


def _concat(parts: list[np.ndarray], dtype=None) -> np.ndarray:
    if not parts:
        return np.asarray([], dtype=dtype)
    return np.concatenate(parts) if len(parts) > 1 else parts[0]


def _text(value) -> str:
    return bytes(value).decode('utf-8', errors='replace')


def _name_groups(cols: dict, count: int) -> list[tuple[tuple[str, ...], np.ndarray | None]]:
    """The distinct ``name[]`` tuples of a channel's messages and the rows that carry each
    (None: every row).

    In bulk (one layout) the names have the same lengths in every message but may still
    differ: compared column by column, vectorized; messages decoded one by one (names of
    other lengths) are grouped one by one.
    """
    columns, index = [], 0
    while f'name[{index}]' in cols:
        columns.append(cols[f'name[{index}]'])
        index += 1
    if not columns or count == 0:
        return [((), None)]
    if all(column.dtype != object for column in columns):
        if all(bool(np.all(column == column[0])) for column in columns):
            return [(tuple(_text(column[0]) for column in columns), None)]
        joined = columns[0].astype(object)
        for column in columns[1:]:
            joined = joined + b'\0' + column.astype(object)
        keys, inverse = np.unique(joined.astype(bytes), return_inverse=True)
        return [(tuple(_text(part) for part in key.split(b'\0')), np.flatnonzero(inverse == k))
                for k, key in enumerate(keys)]
    rows: dict[tuple[str, ...], list[int]] = {}
    for row in range(count):
        names = tuple(_text(column[row]) for column in columns if column[row] is not None)
        rows.setdefault(names, []).append(row)
    return [(names, np.asarray(found, dtype=np.int64)) for names, found in rows.items()]


def _matrix(column: np.ndarray, rows: np.ndarray | None, width: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """Rows of a per-joint array field as a (messages, width) float matrix, NaN past each
    message's own length, and each message's length."""
    picked = column if rows is None else column[rows]
    if picked.dtype != object:
        picked = picked.reshape(len(picked), -1)
        lengths = np.full(len(picked), picked.shape[1], dtype=np.int64)
        if picked.shape[1] >= width:
            return picked[:, :width].astype(np.float64), lengths
        padded = np.full((len(picked), width), np.nan)
        padded[:, :picked.shape[1]] = picked
        return padded, lengths
    values = np.full((len(picked), width), np.nan)
    lengths = np.zeros(len(picked), dtype=np.int64)
    for row, entry in enumerate(picked):
        entry = np.asarray(entry if entry is not None else [], dtype=np.float64).ravel()
        lengths[row] = entry.size
        values[row, :min(width, entry.size)] = entry[:width]
    return values, lengths


@dataclass
class _Group:
    """Messages of one topic that name the same joints: their stamps and per-joint arrays."""

    names: tuple[str, ...]
    times: np.ndarray
    values: dict[str, np.ndarray]      # field -> (messages, len(names))
    valid: np.ndarray | None = None    # (messages, len(names)) bool; None: all valid


class _Topic:
    """One topic's messages over its channels and files, grouped by the joints they name."""

    def __init__(self, fields: tuple[str, ...]):
        self.fields = fields
        self.groups: list[_Group] = []

    def add(self, times: np.ndarray, cols: dict, rows_names) -> None:
        for names, rows in rows_names:
            if not names:
                continue
            picked = times if rows is None else times[rows]
            self.groups.append(_Group(names, picked, {
                name: _matrix(cols[name], rows, len(names))[0] for name in self.fields}))

    @property
    def joints(self) -> list[str]:
        """The joints named, in the order they first appear."""
        return list(dict.fromkeys(name for group in self.groups for name in group.names))

    def joint(self, joint: str, dedupe: bool) -> dict[str, np.ndarray]:
        """One joint's samples as 1-D arrays sorted by time (empty ones when it has none)."""
        times, values = [], {name: [] for name in self.fields}
        for group in self.groups:
            if joint not in group.names:
                continue
            column = group.names.index(joint)
            keep = slice(None) if group.valid is None else group.valid[:, column]
            times.append(group.times[keep])
            for name in self.fields:
                values[name].append(group.values[name][keep, column])
        return _by_time(_concat(times, np.int64),
                        {name: _concat(parts, np.float64) for name, parts in values.items()},
                        dedupe)


_JS_FIELDS = ('position', 'velocity', 'effort')
_CS_FIELDS = ('reference_position', 'current_command', 'disturbance_estimate', 'kpi', 'kdi',
              'dob_enabled', 'saturated')
_CS_BOOLS = ('dob_enabled', 'saturated')
_REF_FIELDS = ('position', 'velocity', 'feedforward_torque')


def _references(ref: _Topic, times: np.ndarray, cols: dict, count: int,
                controller_joints: list[str]) -> None:
    """Add impedance_reference messages as the controller reads them (sea_msgs/
    ImpedanceReference): an empty name is the controller's joints in order; an empty velocity
    or feed-forward is 0; a message whose arrays do not match its names in length is
    dropped, as is a joint's non-finite entry."""
    for names, rows in _name_groups(cols, count):
        names = names or tuple(controller_joints)
        if not names:
            continue
        width = len(names)
        position, length = _matrix(cols['position'], rows, width)
        valid = (length == width)[:, None] & np.isfinite(position)
        values = {'position': position}
        for name in ('velocity', 'feedforward_torque'):
            array, length = _matrix(cols[name], rows, width)
            array[length == 0] = 0.0
            valid &= ((length == 0) | (length == width))[:, None] & np.isfinite(array)
            values[name] = array
        ref.groups.append(_Group(names, times if rows is None else times[rows], values, valid))


def joint_parameters(values: dict[str, Any], joint: str, joints) -> dict[str, Any]:
    """One joint's view of a node's flat parameters: the plain names (``Kpi``).

    A node of one joint has the plain names already; one of several has ``<joint>.<name>``
    for the per-joint rows (``knee.Kpi``, ``knee.plant.k``) and plain node-wide ones. The
    view holds the node-wide values and ``joint``'s rows under their plain names; the other
    joints' rows are left out.
    """
    joints = list(joints)
    if len(joints) <= 1:
        return dict(values)
    prefixes = tuple(f'{name}.' for name in joints)
    own = f'{joint}.'
    view = {name: value for name, value in values.items() if not name.startswith(prefixes)}
    view.update({name[len(own):]: value for name, value in values.items()
                 if name.startswith(own)})
    return view


#: The joint arrays (every sea_msgs message one entry per joint, named): the topics checked,
#: with the type each must have. A bag recorded before them has sea_msgs/SpringTorque,
#: geometry_msgs/WrenchStamped or the one-joint sea_msgs types (no ``name[]``).
LAYOUT_TYPES = {
    'controller_state': 'sea_msgs/msg/ControllerState',
    'impedance_reference': 'sea_msgs/msg/ImpedanceReference',
    'external_torque': 'sea_msgs/msg/JointTorque',
    'spring_torque': 'sea_msgs/msg/JointTorque',
    'motor_current_command': 'sea_msgs/msg/MotorCurrentCommand',
    'sea_plant_sim_node/ground_truth': 'sea_msgs/msg/PlantGroundTruth',
}
_BEFORE = ('the bag was recorded before the joint arrays (one joint per message); '
           'record it again with this version')


def _layout_error(topic: str, path: str, type_name: str, want: str, schema) -> str | None:
    """Why a channel has the one-joint layout of before the joint arrays, one line; None when it
    has the joint arrays."""
    if _normal_type(type_name) != want:
        return f'{topic} in {path!r} has type {type_name}, expected {want}: {_BEFORE}'
    if schema is None or schema.encoding != 'ros2msg':
        return None
    try:
        parts = schema.name.split('/')
        root = parse_definition(schema.name, schema.data.decode('utf-8'))[
            f'{parts[0]}/{parts[-1]}']
    except (DefinitionError, UnicodeDecodeError, KeyError):
        return None
    if not any(item.name == 'name' and item.kind == 'string' and item.count == -1
               for item in root):
        return (f'{topic} in {path!r} has the one-joint layout of {type_name} (no name[]): '
                f'{_BEFORE}')
    return None


def read_run(bag: BagFiles, namespace: str = '', joint: str | None = None) -> RecordedRun:
    """Read and decode the topics of a run (see the module docstring for a cut file).

    Every topic is read for every joint it names (``name[]``, entry i of each array belonging
    to ``name[i]``); the run returned shows ``joint`` (:meth:`RecordedRun.for_joint` gives
    the others).

    Parameters
    ----------
    bag : BagFiles
        From :func:`locate_bag`.
    namespace : str
        Namespace of the actuator's topics (``/left_leg``); ``''`` for none.
    joint : str, optional
        Joint to show; the first of ``joint_states`` when omitted.

    Returns
    -------
    RecordedRun

    Raises
    ------
    BagError
        If a file is empty or not MCAP, a needed topic is missing, has another type or no
        message, a message cannot be decoded, the bag was recorded before the joint arrays,
        the topics name different joints, or ``joint`` is not in the bag.
    """
    started = time.perf_counter()
    names = {key: _resolve(key, namespace) for key in TOPIC_TYPES}
    expected = {names[key]: TOPIC_TYPES[key] for key in names}
    layouts = {_resolve(key, namespace): want for key, want in LAYOUT_TYPES.items()}
    warnings = list(bag.warnings)
    js, cs, ext = _Topic(_JS_FIELDS), _Topic(_CS_FIELDS), _Topic(('torque',))
    ref = _Topic(_REF_FIELDS)
    pending_refs: list[tuple[np.ndarray, dict, int]] = []
    changes: list[ParameterChange] = []
    log: list[LogEntry] = []
    topics: dict[str, str] = {}
    snapshots: list[ParameterSnapshot] = []
    read = decoded = size_total = 0
    cut_short = False
    for path in bag.files:
        contents = read_file(path, expected)
        warnings += contents.warnings
        size_total += contents.size
        old = []
        for channel in contents.channels.values():
            type_name = contents.type_of(channel)
            topics[channel.topic] = type_name
            if channel.topic in layouts and type_name:
                problem = _layout_error(channel.topic, path, type_name, layouts[channel.topic],
                                        contents.schemas.get(channel.schema_id))
                if problem:
                    old.append(problem)
                continue
            want = expected.get(channel.topic)
            if want is not None and type_name and _normal_type(type_name) != want:
                raise BagError(f'{channel.topic} in {path!r} has type {type_name!r}, '
                               f'expected {want!r}')
        if old:
            # Another type first (the plainest to see), then the one-joint layouts.
            old.sort(key=lambda problem: (' has type ' not in problem, problem))
            raise BagError(old[0] + (f' ({len(old) - 1} more topic(s) like it)'
                                     if len(old) > 1 else ''))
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
            count = len(payloads)
            if topic == names['joint_states']:
                js.add(_stamps(cols), cols, _name_groups(cols, count))
            elif topic == names['controller_state']:
                cs.add(_stamps(cols), cols, _name_groups(cols, count))
            elif topic == names['impedance_reference']:
                stamps = _stamps(cols)
                # A stamp of 0 means "at once": the reference applies from its log time.
                applies = np.where(stamps > 0, stamps, payloads.log_times)
                pending_refs.append((applies, cols, count))
            elif topic == names['external_torque']:
                ext.add(_stamps(cols), cols, _name_groups(cols, count))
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
    if not js.groups or not cs.groups:
        topic = names['joint_states'] if not js.groups else names['controller_state']
        raise BagError(f'the bag has no {topic} message naming a joint{cut}')
    joints = js.joints
    for key, other in (('controller_state', cs), ('external_torque', ext)):
        if other.groups and set(other.joints) != set(joints):
            raise BagError(f'{names[key]} names the joints {", ".join(other.joints)} but '
                           f'{names["joint_states"]} {", ".join(joints)}: the topics must name '
                           'the same joints')
    controller_joints = cs.joints
    for applies, cols, count in pending_refs:
        _references(ref, applies, cols, count, controller_joints)
    unknown = [name for name in ref.joints if name not in joints]
    if unknown:
        warnings.append(f'{names["impedance_reference"]} names joint(s) '
                        f'{", ".join(unknown)} that no other topic has (ignored, as the '
                        'controller ignores them)')
    if joint is not None and joint not in joints:
        raise BagError(f'the bag has no joint {joint!r} (joints of {names["joint_states"]}: '
                       f'{", ".join(joints)})')
    changes.sort(key=lambda change: change.time)
    log.sort(key=lambda entry: entry.time)
    run = RecordedRun(
        joint_states={}, controller_state={}, impedance_reference={}, external_torque={},
        parameter_changes=changes, log=log, topics=topics, joint_name=None,
        cut_short=cut_short, warnings=warnings, messages_read=read, messages_decoded=decoded,
        bytes_read=size_total, seconds=0.0,
        parameter_snapshots=sorted(snapshots, key=lambda snapshot: snapshot.time),
        joints=tuple(joints), _topics={'joint_states': js, 'controller_state': cs,
                                       'impedance_reference': ref, 'external_torque': ext})
    run = run.for_joint(joint if joint is not None else joints[0])
    run.seconds = time.perf_counter() - started
    return run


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
