"""Open a recorded run and decode the topics the analysis needs into numpy arrays, without ROS.

A bag is a rosbag2 folder (``metadata.yaml`` and the ``.mcap`` files it lists, as ``sea_record``
and ``ros2 bag record`` write them) or a bare ``.mcap`` file. Messages are decoded with
``mcap_ros2``'s :class:`~mcap_ros2.decoder.DecoderFactory` from the schemas stored in the file,
so no message package and no rclpy are needed.

How a file is read:

- A complete file (it ends with the MCAP magic) goes through ``mcap.reader.make_reader``, the
  seeking reader, which needs the summary and the footer.
- A file a crash cut short (``kill -9`` of the recorder: no summary, no footer, the last chunk
  half written) is read record after record (``sea_bag.cutfile``, mcap's ``StreamReader``). The
  seeking reader cannot do it: in mcap 1.6 ``iter_messages`` first reads the footer from the
  file's last bytes and raises (``RecordLengthLimitExceeded`` or ``InvalidMagic``: the bytes
  there are the middle of a chunk) before the first message; the non-seeking reader sorts by
  log time by default, so it buffers every message and raises ``EndOfFile`` at the cut without
  handing one over. The sequential read keeps every chunk that is complete (all its bytes, and
  its CRC when it has one) and stops at the first incomplete record; the run is analysed as far
  as it goes, and a warning says so.

Time series follow one convention: 1-D arrays sorted by time, SI units, times in seconds of
the recorded clock (sim time in a lockstep run).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import numpy as np
import yaml
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap_ros2.decoder import DecoderFactory

from sea_bag.cutfile import CUT_ERRORS as _CUT, PARAMETER_SNAPSHOT, CompleteRecords

__all__ = ['BagError', 'BagFiles', 'ParameterChange', 'ParameterSnapshot', 'LogEntry',
           'RecordedRun', 'MAGIC',
           'TOPIC_TYPES', 'REQUIRED', 'locate_bag', 'read_run']

#: The 8 bytes an MCAP file starts and ends with.
MAGIC = b'\x89MCAP0\r\n'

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


class BagError(ValueError):
    """The bag cannot be analysed: missing, not a bag, not MCAP, or without the needed topics.

    The message is one line that names the path or the topic.
    """


@dataclass(frozen=True)
class BagFiles:
    """Where a bag's data is.

    Attributes
    ----------
    folder : str or None
        The bag folder (None for a bare .mcap outside a bag folder).
    files : list of str
        The .mcap files, in recording order.
    metadata : dict or None
        ``rosbag2_bagfile_information`` of ``metadata.yaml``; None when there is none.
    warnings : list of str
        One line each, e.g. a folder without metadata.yaml (the recorder did not close it).
    """

    folder: str | None
    files: list[str]
    metadata: dict | None
    warnings: list[str] = field(default_factory=list)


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


# -- locating the files ------------------------------------------------------------------------

def _load_metadata(path: str) -> dict:
    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except OSError as error:
        raise BagError(f'{path!r} cannot be read: {error.strerror}') from None
    except yaml.YAMLError as error:
        first = str(error).splitlines()[0] if str(error) else 'invalid YAML'
        raise BagError(f'{path!r} is not valid YAML: {first}') from None
    info = document.get('rosbag2_bagfile_information') if isinstance(document, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{path!r} has no "rosbag2_bagfile_information" map: not a rosbag2 '
                       'metadata file')
    storage = info.get('storage_identifier', 'mcap')
    if storage != 'mcap':
        raise BagError(f'{path!r}: storage {storage!r} is not supported (only mcap)')
    return info


def locate_bag(path: str) -> BagFiles:
    """Find the .mcap files of a bag folder, of its ``metadata.yaml``, or a bare .mcap file.

    Parameters
    ----------
    path : str
        Bag folder, its ``metadata.yaml``, or an .mcap file.

    Returns
    -------
    BagFiles

    Raises
    ------
    BagError
        If the path does not exist, the folder holds neither metadata.yaml nor an .mcap
        file, metadata.yaml is unreadable, or a file it lists is missing.
    """
    if not os.path.lexists(path):
        raise BagError(f'{path!r} does not exist (expected a bag folder or an .mcap file)')
    if os.path.isfile(path) and os.path.basename(path) == 'metadata.yaml':
        path = os.path.dirname(os.path.abspath(path))
    if os.path.isfile(path):
        folder = os.path.dirname(os.path.abspath(path))
        in_bag = os.path.isfile(os.path.join(folder, 'metadata.yaml'))
        return BagFiles(folder if in_bag else None, [os.path.abspath(path)], None)
    if not os.path.isdir(path):
        raise BagError(f'{path!r} is neither a folder nor a file')
    folder = os.path.abspath(path)
    meta_path = os.path.join(folder, 'metadata.yaml')
    try:
        mcaps = sorted(name for name in os.listdir(folder) if name.endswith('.mcap'))
    except OSError as error:
        raise BagError(f'{path!r} cannot be listed: {error.strerror}') from None
    if os.path.isfile(meta_path):
        info = _load_metadata(meta_path)
        listed = info.get('relative_file_paths') or \
            [entry.get('path') for entry in info.get('files') or [] if isinstance(entry, dict)]
        if not listed:
            raise BagError(f'{meta_path!r} lists no files (relative_file_paths is empty)')
        files = []
        for name in listed:
            file_path = os.path.join(folder, str(name))
            if not os.path.isfile(file_path):
                raise BagError(f'{meta_path!r} lists {name!r}, which is not in {path!r}')
            files.append(file_path)
        return BagFiles(folder, files, info)
    if not mcaps:
        raise BagError(f'{path!r} holds neither metadata.yaml nor an .mcap file: '
                       'not a bag folder')
    return BagFiles(folder, [os.path.join(folder, name) for name in mcaps], None,
                    [f'{path!r} has no metadata.yaml (the recorder did not close the bag): '
                     f'reading {", ".join(mcaps)}'])


def _check_mcap(path: str) -> tuple[int, bool]:
    """Size [bytes] of an MCAP file and whether it is complete (ends with the magic)."""
    try:
        size = os.path.getsize(path)
        with open(path, 'rb') as handle:
            head = handle.read(len(MAGIC))
            if size >= 2 * len(MAGIC):
                handle.seek(-len(MAGIC), os.SEEK_END)
            tail = handle.read(len(MAGIC))
    except OSError as error:
        raise BagError(f'{path!r} cannot be read: {error.strerror}') from None
    if size == 0:
        raise BagError(f'{path!r} is empty (0 bytes)')
    if head != MAGIC:
        raise BagError(f'{path!r} is not an MCAP file (it does not start with the MCAP '
                       'magic bytes)')
    return size, size >= 2 * len(MAGIC) and tail == MAGIC


# -- reading the messages ----------------------------------------------------------------------

class _Tally:
    """One file's read: messages past and decoded, channels seen, whether it was cut.

    ``expected`` maps topic names to the type the analysis decodes them as; a channel of one of
    them with another type raises :class:`BagError` before any of its messages is decoded.
    """

    def __init__(self, path: str, expected: dict[str, str]):
        self.path = path
        self.expected = expected
        self.topics: dict[str, str] = {}
        self.read = 0
        self.decoded = 0
        self.cut = False
        self.last_log_time = None
        self.snapshots: list[ParameterSnapshot] = []

    def metadata(self, name: str, values: dict) -> None:
        """Keep a recorder's parameter snapshot (an MCAP Metadata record); others are left."""
        if name != PARAMETER_SNAPSHOT:
            return
        try:
            parameters = json.loads(values['parameters'])
            snapshot = ParameterSnapshot(str(values['node']), int(values['time_ns']) * 1e-9,
                                         dict(parameters))
        except (KeyError, ValueError, TypeError):
            return
        self.snapshots.append(snapshot)

    def channel(self, topic: str, type_name: str) -> None:
        self.topics[topic] = type_name
        want = self.expected.get(topic)
        if want is not None and type_name and _normal_type(type_name) != want:
            raise BagError(f'{topic} in {self.path!r} has type {type_name!r}, '
                           f'expected {want!r}')


