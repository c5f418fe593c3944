"""``sea_bag info``: what a bag holds, printed as ``ros2 bag info`` prints it (no ROS needed).

The lines and their format are those of rosbag2 on Jazzy, so that the two outputs diff
clean: ``rosbag2_py/src/rosbag2_py/format_bag_metadata.cpp`` (labels padded to 19 columns,
sizes in B/KiB/MiB/GiB/TiB, Start and End as local date and time with the stamp in seconds,
one line per topic) and ``format_service_info.cpp`` (``--verbose``), with the options of
``ros2bag/ros2bag/verb/info.py``. The metadata comes from where rosbag2 takes it
(``rosbag2_cpp/src/rosbag2_cpp/info.cpp``): a bag folder's ``metadata.yaml``, its size the
sum of the folder's files (``rcutils_calculate_directory_size``); a bare ``.mcap`` file's
summary (``rosbag2_storage_mcap``: the Statistics record, the channels, the ``rosbag2``
Metadata record for the ROS distribution).

Beyond rosbag2: a folder whose recorder was killed (no ``metadata.yaml``) or a file cut
short (no summary) is read record by record up to its last complete chunk
(:class:`sea_bagfile.cutfile.CompleteRecords`) and shown as far as it reads, with one line
on stderr saying so. The topics of a bare file are in channel id order (rosbag2 lists them
in the order of a hash map).
"""

from __future__ import annotations

import argparse
import os
import struct
import sys
import time
from dataclasses import dataclass, field

import yaml

__all__ = ['STORAGE_ID', 'BagInfoError', 'TopicInformation', 'ServiceInformation',
           'BagMetadata', 'read_metadata', 'read_service_info', 'format_bag_metadata',
           'format_service_info', 'format_file_size', 'format_time_point',
           'format_seconds', 'is_service_event_topic', 'add_arguments', 'main']

#: The one storage known here (rosbag2's MCAP storage plugin id).
STORAGE_ID = 'mcap'
#: Column at which every value starts: "Topic information: " is 19 characters.
INDENT = 19
_MONTHS = ('Jan', 'Feb', 'Mar', 'Apr', 'May', 'Jun', 'Jul', 'Aug', 'Sep', 'Oct', 'Nov', 'Dec')
_UNITS = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
# rcl's RCL_SERVICE_INTROSPECTION_TOPIC_POSTFIX, and rosbag2_cpp/service_utils.cpp's type marks.
_SERVICE_EVENT_TOPIC = '/_service_event'
_SERVICE_EVENT_TYPE_MIDDLE = '/srv/'
_SERVICE_EVENT_TYPE_POSTFIX = '_Event'


class BagInfoError(ValueError):
    """The bag cannot be shown: one line naming the path and the problem."""


@dataclass
class TopicInformation:
    """One topic of ``topics_with_message_count``.

    Attributes
    ----------
    name, type, serialization_format : str
    message_count : int >= 0
    """

    name: str
    type: str
    serialization_format: str
    message_count: int


@dataclass
class ServiceInformation:
    """A service whose events were recorded (``rosbag2_cpp::rosbag2_service_info_t``).

    Attributes
    ----------
    name, type, serialization_format : str
        Service name and type, from the event topic's name and type.
    request_count, response_count : int >= 0
        Distinct (client, sequence number) pairs among the request and the response events.
    """

    name: str
    type: str
    serialization_format: str
    request_count: int = 0
    response_count: int = 0


@dataclass
class BagMetadata:
    """What ``ros2 bag info`` prints, as rosbag2's ``BagMetadata`` holds it.

    Attributes
    ----------
    relative_file_paths : list of str
        The storage files as shown (relative to the bag folder; a bare file as given).
    bag_size : int >= 0
        [bytes]: a folder's files (not its sub-folders), or the bare file.
    storage_identifier, ros_distro : str
        ``ros_distro`` is "" when unknown.
    starting_time : int
        Earliest log time [ns since the epoch].
    duration : int >= 0
        Latest minus earliest log time [ns].
    message_count : int >= 0
        Messages of every topic, service events included.
    topics : list of TopicInformation
    paths : list of str
        Where the storage files are on disk (those that exist), for ``--verbose``.
    notes : list of str
        What was not as rosbag2 leaves a closed bag (a missing metadata.yaml, a cut file).
    """

    relative_file_paths: list[str]
    bag_size: int
    storage_identifier: str
    ros_distro: str
    starting_time: int
    duration: int
    message_count: int
    topics: list[TopicInformation]
    paths: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


