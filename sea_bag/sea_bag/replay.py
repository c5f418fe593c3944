"""``sea_bag replay BAG``: a recorded run's samples fed through a fresh ``sea_control_node``.

The check a controls team runs on logged data after changing the control law: the recorded
joint_states and spring_torque go, one sample at a time and as recorded (their serialized
bytes, their stamps), into a new controller process started with the parameters the bag
recorded (the recorder's snapshot, :meth:`sea_bagfile.writer.BagWriter.add_parameter_snapshot`)
and the ``-p NAME:=VALUE`` overrides on top; each sample waits for its command, as the
lockstep simulator does. The recorded references are published as the controller got them,
and the recorded parameter changes are set through the node's parameter service before the
tick they took effect at (:func:`sea_bag.replay_report.schedule_changes`). The new commands
and controller states go into a new bag beside ``report.md`` and ``report.json``
(:mod:`sea_bag.replay_report`): bit for bit identical, or where, on what and by how much
they differ, and why when the bag says. The plant does not answer the new commands: past a
first difference the replay is open-loop.

Its supervision on the wall clock (``sensor_timeout``, ``pair_timeout``) is widened
(:data:`WALL_CLOCK`, unless ``-p`` gives it): a stall of the replay is no sensor fault, and
the recorded run's faults, of its own wall clock, are named from its ``/rosout``.

The controller runs as ``ros2 run`` starts it, in its own process group (stopped by a
signal to the group), on a ROS domain of its own (:func:`free_domain`) and in a namespace of
its own (``/sea_replay_<pid>``, its ``/diagnostics`` too): a stack running beside it neither
hears it (its ``/parameter_events`` and ``/rosout`` in another run's bag, its namesake's
parameter services) nor talks to it.
"""

from __future__ import annotations

import datetime
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from sea_bagfile.columnar import ColumnarError, columns, decode_each
from sea_bagfile.cutfile import CUT_ERRORS, PARAMETER_SNAPSHOT
from sea_bagfile.layout import stamp_offset
from sea_bagfile.reader import BagError, first_line, locate_bag, read_file
from sea_bagfile.stamps import stamp_ns, stamps_ns
from sea_bagfile.writer import BagFolderError, BagWriter
from sea_ros_common.domains import DOMAIN_IDS, lock_free_domain

from .replay_report import (SIGNALS, OfflineController, ScheduledChange, TickInputs, compare,
                            report_dict, report_markdown, resolve_unconfirmed, schedule_changes,
                            schedule_references, series_from_columns)

__all__ = ['ReplayError', 'Recording', 'load_recording', 'add_arguments', 'main']

PROG = 'sea_bag replay'
CONTROLLER = 'sea_control_node'
#: The recorded topics the replay reads (relative: they take the bag's namespace).
JOINT_STATES, SPRING_TORQUE = 'joint_states', 'spring_torque'
COMMAND, STATE, REFERENCE = 'motor_current_command', 'controller_state', 'impedance_reference'
PARAMETER_EVENTS = '/parameter_events'
ROSOUT = '/rosout'
#: The supervision on the wall clock, widened in the replay unless ``-p`` gives it: the
#: replay's own stalls (a loaded machine, a parameter set) are no sensor fault, and the
#: recorded run's timeouts were of its wall clock, which no replay has (its faults are in
#: the recorded /rosout, and the report names them).
WALL_CLOCK = {'sensor_timeout': 10.0, 'pair_timeout': 1.0}
_ERROR = 40     # rcl_interfaces/msg/Log level ERROR
_TYPES = {COMMAND: 'sea_msgs/msg/MotorCurrentCommand', STATE: 'sea_msgs/msg/ControllerState'}
#: Parameters no replay passes on: rclpy's own, set per process.
_NOT_PASSED = ('qos_overrides.', 'start_type_description_service')
#: [s] the controller's executor gets for references published ahead (they are due later).
_SETTLE = 0.3


class ReplayError(ValueError):
    """A bag that cannot be replayed, or an argument that cannot be used (one line)."""