def _sequential(handle, wanted: set[str], tally: _Tally) -> Iterator[tuple]:
    """(channel, message, decoded) of ``wanted`` topics, record after record, up to a cut."""
    factory = DecoderFactory()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, Callable] = {}
    records = CompleteRecords(handle)
    for item in records:
        if isinstance(item, Message):
            tally.read += 1
            tally.last_log_time = item.log_time
            channel = channels.get(item.channel_id)
            if channel is None or channel.topic not in wanted:
                continue
            decoder = decoders.get(item.channel_id)
            if decoder is None:
                decoder = factory.decoder_for(channel.message_encoding,
                                              schemas.get(channel.schema_id))
                if decoder is None:
                    raise BagError(f'{channel.topic}: cannot decode its messages '
                                   f'(encoding {channel.message_encoding!r}, no ros2msg '
                                   'schema)')
                decoders[item.channel_id] = decoder
            yield channel, item, decoder(item.data)
        elif isinstance(item, Schema):
            schemas[item.id] = item
        elif isinstance(item, Channel):
            channels[item.id] = item
            schema = schemas.get(item.schema_id)
            tally.channel(item.topic, schema.name if schema else '')
        elif isinstance(item, Metadata):
            tally.metadata(item.name, item.metadata)
    tally.cut = records.cut