# -- formatting (format_bag_metadata.cpp, format_service_info.cpp) -----------------------------


def _split_ns(ns: int) -> tuple[int, str]:
    """Whole seconds (towards zero, as std::chrono::duration_cast) and the nanoseconds left,
    as ``std::setw(9) << std::setfill('0')`` writes them."""
    seconds = int(ns / 1_000_000_000) if ns < 0 else ns // 1_000_000_000
    rest = ns - seconds * 1_000_000_000
    text = str(rest)
    return seconds, text.rjust(9, '0') if rest >= 0 else '-' + text[1:].rjust(8, '0')


def format_seconds(ns: int) -> str:
    """A time [ns] as rosbag2's ``time_in_sec``: ``13.999800000``."""
    seconds, fraction = _split_ns(int(ns))
    return f'{seconds}.{fraction}'


def format_time_point(ns: int) -> str:
    """A stamp [ns since the epoch] as rosbag2's Start/End: ``Jan  1 1970 00:00:00.000000000
    (0.000000000)``, date and time local (``localtime_r``, ``%b %e %Y`` and ``%H:%M:%S``)."""
    seconds, fraction = _split_ns(int(ns))
    local = time.localtime(seconds)
    date = f'{_MONTHS[local.tm_mon - 1]} {local.tm_mday:2d} {local.tm_year}'
    clock = f'{local.tm_hour:02d}:{local.tm_min:02d}:{local.tm_sec:02d}.{fraction}'
    return f'{date} {clock} ({seconds}.{fraction})'


def format_file_size(size: int) -> str:
    """A size [bytes] as rosbag2 writes it: ``512 B``, ``113.8 KiB`` (powers of 1024, one
    decimal above bytes, up to TiB)."""
    value = float(size)
    index = 0
    while value >= 1024 and index < len(_UNITS) - 1:
        value /= 1024
        index += 1
    return f'{value:.{0 if index == 0 else 1}f} {_UNITS[index]}'


def is_service_event_topic(name: str, type_name: str) -> bool:
    """A service's event topic (``<service>/_service_event``, type ``pkg/srv/X_Event``), as
    ``rosbag2_cpp::is_service_event_topic`` tells them."""
    return (len(name) > len(_SERVICE_EVENT_TOPIC) and name.endswith(_SERVICE_EVENT_TOPIC)
            and len(type_name) > len(_SERVICE_EVENT_TYPE_POSTFIX)
            and _SERVICE_EVENT_TYPE_MIDDLE in type_name
            and type_name.endswith(_SERVICE_EVENT_TYPE_POSTFIX))


def _service_of(topic: TopicInformation) -> ServiceInformation:
    return ServiceInformation(topic.name[:-len(_SERVICE_EVENT_TOPIC)],
                              topic.type[:-len(_SERVICE_EVENT_TYPE_POSTFIX)],
                              topic.serialization_format)


def _lines(first: str, items: list[str], indent: int) -> str:
    """``first`` then each item on its own line, the second and later indented."""
    if not items:
        return first + '\n'
    return first + items[0] + '\n' + ''.join(' ' * indent + item + '\n' for item in items[1:])


def format_bag_metadata(metadata: BagMetadata, only_topic: bool = False) -> str:
    """The text of ``ros2 bag info`` (``rosbag2_py::format_bag_meta_data``): it starts with an
    empty line and ends with ``Service information: `` and no newline (print adds it).

    Parameters
    ----------
    metadata : BagMetadata
    only_topic : bool
        Leave out the two service lines (``--verbose`` prints its own).
    """
    services = [topic for topic in metadata.topics
                if is_service_event_topic(topic.name, topic.type)]
    topics = [topic for topic in metadata.topics
              if not is_service_event_topic(topic.name, topic.type)]
    end = metadata.starting_time + metadata.duration
    text = '\n'
    text += _lines('Files:             ', list(metadata.relative_file_paths), INDENT)
    text += f'Bag size:          {format_file_size(metadata.bag_size)}\n'
    text += f'Storage id:        {metadata.storage_identifier}\n'
    text += f'ROS Distro:        {metadata.ros_distro or "unknown"}\n'
    text += f'Duration:          {format_seconds(metadata.duration)}s\n'
    text += f'Start:             {format_time_point(metadata.starting_time)}\n'
    text += f'End:               {format_time_point(end)}\n'
    service_messages = sum(topic.message_count for topic in services)
    text += f'Messages:          {metadata.message_count - service_messages}\n'
    text += _lines('Topic information: ', [
        f'Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | '
        f'Serialization Format: {t.serialization_format}' for t in topics], INDENT)
    if not only_topic:
        text += f'Service:           {len(services)}\n'
        text += 'Service information: '
        if services:
            text += _lines('', [
                f'Service: {s.name} | Type: {s.type} | Event Count: {t.message_count} | '
                f'Serialization Format: {s.serialization_format}'
                for s, t in ((_service_of(t), t) for t in services)], INDENT + 2)
    return text