@dataclass
class _Topic:
    """One recorded topic over the bag's files: messages in file order."""

    name: str
    type_name: str = ''
    qos: list = field(default_factory=list)
    data: list = field(default_factory=list)
    stamps: list = field(default_factory=list)
    log_times: list = field(default_factory=list)
    payloads: list = field(default_factory=list)

    def add(self, payloads, contents) -> None:
        channel = payloads.channel
        self.type_name = self.type_name or contents.type_of(channel)
        if not self.qos:
            try:
                self.qos = list(yaml.safe_load(channel.metadata.get('offered_qos_profiles', '')
                                               or '[]') or [])
            except yaml.YAMLError:
                self.qos = []
        self.payloads.append(payloads)
        offset = stamp_offset(self.type_name) or 4
        self.stamps.append(stamps_ns(payloads.buffer, payloads.starts, payloads.lengths, offset))
        self.log_times.append(np.asarray(payloads.log_times, dtype=np.int64))
        self.data.extend(payloads)

    @property
    def count(self) -> int:
        return len(self.data)

    def stamp_array(self) -> np.ndarray:
        return np.concatenate(self.stamps) if self.stamps else np.zeros(0, dtype=np.int64)

    def log_array(self) -> np.ndarray:
        return np.concatenate(self.log_times) if self.log_times else np.zeros(0, np.int64)

    def columns(self) -> dict[str, np.ndarray]:
        """The messages decoded in bulk (every file's, joined)."""
        parts = []
        for payloads in self.payloads:
            try:
                parts.append(columns(payloads))
            except (ColumnarError, *CUT_ERRORS) as error:
                raise ReplayError(f'{self.name}: {first_line(error)}') from None
        if len(parts) == 1:
            return parts[0]
        return {key: np.concatenate([part[key] for part in parts]) for key in parts[0]}


@dataclass
class Recording:
    """What a replay takes from a bag.

    Attributes
    ----------
    path : str
        The bag as given.
    namespace : str
        The namespace of its topics (``/`` or ``/left_leg/``).
    topics : dict of str to _Topic
        joint_states, spring_torque, motor_current_command, controller_state,
        impedance_reference (the last two may hold no message).
    ticks : ndarray of int64, shape (samples,)
        Every sample's stamp [ns] (joint_states or spring_torque), increasing.
    joint_data, torque_data : list of bytes or None
        Each sample's first recorded message of the topic (None: the topic has none).
    start_parameters : dict
        The controller's parameters when the run started.
    parameter_source : str
        Where they come from.
    changes : list of (int, dict)
        The controller's recorded changes: log time [ns], new values.
    joints : tuple of str
        The controller's joints, in the order of its arrays.
    warnings : list of str
    errors : list of (int, str)
        The controller's recorded ``/rosout`` lines of level ERROR or worse: log time [ns],
        text (a fault that zeroed its current shows here).
    """

    path: str
    namespace: str
    topics: dict
    ticks: np.ndarray
    joint_data: list
    torque_data: list
    start_parameters: dict
    parameter_source: str
    changes: list
    joints: tuple
    warnings: list
    errors: list = field(default_factory=list)


def _names(cols: dict) -> tuple[str, ...]:
    """The ``name[]`` of the first message of decoded columns."""
    names, index = [], 0
    while f'name[{index}]' in cols:
        value = cols[f'name[{index}]'][0]
        names.append(bytes(value).decode('utf-8', 'replace') if value is not None else '')
        index += 1
    return tuple(names)


def _first_per_stamp(topic: _Topic) -> dict[int, bytes]:
    found: dict[int, bytes] = {}
    for stamp, data in zip(topic.stamp_array().tolist(), topic.data):
        if stamp >= 0 and stamp not in found:
            found[stamp] = data
    return found


def _parameter_value(value) -> Any:
    from rclpy.parameter import parameter_value_to_python
    return parameter_value_to_python(value)