def _seeking(reader, summary, wanted: set[str], tally: _Tally) -> Iterator[tuple]:
    """(channel, message, decoded) of ``wanted`` topics through the summary (complete file)."""
    tally.read = summary.statistics.message_count if summary.statistics else 0
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        tally.channel(channel.topic, schema.name if schema else '')
    for record in reader.iter_metadata():
        tally.metadata(record.name, record.metadata)
    topics = [topic for topic in tally.topics if topic in wanted]
    if not topics:
        return
    for _, channel, message, decoded in reader.iter_decoded_messages(
            topics=topics, log_time_order=False):
        tally.last_log_time = message.log_time
        yield channel, message, decoded


def _messages(handle, complete: bool, wanted: set[str], tally: _Tally,
              warnings: list[str]) -> Iterator[tuple]:
    """The seeking read for a complete file whose summary reads, else the sequential one."""
    if complete:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        try:
            summary = reader.get_summary()
        except _CUT as error:
            summary = None
            warnings.append(f'{tally.path!r}: its summary cannot be read ({_first_line(error)}); '
                            'read record after record')
        if summary is not None and summary.chunk_indexes:
            return _seeking(reader, summary, wanted, tally)
        handle.seek(0)
    return _sequential(handle, wanted, tally)


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return f'{type(error).__name__}: {text.splitlines()[0]}' if text else type(error).__name__


def _normal_type(name: str) -> str:
    parts = name.split('/')
    return f'{parts[0]}/msg/{parts[-1]}' if len(parts) in (2, 3) else name


def _resolve(topic: str, namespace: str) -> str:
    if topic.startswith('/'):
        return topic
    return '/'.join(['', *[p for p in namespace.split('/') if p], topic])


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _parameter_value(value) -> Any:
    """The Python value of an rcl_interfaces/ParameterValue (None when not set)."""
    return {1: lambda v: bool(v.bool_value), 2: lambda v: int(v.integer_value),
            3: lambda v: float(v.double_value), 4: lambda v: str(v.string_value),
            5: lambda v: bytes(v.byte_array_value), 6: lambda v: list(v.bool_array_value),
            7: lambda v: list(v.integer_array_value), 8: lambda v: list(v.double_array_value),
            9: lambda v: list(v.string_array_value)}.get(int(value.type), lambda v: None)(value)