def format_service_info(services: list[ServiceInformation]) -> str:
    """The service lines of ``ros2 bag info --verbose`` (``rosbag2_py::format_service_info``),
    ending with ``Service information: `` and no newline when there is no service."""
    head = 'Service information: '
    text = f'Service:           {len(services)}\n{head}'
    if services:
        text += _lines('', [
            f'Service: {s.name} | Type: {s.type} | Request Count: {s.request_count} | '
            f'Response Count: {s.response_count} | '
            f'Serialization Format: {s.serialization_format}' for s in services], len(head))
    return text


# -- reading ----------------------------------------------------------------------------------


def _folder_size(folder: str) -> int:
    """Bytes of the files right in ``folder`` (rcutils_calculate_directory_size, depth 1)."""
    total = 0
    try:
        entries = list(os.scandir(folder))
    except OSError as error:
        raise BagInfoError(f'bag folder {folder!r} cannot be listed: {error.strerror}') from None
    for entry in entries:
        try:
            if entry.is_file():          # follows links, as rcutils' stat does
                total += entry.stat().st_size
        except OSError:
            pass
    return total


def _field(mapping, key: str, kind, where: str):
    """``mapping[key]`` checked to be of ``kind``; else a BagInfoError naming it."""
    if not isinstance(mapping, dict) or key not in mapping:
        raise BagInfoError(f'{where} does not parse: no {key!r}')
    value = mapping[key]
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise BagInfoError(f'{where} does not parse: {key!r} is {value!r}, not an integer')
    if kind is str and value is None:
        value = ''
    if kind is str and not isinstance(value, (str, int, float)):
        raise BagInfoError(f'{where} does not parse: {key!r} is {value!r}, not a string')
    if kind is list and value is None:
        value = []
    if kind is list and not isinstance(value, list):
        raise BagInfoError(f'{where} does not parse: {key!r} is {value!r}, not a list')
    return str(value) if kind is str else value


def _from_yaml_document(info: dict, where: str) -> BagMetadata:
    """BagMetadata from ``rosbag2_bagfile_information`` (rosbag2_storage/yaml.hpp's decode:
    compression fields from version 3, ros_distro from version 8)."""
    version = _field(info, 'version', int, where)
    storage = _field(info, 'storage_identifier', str, where)
    if storage != STORAGE_ID:
        raise BagInfoError(f'{where}: storage id {storage!r} is not known here (only '
                           f'{STORAGE_ID!r})')
    duration = _field(_field(info, 'duration', dict, where), 'nanoseconds', int, where)
    start = _field(_field(info, 'starting_time', dict, where), 'nanoseconds_since_epoch', int,
                   where)
    topics = []
    for entry in _field(info, 'topics_with_message_count', list, where):
        topic = _field(entry, 'topic_metadata', dict, where)
        topics.append(TopicInformation(
            _field(topic, 'name', str, where), _field(topic, 'type', str, where),
            _field(topic, 'serialization_format', str, where),
            _field(entry, 'message_count', int, where)))
    files = [str(name) for name in _field(info, 'relative_file_paths', list, where)]
    distro = _field(info, 'ros_distro', str, where) if version >= 8 else ''
    return BagMetadata(files, 0, storage, distro, start, duration,
                       _field(info, 'message_count', int, where), topics)