def load_recording(path: str) -> Recording:
    """Read what a replay needs from the bag at ``path``.

    Raises
    ------
    BagError
        If the bag is missing, not MCAP, or cut short.
    ReplayError
        If it lacks joint_states, spring_torque or motor_current_command (a bag of another
        stack), or the controller's start parameters.
    """
    bag = locate_bag(path)
    warnings = list(bag.warnings)
    contents_list = [read_file(file) for file in bag.files]
    types: dict[str, str] = {}
    for contents in contents_list:
        if not contents.complete or contents.cut:
            raise BagError(f'{contents.path!r} was cut short or is damaged '
                           f'({contents.damage or "no footer: its recorder did not finish it"}): '
                           'a replay needs the whole run')
        types.update({ch.topic: contents.type_of(ch) for ch in contents.channels.values()})
    found = sorted(name for name, kind in types.items()
                   if name.endswith('/' + JOINT_STATES) and kind.endswith('JointState'))
    if not found:
        raise ReplayError(f'{path!r} has no {JOINT_STATES} topic (topics: '
                          f'{", ".join(sorted(types)) or "none"}): not a run of '
                          f'{CONTROLLER}')
    namespace = found[0][:-len(JOINT_STATES)]
    topics = {name: _Topic(namespace + name)
              for name in (JOINT_STATES, SPRING_TORQUE, COMMAND, STATE, REFERENCE)}
    by_name = {topic.name: topic for topic in topics.values()}
    snapshot, declared, events, errors = None, {}, [], []
    for contents in contents_list:
        for payloads in contents.payloads.values():
            topic = by_name.get(payloads.channel.topic)
            if topic is not None:
                topic.add(payloads, contents)
            elif payloads.channel.topic == PARAMETER_EVENTS:
                try:
                    messages = decode_each(payloads)
                except (ColumnarError, *CUT_ERRORS) as error:
                    raise ReplayError(f'{PARAMETER_EVENTS}: {first_line(error)}') from None
                for msg, log_time in zip(messages, payloads.log_times.tolist()):
                    if not msg.node.rstrip('/').endswith(CONTROLLER):
                        continue
                    declared.update({p.name: _parameter_value(p.value)
                                     for p in msg.new_parameters})
                    changed = {p.name: _parameter_value(p.value) for p in msg.changed_parameters}
                    if changed:
                        events.append((int(log_time), changed))
            elif payloads.channel.topic == ROSOUT:
                try:
                    messages = decode_each(payloads)
                except (ColumnarError, *CUT_ERRORS):
                    continue        # the log is an aid to the report, not needed
                errors += [(int(log_time), str(msg.msg)) for msg, log_time in
                           zip(messages, payloads.log_times.tolist())
                           if msg.level >= _ERROR and str(msg.name).endswith(CONTROLLER)]
        for record in contents.metadata:
            if record.name == PARAMETER_SNAPSHOT and snapshot is None and \
                    str(record.metadata.get('node', '')).rstrip('/').endswith(CONTROLLER):
                try:
                    snapshot = dict(json.loads(record.metadata['parameters']))
                except (KeyError, ValueError, TypeError):
                    warnings.append(f'a {PARAMETER_SNAPSHOT} record of {CONTROLLER} cannot be '
                                    'read')
    for name in (JOINT_STATES, SPRING_TORQUE, COMMAND):
        if topics[name].count == 0:
            raise ReplayError(f'{path!r} has no {topics[name].name} message (topics: '
                              f'{", ".join(sorted(types))}): not a run of {CONTROLLER}')
    if snapshot is not None:
        start, source = snapshot, f'the recorder\'s snapshot of {CONTROLLER}'
    elif declared:
        start, source = declared, f'the declarations of {CONTROLLER} in {PARAMETER_EVENTS}'
    else:
        raise ReplayError(f'{path!r} holds no parameters of {CONTROLLER} (no '
                          f'{PARAMETER_SNAPSHOT} record, no declarations in '
                          f'{PARAMETER_EVENTS}): record with sea_record')
    joint_first = _first_per_stamp(topics[JOINT_STATES])
    torque_first = _first_per_stamp(topics[SPRING_TORQUE])
    ticks = np.array(sorted(set(joint_first) | set(torque_first)), dtype=np.int64)
    events.sort(key=lambda event: event[0])
    joints = tuple(start.get('joints') or _names(topics[COMMAND].columns()))
    return Recording(path, namespace, topics, ticks,
                     [joint_first.get(stamp) for stamp in ticks.tolist()],
                     [torque_first.get(stamp) for stamp in ticks.tolist()],
                     start, source, events, joints, warnings, sorted(errors))


# -- the comparison's inputs --------------------------------------------------------------------

def _stamps(cols: dict) -> np.ndarray:
    return cols['header.stamp.sec'].astype(np.int64) * 1_000_000_000 + \
        cols['header.stamp.nanosec'].astype(np.int64)


def _matrix(column: np.ndarray) -> np.ndarray:
    if column.dtype == object:
        return np.vstack([np.asarray(row, dtype=np.float64) for row in column])
    return column.reshape(len(column), -1).astype(np.float64)


def signal_series(command_cols: dict, state_cols: dict | None) -> dict:
    """The series of :data:`sea_bag.replay_report.SIGNALS` of decoded columns."""
    joints = _names(command_cols)
    found = {'current_command': series_from_columns(_stamps(command_cols),
                                                    _matrix(command_cols['current']), joints)}
    if state_cols:
        state_joints = _names(state_cols)
        for name in SIGNALS[1:]:
            found[name] = series_from_columns(_stamps(state_cols), _matrix(state_cols[name]),
                                              state_joints)
    return found


def state_by_joint(state_cols: dict | None) -> dict:
    """Per joint, the recorded state's stamps and shown parameters (for the schedule)."""
    if not state_cols:
        return {}
    stamps = _stamps(state_cols)
    unique, first = np.unique(stamps, return_index=True)
    result = {}
    for column, joint in enumerate(_names(state_cols)):
        result[joint] = {'time': unique, **{
            name: _matrix(state_cols[name])[first, column]
            for name in ('kpi', 'kdi', 'dob_enabled', 'reference_position')}}
    return result