def _by_time(times_ns: list[int], columns: dict[str, list], dedupe: bool) -> dict[str, np.ndarray]:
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
    wanted = set(names.values())
    warnings = list(bag.warnings)
    js_t, js_cols = [], {'position': [], 'velocity': [], 'effort': []}
    cs_t = []
    cs_fields = ('reference_position', 'current_command', 'disturbance_estimate', 'kpi', 'kdi',
                 'dob_enabled', 'saturated')
    cs_cols = {name: [] for name in cs_fields}
    ref_t, ref_cols = [], {'position': [], 'velocity': [], 'feedforward_torque': []}
    ext_t, ext_cols = [], {'torque': []}
    changes: list[ParameterChange] = []
    log: list[LogEntry] = []
    topics: dict[str, str] = {}
    snapshots: list[ParameterSnapshot] = []
    joint_index, joint_name = None, joint
    read = decoded = size_total = 0
    cut_short = False
    for path in bag.files:
        size, complete = _check_mcap(path)
        size_total += size
        with open(path, 'rb') as handle:
            tally = _Tally(path, {names[key]: TOPIC_TYPES[key] for key in names})
            stream = _messages(handle, complete, wanted, tally, warnings)
            try:
                for channel, message, msg in stream:
                    tally.decoded += 1
                    topic = channel.topic
                    if topic == names['joint_states']:
                        if joint_index is None:
                            joint_index = 0
                            if joint is not None:
                                if joint not in msg.name:
                                    raise BagError(f'{topic} has no joint {joint!r} (joints: '
                                                   f'{", ".join(msg.name) or "none"})')
                                joint_index = list(msg.name).index(joint)
                            elif msg.name:
                                joint_name = msg.name[0]
                        js_t.append(_ns(msg.header.stamp))
                        for name in ('position', 'velocity', 'effort'):
                            values = getattr(msg, name)
                            js_cols[name].append(values[joint_index]
                                                 if len(values) > joint_index else np.nan)
                    elif topic == names['controller_state']:
                        cs_t.append(_ns(msg.header.stamp))
                        for name in cs_fields:
                            cs_cols[name].append(getattr(msg, name))
                    elif topic == names['impedance_reference']:
                        stamp = _ns(msg.header.stamp)
                        ref_t.append(stamp if stamp > 0 else message.log_time)
                        ref_cols['position'].append(msg.position)
                        ref_cols['velocity'].append(msg.velocity)
                        ref_cols['feedforward_torque'].append(msg.feedforward_torque)
                    elif topic == names['external_torque']:
                        ext_t.append(_ns(msg.header.stamp))
                        ext_cols['torque'].append(msg.wrench.torque.z)
                    elif topic == names['/parameter_events']:
                        when = message.log_time * 1e-9
                        for group, declared in ((msg.new_parameters, True),
                                                (msg.changed_parameters, False)):
                            values = {p.name: _parameter_value(p.value) for p in group}
                            if values:
                                changes.append(ParameterChange(when, msg.node, values,
                                                               declared))
                    elif topic == names['/rosout'] and msg.level >= _WARN:
                        log.append(LogEntry(message.log_time * 1e-9, int(msg.level),
                                            msg.name, msg.msg))
            except BagError:
                raise
            except _CUT as error:
                # A complete file damaged inside (the cut file's reader stops quietly): keep
                # what was read before the damage, and say so.
                tally.cut = True
                warnings.append(f'{path!r} is damaged ({_first_line(error)}); analysed the '
                                'messages before the damage')
            topics.update(tally.topics)
            snapshots += tally.snapshots
            read += tally.read
            decoded += tally.decoded
            if not complete:
                until = ('' if tally.last_log_time is None
                         else f', up to t = {tally.last_log_time * 1e-9:.4f} s')
                warnings.append(f'{path!r} was cut short (no footer: the recorder did not '
                                f'finish it); analysed the {tally.read} messages of its complete '
                                f'chunks{until}')
            cut_short = cut_short or tally.cut or not complete
    cut = ' in its complete chunks (the file was cut short)' if cut_short else ''
    for key in REQUIRED:
        topic = names[key]
        if topic not in topics:
            present = ', '.join(sorted(topics)) or 'none'
            raise BagError(f'the bag has no topic {topic}{cut} (topics: {present})')
    if not js_t or not cs_t:
        topic = names['joint_states'] if not js_t else names['controller_state']
        raise BagError(f'the bag has no {topic} message{cut}')
    changes.sort(key=lambda change: change.time)
    log.sort(key=lambda entry: entry.time)
    return RecordedRun(
        joint_states=_by_time(js_t, js_cols, dedupe=True),
        controller_state=_by_time(cs_t, cs_cols, dedupe=True),
        impedance_reference=_by_time(ref_t, ref_cols, dedupe=False),
        external_torque=_by_time(ext_t, ext_cols, dedupe=True),
        parameter_changes=changes, log=log, topics=topics, joint_name=joint_name,
        cut_short=cut_short, warnings=warnings, messages_read=read, messages_decoded=decoded,
        bytes_read=size_total, seconds=time.perf_counter() - started,
        parameter_snapshots=sorted(snapshots, key=lambda snapshot: snapshot.time))