def _load_yaml(path: str) -> BagMetadata:
    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except OSError as error:
        raise BagInfoError(f'{path!r} cannot be read: {error.strerror}') from None
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        raise BagInfoError(f'{path!r} does not parse: {error.problem or error.context}'
                           f'{where}') from None
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        lines = str(error).strip().splitlines()
        raise BagInfoError(f'{path!r} does not parse: '
                           f'{lines[0] if lines else type(error).__name__}') from None
    if not isinstance(document, dict) or \
            not isinstance(document.get('rosbag2_bagfile_information'), dict):
        raise BagInfoError(f'{path!r} does not parse: no "rosbag2_bagfile_information" map '
                           '(not a rosbag2 metadata file)')
    return _from_yaml_document(document['rosbag2_bagfile_information'], repr(path))


@dataclass
class _FileContents:
    """What one .mcap file holds, from its summary or record by record."""

    size: int
    message_count: int
    first: int | None          # earliest log time [ns]
    last: int | None           # latest log time [ns]
    topics: list[TopicInformation]
    ros_distro: str
    cut: bool                  # it ends before its footer, or inside a record
    summary: bool              # read through its summary


def _distro_of(records) -> str:
    """ROS distribution of the last ``rosbag2`` Metadata record (as rosbag2_storage_mcap reads
    it: ``ROS_DISTRO``, else ``ros_distro`` of ``serialized_metadata``); "" without one."""
    distro = ''
    for record in records:
        if record.name != 'rosbag2':
            continue
        values = record.metadata
        if 'ROS_DISTRO' in values:
            distro = values['ROS_DISTRO']
            continue
        try:
            serialized = yaml.safe_load(values.get('serialized_metadata') or '')
        except yaml.YAMLError:
            continue
        if isinstance(serialized, dict) and serialized.get('ros_distro'):
            distro = str(serialized['ros_distro'])
    return distro


def _topics(channels: dict, schemas: dict, counts: dict) -> list[TopicInformation]:
    return [TopicInformation(channel.topic,
                             schemas[channel.schema_id].name
                             if channel.schema_id in schemas else '',
                             channel.message_encoding, int(counts.get(cid, 0)))
            for cid, channel in sorted(channels.items())]


def _read_mcap(path: str) -> _FileContents:
    """A file's contents through its summary, or record by record when it has none."""
    from mcap.reader import make_reader
    from mcap.records import Channel, Message, Metadata, Schema

    from sea_bagfile.cutfile import CUT_ERRORS, CompleteRecords
    from sea_bagfile.reader import BagError, check_mcap
    try:
        size, complete = check_mcap(path)
    except BagError as error:
        raise BagInfoError(str(error)) from None
    try:
        with open(path, 'rb') as handle:
            if complete:
                reader = make_reader(handle)
                try:
                    summary = reader.get_summary()
                    stats = summary.statistics if summary is not None else None
                    records = list(reader.iter_metadata()) if stats is not None else []
                except CUT_ERRORS:
                    stats = None
                if stats is not None:
                    empty = stats.message_count == 0
                    return _FileContents(
                        size, stats.message_count, None if empty else stats.message_start_time,
                        None if empty else stats.message_end_time,
                        _topics(summary.channels, summary.schemas,
                                stats.channel_message_counts),
                        _distro_of(records), False, True)
                handle.seek(0)
            channels, schemas, counts, metadata = {}, {}, {}, []
            count, first, last = 0, None, None
            walk = CompleteRecords(handle)
            for item in walk:
                if isinstance(item, Message):
                    count += 1
                    counts[item.channel_id] = counts.get(item.channel_id, 0) + 1
                    stamp = item.log_time
                    first = stamp if first is None or stamp < first else first
                    last = stamp if last is None or stamp > last else last
                elif isinstance(item, Channel):
                    channels[item.id] = item
                elif isinstance(item, Schema):
                    schemas[item.id] = item
                elif isinstance(item, Metadata):
                    metadata.append(item)
    except OSError as error:
        raise BagInfoError(f'{path!r} cannot be read: {error.strerror}') from None
    return _FileContents(size, count, first, last, _topics(channels, schemas, counts),
                         _distro_of(metadata), walk.cut or not complete, False)