def reference_ticks(recording: Recording, state: dict) -> list[tuple[int, bool]]:
    """Before which tick each recorded reference goes, as the controller got it, and
    whether the recorded state confirms it
    (:func:`sea_bag.replay_report.schedule_references`)."""
    reference = recording.topics[REFERENCE]
    if not reference.count:
        return []
    cols = reference.columns()
    position = cols['position']
    rows = [(int(stamp), int(log_time), _row_names(cols, row),
             np.asarray(position[row], dtype=float))
            for row, (stamp, log_time) in enumerate(zip(reference.stamp_array().tolist(),
                                                        reference.log_array().tolist()))]
    return schedule_references(recording.ticks, rows, state, recording.joints)


def _rows(topic: _Topic) -> tuple[dict, dict[int, int]]:
    """A topic's decoded columns and the row of each stamp's first message."""
    cols = topic.columns()
    rows: dict[int, int] = {}
    for row, stamp in enumerate(topic.stamp_array().tolist()):
        rows.setdefault(stamp, row)
    return cols, rows


def _row_names(cols: dict, row: int) -> tuple[str, ...]:
    names, index = [], 0
    while f'name[{index}]' in cols:
        value = cols[f'name[{index}]'][row]
        if value is not None:
            names.append(bytes(value).decode('utf-8', 'replace'))
        index += 1
    return tuple(names)


def tick_inputs(recording: Recording, references: list[tuple[int, bool]]
                ) -> list[TickInputs] | None:
    """Each tick's recorded inputs as numbers (for the offline controller); None when a
    topic's messages have no fixed layout (then only the node replays them)."""
    topics = recording.topics
    js, js_rows = _rows(topics[JOINT_STATES])
    st, st_rows = _rows(topics[SPRING_TORQUE])
    parts = [(js, ('position', 'velocity', 'effort')), (st, ('torque',))]
    if any(cols[name].dtype == object for cols, names in parts for name in names):
        return None
    matrices = [{name: _matrix(cols[name]) for name in names} for cols, names in parts]
    inputs = [TickInputs([], None, None) for _ in recording.ticks]
    if topics[REFERENCE].count:
        # Few, and of any length (one joint's, every joint's): row by row.
        ref = topics[REFERENCE].columns()
        stamps = _stamps(ref)
        for row, (tick, _) in enumerate(references):
            if tick < len(inputs):
                inputs[tick].references.append(
                    (int(stamps[row]), _row_names(ref, row),
                     *(np.asarray(ref[name][row] if ref[name][row] is not None else [],
                                  dtype=np.float64).ravel()
                       for name in ('position', 'velocity', 'feedforward_torque'))))
    for tick, stamp in enumerate(recording.ticks.tolist()):
        row = js_rows.get(stamp)
        if row is not None:
            inputs[tick].joint_state = (_row_names(js, row),
                                        *(matrices[0][name][row] for name in parts[0][1]))
        row = st_rows.get(stamp)
        if row is not None:
            inputs[tick].spring_torque = (_row_names(st, row), matrices[1]['torque'][row])
    return inputs


# -- the controller process and the client ------------------------------------------------------

def _executable() -> str:
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = get_package_prefix(CONTROLLER)
    except PackageNotFoundError:
        raise ReplayError(f'package {CONTROLLER} is not installed (source the workspace)') \
            from None
    path = os.path.join(prefix, 'lib', CONTROLLER, CONTROLLER)
    if not os.access(path, os.X_OK):
        raise ReplayError(f'no executable {path!r}')
    return path


def _overrides(texts) -> list[tuple[str, str]]:
    pairs = []
    for text in texts:
        name, sep, value = text.partition(':=')
        if not sep or not name or any(c.isspace() for c in name):
            raise ReplayError(f'-p {text!r} is not NAME:=VALUE (as ros2 run takes it)')
        pairs.append((name, value))
    return pairs


def _parameter_file(path: str, values: dict) -> None:
    passed = {name: value for name, value in values.items()
              if not name.startswith(_NOT_PASSED) and value is not None
              and not (isinstance(value, list) and not value)}
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump({'/**': {'ros__parameters': passed}}, stream, sort_keys=True)