def _from_files(shown: list[str], paths: list[str]) -> tuple[BagMetadata, list[_FileContents]]:
    """BagMetadata of the files' own contents (topics merged by name, in order of appearance)."""
    contents = [_read_mcap(path) for path in paths]
    topics: dict[str, TopicInformation] = {}
    for one in contents:
        for topic in one.topics:
            if topic.name in topics:
                topics[topic.name].message_count += topic.message_count
            else:
                topics[topic.name] = TopicInformation(topic.name, topic.type,
                                                      topic.serialization_format,
                                                      topic.message_count)
    firsts = [one.first for one in contents if one.first is not None]
    lasts = [one.last for one in contents if one.last is not None]
    start = min(firsts) if firsts else 0
    duration = max(lasts) - start if lasts else 0
    distro = next((one.ros_distro for one in reversed(contents) if one.ros_distro), '')
    metadata = BagMetadata(shown, sum(one.size for one in contents), STORAGE_ID, distro,
                           start, duration, sum(one.message_count for one in contents),
                           list(topics.values()), list(paths))
    return metadata, contents


def _cut_clause(names: list[str], contents: list[_FileContents]) -> str | None:
    """What was read without a summary, or None: ``x.mcap is cut short: ...``."""
    clauses = []
    for name, one in zip(names, contents):
        if one.cut:
            clauses.append(f'{name} is cut short (no summary): shown as far as it reads, '
                           f'{one.message_count} messages in its complete chunks')
        elif not one.summary:
            clauses.append(f'{name} has no readable summary: read record by record, '
                           f'{one.message_count} messages')
    return '; '.join(clauses) or None


def _file_order(name: str) -> tuple:
    """Sort key of storage files: ``bag_2.mcap`` before ``bag_10.mcap`` (rosbag2's split
    files are ``<bag>_<n>.mcap``)."""
    stem, _, number = name[:-len('.mcap')].rpartition('_')
    return (stem, int(number), name) if number.isdigit() else (name, -1, name)


def read_metadata(path: str, storage: str = '') -> BagMetadata:
    """The metadata ``ros2 bag info`` shows for ``path``, read where rosbag2 reads it.

    Parameters
    ----------
    path : str
        A bag folder (its ``metadata.yaml``; without one, its .mcap files), the
        ``metadata.yaml`` itself, or a bare .mcap file (its summary, or its records).
    storage : str
        Storage id, "" to detect it; only ``mcap`` is known.

    Returns
    -------
    BagMetadata
        With one line in ``notes`` when the bag was not closed or a file is cut short.

    Raises
    ------
    BagInfoError
        A missing path, a folder that is not a bag, a metadata.yaml that does not parse, a
        storage id other than mcap, a file that is not MCAP.
    """
    if storage not in ('', STORAGE_ID):
        raise BagInfoError(f'storage id {storage!r} is not known here (only {STORAGE_ID!r})')
    if not os.path.exists(path):
        raise BagInfoError(f'bag path {path!r} does not exist')
    if os.path.isfile(path) and os.path.basename(path) == 'metadata.yaml':
        path = os.path.dirname(path) or '.'
    if os.path.isfile(path):
        metadata, contents = _from_files([path], [path])
        note = _cut_clause([path], contents)
        if note:
            metadata.notes.append(note)
        return metadata
    if not os.path.isdir(path):
        raise BagInfoError(f'bag path {path!r} is neither a folder nor a file')
    meta_path = os.path.join(path, 'metadata.yaml')
    if os.path.isfile(meta_path):
        metadata = _load_yaml(meta_path)
        metadata.bag_size = _folder_size(path)
        problems = []
        for name in metadata.relative_file_paths:
            file_path = os.path.join(path, name)
            if not os.path.isfile(file_path):
                problems.append(f'{name}, which it lists, is missing')
                continue
            metadata.paths.append(file_path)
            if not _ends_with_magic(file_path):
                problems.append(f'{name} is cut short (it does not end with the MCAP magic)')
        if problems:
            metadata.notes.append(f'{meta_path!r}: ' + '; '.join(problems) +
                                  ' (shown: what metadata.yaml says)')
        return metadata
    try:
        names = sorted((name for name in os.listdir(path) if name.endswith('.mcap')
                        and os.path.isfile(os.path.join(path, name))), key=_file_order)
    except OSError as error:
        raise BagInfoError(f'bag folder {path!r} cannot be listed: {error.strerror}') from None
    if not names:
        raise BagInfoError(f'{path!r} is not a bag: it holds neither metadata.yaml nor an '
                           '.mcap file')
    metadata, contents = _from_files(names, [os.path.join(path, name) for name in names])
    metadata.bag_size = _folder_size(path)
    cut = _cut_clause(names, contents)
    metadata.notes.append(
        f'{path!r} has no metadata.yaml (the recorder did not close the bag): ' +
        (cut if cut else f'shown from the summary of {", ".join(names)}'))
    return metadata