def _qos(profiles, default):
    """The recorded offer's reliability and durability over ``default``'s history."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    if not profiles or not isinstance(profiles[0], dict):
        return default
    offer = profiles[0]
    reliability = {'reliable': ReliabilityPolicy.RELIABLE,
                   'best_effort': ReliabilityPolicy.BEST_EFFORT}.get(
        offer.get('reliability'), default.reliability)
    durability = {'volatile': DurabilityPolicy.VOLATILE,
                  'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}.get(
        offer.get('durability'), default.durability)
    depth = int(offer.get('depth') or 0) or default.depth
    return QoSProfile(history=default.history, depth=depth, reliability=reliability,
                      durability=durability)


def free_domain():
    """A ROS domain id no other replay or test run holds, and the held lock (keep it open):
    :func:`sea_ros_common.domains.lock_free_domain`.

    Raises
    ------
    ReplayError
        If every id is held.
    """
    held = lock_free_domain()
    if held is None:
        raise ReplayError(f'every ROS domain id {DOMAIN_IDS[0]}..{DOMAIN_IDS[-1]} is held '
                          '(--domain-id picks one)')
    return held


class _Controller:
    """The fresh ``sea_control_node``, a process leading its own group."""

    def __init__(self, command: list[str], folder: str, domain: int):
        self.stdout = open(os.path.join(folder, 'controller.stdout'), 'wb')
        self.stderr_path = os.path.join(folder, 'controller.stderr')
        self.stderr = open(self.stderr_path, 'wb')
        self.process = subprocess.Popen(command, stdout=self.stdout, stderr=self.stderr,
                                        stdin=subprocess.DEVNULL, process_group=0,
                                        env={**os.environ, 'ROS_DOMAIN_ID': str(domain)})

    def running(self) -> bool:
        return self.process.poll() is None

    def last_error(self) -> str:
        with open(self.stderr_path, 'rb') as stream:
            lines = [line for line in stream.read().decode(errors='replace').splitlines()
                     if line.strip()]
        return lines[-1].strip() if lines else f'exit code {self.process.returncode}'

    def stop(self, timeout: float = 15.0) -> int:
        if self.process.poll() is None:
            try:
                os.killpg(self.process.pid, signal.SIGINT)
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
            except ProcessLookupError:
                self.process.wait()
        self.stdout.close()
        self.stderr.close()
        return self.process.returncode


class _Failed(RuntimeError):
    """The replay could not go on (exit 1), or the controller refused to start (exit 2)."""

    def __init__(self, text: str, code: int = 1):
        super().__init__(text)
        self.code = code


def _drive(recording: Recording, schedule: list[ScheduledChange], references: list,
           namespace: str, domain: int, controller: _Controller, timeout: float, log) -> dict:
    """Feed every sample and collect the answers: ``commands`` and ``states`` by stamp,
    ``refused`` (one line each) and ``answered``."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from sea_msgs.msg import ControllerState, ImpedanceReference, JointTorque, \
        MotorCurrentCommand
    from sea_ros_common import interfaces as io

    topics = recording.topics
    context = rclpy.Context()
    rclpy.init(args=[], context=context, domain_id=domain)
    node = Node('sea_bag_replay', namespace=namespace, context=context,
                start_parameter_services=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    commands: dict[int, bytes] = {}
    states: dict[int, bytes] = {}
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)

    def keeper(found: dict):
        def on_message(data: bytes) -> None:
            stamp = stamp_ns(data, 4)       # header.stamp: just after the CDR header
            if stamp is not None:
                found.setdefault(stamp, data)
        return on_message

    try:
        joint_pub = node.create_publisher(JointState, JOINT_STATES,
                                          _qos(topics[JOINT_STATES].qos, io.LOOP_QOS))
        torque_pub = node.create_publisher(JointTorque, SPRING_TORQUE,
                                           _qos(topics[SPRING_TORQUE].qos, io.LOOP_QOS))
        reference_pub = node.create_publisher(ImpedanceReference, REFERENCE,
                                              _qos(topics[REFERENCE].qos, io.REFERENCE_QOS))
        command_sub = node.create_subscription(MotorCurrentCommand, COMMAND, keeper(commands),
                                               keep_all, raw=True)
        state_sub = node.create_subscription(ControllerState, STATE, keeper(states), keep_all,
                                             raw=True)

        def wait(condition, what: str, limit: float) -> None:
            deadline = time.monotonic() + limit
            while not condition():
                if not controller.running():
                    raise _Failed(f'{CONTROLLER} ended while {what}: '
                                  f'{controller.last_error()}', 2)
                if time.monotonic() > deadline:
                    raise _Failed(f'timed out after {limit:g} s {what}')
                executor.spin_once(timeout_sec=0.01)

        wait(lambda: (joint_pub.get_subscription_count() and torque_pub.get_subscription_count()
                      and reference_pub.get_subscription_count()
                      and command_sub.get_publisher_count() and state_sub.get_publisher_count()),
             f'waiting for {CONTROLLER} to match the replay\'s topics', max(timeout, 30.0))
        parameters = None
        if schedule:
            parameters = AsyncParameterClient(node, f'{namespace}/{CONTROLLER}')
            wait(lambda: parameters.services_are_ready(), 'waiting for its parameter services',
                 max(timeout, 30.0))
            # The request side shows first; an answered call shows the response side matched.
            future = parameters.list_parameters()
            executor.spin_until_future_complete(future, timeout_sec=max(timeout, 30.0))

        reference_at: dict[int, list[bytes]] = {}
        for (tick, _), data in zip(references, topics[REFERENCE].data):
            reference_at.setdefault(tick, []).append(data)
        changes_at: dict[int, list[ScheduledChange]] = {}
        for change in schedule:
            if change.applied:
                changes_at.setdefault(change.tick, []).append(change)
        refused = []
        total = len(recording.ticks)
        started = time.monotonic()
        for tick, stamp in enumerate(recording.ticks.tolist()):
            if tick in reference_at:
                for data in reference_at[tick]:
                    reference_pub.publish(data)
                reference_pub.wait_for_all_acked(Duration(seconds=timeout))
                settle = time.monotonic() + _SETTLE
                while time.monotonic() < settle:
                    executor.spin_once(timeout_sec=0.01)
            for change in changes_at.get(tick, ()):
                future = parameters.set_parameters(
                    [Parameter(name, value=value) for name, value in change.values.items()])
                executor.spin_until_future_complete(future, timeout_sec=timeout)
                if not future.done():
                    raise _Failed(f'{CONTROLLER} did not answer set_parameters '
                                  f'{change.values} within {timeout:g} s')
                for name, result in zip(change.values, future.result().results):
                    if not result.successful:
                        refused.append(f'{name} = {change.values[name]!r} at tick {tick} was '
                                       f'refused by the replay\'s controller: {result.reason}')
            joint, torque = recording.joint_data[tick], recording.torque_data[tick]
            if joint is not None:
                joint_pub.publish(joint)
            if torque is not None:
                torque_pub.publish(torque)
            deadline = time.monotonic() + timeout
            while stamp not in commands:
                if time.monotonic() > deadline or not controller.running():
                    raise _Failed(f'{CONTROLLER} did not answer the sample of tick {tick} '
                                  f'(t = {stamp * 1e-9:.4f} s) within {timeout:g} s'
                                  + ('' if controller.running()
                                     else f': it ended ({controller.last_error()})'))
                executor.spin_once(timeout_sec=timeout)
            if log is not None and total >= 10 and (tick + 1) % max(total // 10, 1) == 0:
                rate = (tick + 1) / max(time.monotonic() - started, 1e-9)
                log(f'  {100 * (tick + 1) // total:3d} % ({tick + 1} of {total} samples, '
                    f'{rate:.0f} samples/s)')
        # The last states may come after their commands.
        deadline = time.monotonic() + 2.0
        while len(states) < len(commands) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        return {'commands': commands, 'states': states, 'refused': refused,
                'answered': sum(1 for stamp in recording.ticks.tolist() if stamp in commands)}
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


# -- the new bag and the report -----------------------------------------------------------------

def _write_bag(writer: BagWriter, recording: Recording, answers: dict, node: str,
               values: dict) -> None:
    from sea_bagfile.bagformat import qos_dict
    from sea_bagfile.definitions import message_definition, type_hash
    from sea_ros_common import interfaces as io

    ticks = recording.ticks
    writer.add_parameter_snapshot(node, int(ticks[0]) if len(ticks) else 0, values)
    for key, found in ((COMMAND, answers['commands']), (STATE, answers['states'])):
        topic = recording.topics[key]
        type_name = topic.type_name or _TYPES[key]
        writer.add_topic(topic.name, message_definition(type_name), [qos_dict(io.LOOP_QOS)],
                         type_hash(type_name))
        for sequence, stamp in enumerate(sorted(found), 1):
            writer.write(topic.name, stamp, stamp, found[stamp], sequence)
    writer.close()


def _read_back(folder: str, recording: Recording) -> tuple[dict, dict | None]:
    wanted = [recording.topics[COMMAND].name, recording.topics[STATE].name]
    back = {name: _Topic(name) for name in wanted}
    for file in locate_bag(folder).files:
        contents = read_file(file, wanted)
        for payloads in contents.payloads.values():
            back[payloads.channel.topic].add(payloads, contents)
    state = back[wanted[1]]
    return back[wanted[0]].columns(), (state.columns() if state.count else None)


def _replay_errors(folder: str) -> list[str]:
    """The replay's controller's lines of level ERROR or worse (its stderr)."""
    try:
        with open(os.path.join(folder, 'controller.stderr'), 'rb') as stream:
            text = stream.read().decode(errors='replace')
    except OSError:
        return []
    return [line.strip() for line in text.splitlines() if line.startswith(('[ERROR]',
                                                                           '[FATAL]'))]


def _reasons(recording: Recording, diffs, schedule, overrides, refused, recorded_state,
             replayed_state, replay_errors=(), references=()) -> list[str]:
    """Why the commands differ, most telling first (empty when nothing explains it)."""
    reasons = list(refused)
    reasons += [f'the replay\'s controller reported: {line}' for line in replay_errors]
    if overrides:
        reasons.append('the replay ran with other parameters than the recorded ones: '
                       + ', '.join(f'-p {name}:={value}' for name, value in overrides))
    differing = [d for d in diffs if d.differing]
    if not differing:
        return reasons
    first = min(d.first_tick for d in differing)
    stamp = int(recording.ticks[first])
    if recorded_state is not None and replayed_state is not None:
        a, b = (np.flatnonzero(_stamps(cols) == stamp) for cols in (recorded_state,
                                                                    replayed_state))
        if a.size and b.size:
            for name in ('position', 'velocity', 'spring_torque', 'reference_position'):
                old = _matrix(recorded_state[name])[a[0]]
                new = _matrix(replayed_state[name])[b[0]]
                if old.tobytes() != new.tobytes():
                    reasons.append(
                        f'at tick {first} the recorded controller ran on another {name} '
                        f'({old.tolist()}) than the replay fed ({new.tolist()}): '
                        + ('a reference that came at another tick' if name.startswith('ref')
                           else 'a pair miss (a half ticked alone) or a held invalid sample '
                                'in the recorded run'))
                    break
    for log_time, text in recording.errors:
        if log_time <= stamp + 10_000_000:
            reasons.append(f'the recorded controller reported at t = {log_time * 1e-9:.4f} s: '
                           f'{text}')
            break
    late = sorted({tick for tick, confirmed in references if not confirmed})
    for tick in late:
        if abs(tick - first) <= 3:
            reasons.append(f'a reference due on arrival went before tick {tick} from its log '
                           'time, and controller_state does not show when the recorded '
                           'controller took it')
    for change in schedule:
        if not change.confirmed and abs(change.tick - first) <= 3:
            reasons.append(f'the change {change.values} is not shown by controller_state: '
                           f'applied before tick {change.tick} from its log time '
                           f'({change.log_time * 1e-9:.4f} s), it may have taken effect a tick '
                           'earlier or later in the recorded run')
    if not reasons:
        reasons.append('nothing in the bag explains it (the controller is deterministic given '
                       'its inputs: worth a look)')
    return reasons


def add_arguments(parser) -> None:
    """The arguments of ``sea_bag replay``."""
    parser.add_argument('bag', help='bag folder (or its metadata.yaml, or an .mcap file) of a '
                        'run recorded with sea_record')
    parser.add_argument('-o', '--output', default=None,
                        help='folder to create for the new bag (the commands and controller '
                        'states of the replay), report.md and report.json; it must not exist '
                        '(default: replay_YYYY_MM_DD-HH_MM_SS in the working folder)')
    parser.add_argument('-p', dest='parameters', action='append', default=[],
                        metavar='NAME:=VALUE',
                        help='a controller parameter over the recorded ones, as ros2 run '
                        'takes it (-p Kpi:=300.0); may repeat')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain of the replay (default: a free one, held while it '
                        'runs, so that no other run hears it)')
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='seconds to wait for each command (default: %(default)s)')


def _error(text: str) -> int:
    print(f'{PROG}: error: {text}', file=sys.stderr)
    return 2


def main(args) -> int:
    """Run ``sea_bag replay``: 0 once the report is written (whatever it says), 1 if the
    replay could not finish, 2 for bad input (one line on stderr)."""
    started = time.monotonic()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if not args.timeout > 0.0:
        return _error(f'--timeout {args.timeout} must be > 0 s')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        return _error(f'--domain-id {args.domain_id} must be in [0, 232]')
    try:
        overrides = _overrides(args.parameters)
        recording = load_recording(args.bag)
        executable = _executable()
    except (BagError, ReplayError) as error:
        return _error(str(error))
    if len(recording.ticks) == 0:
        return _error(f'{args.bag!r} has no sample with a stamp')
    topics = recording.topics
    try:
        recorded_commands = topics[COMMAND].columns()
        recorded_state = topics[STATE].columns() if topics[STATE].count else None
        recorded = signal_series(recorded_commands, recorded_state)
    except (ReplayError, KeyError) as error:
        return _error(f'{args.bag!r}: {error}')
    state = state_by_joint(recorded_state)
    schedule = schedule_changes(recording.ticks, recording.changes, state, recording.joints)
    try:
        references = reference_ticks(recording, state)
    except (ReplayError, KeyError, ValueError) as error:
        return _error(f'{recording.topics[REFERENCE].name}: {error}')
    if not all(change.confirmed for change in schedule):
        # A change controller_state cannot show: its tick from the recorded commands.
        try:
            inputs = tick_inputs(recording, references)
            if inputs is not None:
                schedule = resolve_unconfirmed(
                    OfflineController(recording.joints, recording.start_parameters),
                    recording.ticks, inputs, schedule, recorded['current_command'])
        except (ValueError, KeyError, TypeError) as error:
            print(f'{PROG}: warning: the ticks of the changes controller_state cannot show '
                  f'stay at their log times ({first_line(error)})', file=sys.stderr)
    output = args.output or datetime.datetime.now().strftime('replay_%Y_%m_%d-%H_%M_%S')
    try:
        writer = BagWriter(output)
    except BagFolderError as error:
        return _error(f'-o {output!r}: {error}')
    except OSError as error:
        return _error(f'-o {output!r}: {error.strerror}')
    namespace = f'/sea_replay_{os.getpid()}'
    domain, held = args.domain_id, None
    if domain is None:
        try:
            domain, held = free_domain()
        except ReplayError as error:
            writer.close()
            return _error(str(error))
    parameter_file = os.path.join(output, 'parameters.yaml')
    _parameter_file(parameter_file, recording.start_parameters)
    command = [executable, '--ros-args', '-r', f'__ns:={namespace}',
               '-r', f'/diagnostics:={namespace}/diagnostics', '--params-file', parameter_file]
    given = {name for name, _ in overrides}
    for name, value in WALL_CLOCK.items():
        if name not in given:
            command += ['-p', f'{name}:={value}']
    for name, value in overrides:
        command += ['-p', f'{name}:={value}']
    print(f'{PROG}: {len(recording.ticks)} samples of {args.bag} through a fresh {CONTROLLER} '
          f'({recording.parameter_source}'
          + (', ' + ' '.join(f'-p {n}:={v}' for n, v in overrides) if overrides else '')
          + f'; {len(schedule)} recorded parameter change(s); ROS domain {domain})', flush=True)
    for warning in recording.warnings:
        print(f'{PROG}: warning: {warning}', file=sys.stderr)
    controller = _Controller(command, output, domain)
    code = 0
    try:
        answers = _drive(recording, schedule, references, namespace, domain, controller,
                         args.timeout,
                         lambda text: print(text, flush=True))
    except _Failed as failure:
        code = failure.code
        print(f'{PROG}: error: {failure}', file=sys.stderr)
    except KeyboardInterrupt:
        code = 130
    finally:
        exit_code = controller.stop()
        if held is not None:
            held.close()
        if code:
            writer.close()
    if code:
        return code
    values = {**recording.start_parameters,
              **{name: value for name, value in WALL_CLOCK.items() if name not in given},
              **{name: yaml.safe_load(value) for name, value in overrides}}
    _write_bag(writer, recording, answers, f'{namespace}/{CONTROLLER}', values)
    replay_commands, replay_state = _read_back(output, recording)
    replayed = signal_series(replay_commands, replay_state)
    diffs = []
    for name in SIGNALS:
        if name in recorded and name in replayed:
            diffs += compare(recorded[name], replayed[name], name, recording.ticks)
    reasons = _reasons(recording, diffs, schedule, overrides, answers['refused'],
                       recorded_state, replay_state, _replay_errors(output), references)
    if exit_code not in (0, None):
        reasons.append(f'the replay\'s {CONTROLLER} exited with {exit_code} when stopped')
    report = report_dict(args.bag, output, diffs, recording.ticks, answers['answered'],
                         schedule, [f'{n}:={v}' for n, v in overrides],
                         reasons if any(d.differing for d in diffs) or answers['refused']
                         or overrides else [],
                         time.monotonic() - started,
                         {'parameters': recording.parameter_source,
                          'references': [{'tick': tick, 'confirmed': confirmed}
                                         for tick, confirmed in references],
                          'wall_clock_supervision': {name: value for name, value in
                                                     WALL_CLOCK.items() if name not in given}})
    with open(os.path.join(output, 'report.json'), 'w', encoding='utf-8') as stream:
        json.dump(report, stream, indent=2)
    with open(os.path.join(output, 'report.md'), 'w', encoding='utf-8') as stream:
        stream.write(report_markdown(report))
    print(report['verdict'])
    print(f'{PROG}: new bag and report in {output}')
    return 0