def _ends_with_magic(path: str) -> bool:
    """The file ends with the MCAP magic (its writer finished it)."""
    from sea_bagfile.reader import MAGIC
    try:
        with open(path, 'rb') as handle:
            if handle.seek(0, os.SEEK_END) < 2 * len(MAGIC):
                return False
            handle.seek(-len(MAGIC), os.SEEK_END)
            return handle.read() == MAGIC
    except OSError:
        return False


def _event_info(data: bytes) -> tuple[int, bytes, int]:
    """(event_type, client_gid, sequence_number) of a serialized service_msgs/ServiceEvent:
    its leading ServiceEventInfo (uint8 event_type; Time stamp; char[16] client_gid; int64
    sequence_number), in plain CDR (int64 aligned to 8) or XCDR2 (to 4)."""
    if len(data) < 4:
        raise ValueError(f'a service event of {len(data)} bytes')
    kind = data[1]
    order = '<' if kind & 1 else '>'
    body = data[4:]
    sequence_at = 32 if kind in (0, 1) else 28
    if len(body) < sequence_at + 8:
        raise ValueError(f'a service event of {len(data)} bytes')
    return body[0], bytes(body[12:28]), struct.unpack_from(order + 'q', body, sequence_at)[0]


def read_service_info(metadata: BagMetadata) -> list[ServiceInformation]:
    """The services of the bag's files with their request and response counts, as
    ``rosbag2_cpp::Info::read_service_info`` counts them: per file, each (client, sequence
    number) once among REQUEST_SENT/RECEIVED (0, 1) and among RESPONSE_SENT/RECEIVED (2, 3).

    Raises
    ------
    BagInfoError
        If a file cannot be read or a service event does not decode.
    """
    from sea_bagfile.reader import BagError, read_file
    services = []
    for path in metadata.paths:
        try:
            contents = read_file(path, [t.name for t in metadata.topics
                                        if is_service_event_topic(t.name, t.type)])
        except BagError as error:
            raise BagInfoError(str(error)) from None
        for cid, channel in sorted(contents.channels.items()):
            type_name = contents.type_of(channel)
            if not is_service_event_topic(channel.topic, type_name):
                continue
            service = _service_of(TopicInformation(channel.topic, type_name,
                                                   channel.message_encoding, 0))
            requests, responses = set(), set()
            payloads = contents.payloads.get(cid)
            for data in payloads if payloads is not None else ():
                try:
                    event, client, sequence = _event_info(data)
                except (ValueError, struct.error) as error:
                    raise BagInfoError(f'{path!r}: a message of {channel.topic} does not '
                                       f'decode as a service event ({error})') from None
                if event in (0, 1):
                    requests.add((client, sequence))
                elif event in (2, 3):
                    responses.add((client, sequence))
            service.request_count, service.response_count = len(requests), len(responses)
            services.append(service)
    return services


# -- the verb ---------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``ros2 bag info`` (ros2bag/ros2bag/verb/info.py)."""
    parser.add_argument('bag_path', help='Bag to open')
    parser.add_argument(
        '-s', '--storage', default='',
        help='Storage implementation of bag. By default attempts to detect automatically - '
             f'use this argument to override. Known here: {STORAGE_ID}.')
    parser.add_argument('-t', '--topic-name', action='store_true',
                        help='Only display topic names.')
    parser.add_argument('-v', '--verbose', action='store_true',
                        help='Display request/response information for services')


def main(args: argparse.Namespace) -> int:
    """Print the bag's information; 0, or 2 with one line on stderr for bad input."""
    if args.topic_name and args.verbose:
        print("Warning! You have set both the '-t' and '-v' parameters. The '-t' parameter "
              'will be ignored.')
    try:
        metadata = read_metadata(args.bag_path, args.storage)
        services = read_service_info(metadata) if args.verbose else None
    except BagInfoError as error:
        print(f'sea_bag info: error: {error}', file=sys.stderr)
        return 2
    for note in metadata.notes:
        print(f'sea_bag info: warning: {note}', file=sys.stderr)
    if args.verbose:
        sys.stdout.write(format_bag_metadata(metadata, only_topic=True))
        print(format_service_info(services))
    elif args.topic_name:
        for topic in metadata.topics:
            if not is_service_event_topic(topic.name, topic.type):
                print(topic.name)
    else:
        print(format_bag_metadata(metadata))
    return 0
