"""Reading a bag: its files, and the serialized messages of a file grouped by channel.

A bag is a rosbag2 folder (``metadata.yaml`` and the ``.mcap`` files it lists) or a bare
``.mcap`` file (:func:`locate_bag`). :func:`read_file` hands over the messages of the channels
asked for as :class:`Payloads`: their bytes in one numpy buffer, with start, length and times
as arrays, in file order, for :mod:`sea_bagfile.columnar` to decode in bulk; it reads a
complete file through its summary and a file a crash cut short record by record.
"""

from __future__ import annotations

import mmap
import os
import struct
from dataclasses import dataclass, field
from typing import BinaryIO, Iterable, Iterator

import numpy as np
import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, ChunkIndex, Message, Metadata, Schema
from mcap.stream_reader import get_chunk_data_stream

from .cutfile import CUT_ERRORS, CompleteRecords

__all__ = ['MAGIC', 'BagError', 'BagFiles', 'Payloads', 'FileContents', 'locate_bag',
           'check_mcap', 'read_file', 'read_messages', 'first_line']

#: The 8 bytes an MCAP file starts and ends with.
MAGIC = b'\x89MCAP0\r\n'

_OP_MESSAGE = 0x05
_OP_MESSAGE_INDEX = 0x07
# A Message record: opcode (1), record length (8), channel id (2), sequence (4), log time (8),
# publish time (8), then the data (MCAP spec, "Message").
_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8
_RECORD_HEAD = struct.Struct('<BQ')


class BagError(ValueError):
    """The bag cannot be read: missing, not a bag, not MCAP. One line naming the path."""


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
                    [f'{path!r} has no metadata.yaml (the recorder did not close it): '
                     f'reading {", ".join(mcaps)}'])


def check_mcap(path: str) -> tuple[int, bool]:
    """Size [bytes] of an MCAP file and whether it is complete (ends with the magic).

    Raises
    ------
    BagError
        If it cannot be read, is empty, or does not start with the MCAP magic.
    """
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


class Payloads:
    """The serialized messages of one channel, in file order.

    Attributes
    ----------
    channel : mcap.records.Channel
    schema : mcap.records.Schema or None
    buffer : ndarray of uint8, shape (n_bytes,)
        Bytes holding the messages (shared by the channels of a file).
    starts, lengths : ndarray of int64, shape (n,)
        Where each message's data starts in ``buffer``, and its length [bytes].
    log_times, publish_times : ndarray of int64, shape (n,)
        The records' times [ns] (read from the records when first asked for).
    """

    def __init__(self, channel: Channel, schema: Schema | None, buffer: np.ndarray,
                 starts: np.ndarray, lengths: np.ndarray, log_times: np.ndarray | None = None,
                 publish_times: np.ndarray | None = None):
        self.channel = channel
        self.schema = schema
        self.buffer = buffer
        self.starts = starts
        self.lengths = lengths
        self._log_times = log_times
        self._publish_times = publish_times

    @property
    def log_times(self) -> np.ndarray:
        if self._log_times is None:
            self._log_times = _gather_u64(self.buffer, self.starts - (_MESSAGE_HEAD - 15))
        return self._log_times

    @property
    def publish_times(self) -> np.ndarray:
        if self._publish_times is None:
            self._publish_times = _gather_u64(self.buffer,
                                              self.starts - (_MESSAGE_HEAD - 23))
        return self._publish_times

    def __len__(self) -> int:
        return len(self.starts)

    def data(self, index: int) -> bytes:
        """The bytes of message ``index``."""
        start = int(self.starts[index])
        return self.buffer[start:start + int(self.lengths[index])].tobytes()

    def __iter__(self) -> Iterator[bytes]:
        view = memoryview(self.buffer)
        for start, length in zip(self.starts.tolist(), self.lengths.tolist()):
            yield bytes(view[start:start + length])


@dataclass
class FileContents:
    """What :func:`read_file` read from one .mcap file.

    Attributes
    ----------
    path : str
    size : int
        File size [bytes].
    complete : bool
        The file ends with the MCAP magic (its recorder closed it).
    schemas, channels : dict
        By id, every one in the file (not only those asked for).
    payloads : dict of int to Payloads
        By channel id, the channels asked for that have messages.
    metadata : list of mcap.records.Metadata
        The file's Metadata records, in file order.
    message_count : int
        Messages in the file, every channel (the Statistics record's count when the summary
        was read; else the messages of the complete chunks).
    cut : bool
        The read stopped early: the file was cut short, or damaged inside (``damage``).
    damage : str or None
        One line on what stopped the read of a complete file (messages before it are kept).
    last_log_time : int or None
        Log time [ns] of the last message read record by record (None through the summary).
    warnings : list of str
    """

    path: str
    size: int
    complete: bool
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    payloads: dict[int, Payloads]
    metadata: list[Metadata]
    message_count: int
    cut: bool = False
    damage: str | None = None
    last_log_time: int | None = None
    warnings: list[str] = field(default_factory=list)

    def type_of(self, channel: Channel) -> str:
        """The schema name (message type) of a channel; "" without a schema."""
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema else ''


def first_line(error: BaseException) -> str:
    """``Type: first line of the message`` of an exception, for one-line warnings."""
    text = str(error).strip()
    return f'{type(error).__name__}: {text.splitlines()[0]}' if text else type(error).__name__


def read_file(path: str, topics: Iterable[str] | None = None) -> FileContents:
    """The messages of the channels named ``topics`` (None: all) of one .mcap file.

    - A complete file (it ends with the MCAP magic and its summary reads) is read through
      the summary: the chunk indexes give the chunks and their message indexes the position
      of every message of a channel, so no record is parsed one by one in Python.
    - A file a crash cut short (no summary, no footer, the last chunk half written) is read
      record after record with :class:`sea_bagfile.cutfile.CompleteRecords`, up to its last
      complete chunk. (mcap's ``make_reader(...).iter_messages()`` reads the footer first and
      raises on such a file before the first message.)

    Raises
    ------
    BagError
        If the file cannot be read, is empty or is not MCAP.
    """
    size, complete = check_mcap(path)
    wanted = None if topics is None else set(topics)
    warnings: list[str] = []
    with open(path, 'rb') as handle:
        if complete:
            reader = make_reader(handle)
            try:
                summary = reader.get_summary()
                metadata = list(reader.iter_metadata()) if summary is not None else []
            except CUT_ERRORS as error:
                summary = None
                warnings.append(f'{path!r}: its summary cannot be read ({first_line(error)}); '
                                'read record after record')
            if summary is not None and summary.chunk_indexes:
                # Mapped, not read: only the pages of the channels asked for are touched. The
                # map outlives the file handle as long as the payloads use it.
                data = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
                contents = _indexed(path, size, data, summary, metadata, wanted)
                contents.warnings[:0] = warnings
                return contents
            handle.seek(0)
        contents = _sequential(path, size, complete, handle, wanted)
        contents.warnings[:0] = warnings
        return contents


def _gather_u64(buffer: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """The little-endian uint64 at each of ``positions``, as int64."""
    windows = np.lib.stride_tricks.sliding_window_view(buffer, 8)
    return np.ascontiguousarray(windows[positions]).view('<u8').ravel().astype(np.int64)


def _walk_chunk(records: memoryview, base: int, wanted_ids: set[int]) -> dict[int, list[int]]:
    """Positions of the Message records of ``wanted_ids`` in a chunk without message indexes."""
    found: dict[int, list[int]] = {}
    position, end = 0, len(records)
    while position + 9 <= end:
        opcode, length = _RECORD_HEAD.unpack_from(records, position)
        if opcode == _OP_MESSAGE:
            channel_id = struct.unpack_from('<H', records, position + 9)[0]
            if channel_id in wanted_ids:
                found.setdefault(channel_id, []).append(base + position)
        position += 9 + length
    return found


def _indexed(path: str, size: int, data: bytes, summary, metadata: list[Metadata],
             wanted: set[str] | None) -> FileContents:
    """A complete file through its chunk and message indexes."""
    buffer = np.frombuffer(data, dtype=np.uint8)
    channels = dict(summary.channels)
    ids = {cid for cid, ch in channels.items() if wanted is None or ch.topic in wanted}
    positions: dict[int, list[np.ndarray]] = {cid: [] for cid in ids}
    extra: list[bytes] = []         # decompressed chunks, appended after the file's bytes
    extra_size = 0
    damage = None
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if index.message_index_offsets and not ids & set(index.message_index_offsets):
            continue
        try:
            base, records = _chunk_records(data, index)
            if records is not None:
                base = len(data) + extra_size
                extra.append(records)
                extra_size += len(records)
            if not index.message_index_offsets:
                view = memoryview(records if records is not None else data)
                start = 0 if records is not None else base
                length = index.uncompressed_size
                for cid, found in _walk_chunk(view[start:start + length], base, ids).items():
                    positions[cid].append(np.asarray(found, dtype=np.int64))
                continue
            for cid in ids & set(index.message_index_offsets):
                offset = index.message_index_offsets[cid]
                opcode, _ = _RECORD_HEAD.unpack_from(data, offset)
                channel_id, byte_length = struct.unpack_from('<HI', data, offset + 9)
                if opcode != _OP_MESSAGE_INDEX or channel_id != cid:
                    raise McapError(f'no message index of channel {cid} at {offset}')
                entries = np.frombuffer(data, dtype='<u8', count=byte_length // 8,
                                        offset=offset + 15)
                # (log time, offset) pairs; sorted by offset they are in file order.
                positions[cid].append(np.sort(entries[1::2].astype(np.int64)) + base)
        except CUT_ERRORS as error:
            damage = first_line(error)
            break
    if extra:
        buffer = np.concatenate([buffer, *[np.frombuffer(b, dtype=np.uint8) for b in extra]])
    payloads = {}
    for cid in sorted(ids):
        if not positions[cid]:
            continue
        where = np.concatenate(positions[cid])
        if where.size and (where.max() + _MESSAGE_HEAD > buffer.size or where.min() < 0):
            damage = damage or f'McapError: a message index of {channels[cid].topic} points ' \
                               'past the end of the file'
            continue
        head = np.lib.stride_tricks.sliding_window_view(buffer, 2)[where + 9]
        if not (np.all(buffer[where] == _OP_MESSAGE) and
                np.all(np.ascontiguousarray(head).view('<u2').ravel() == cid)):
            damage = damage or f'McapError: a message index of {channels[cid].topic} ' \
                               'points at no message of its channel'
            continue
        lengths = _gather_u64(buffer, where + 1) - (_MESSAGE_HEAD - 9)
        starts = where + _MESSAGE_HEAD
        if np.any(starts + lengths > buffer.size):
            damage = damage or f'McapError: a message of {channels[cid].topic} runs past ' \
                               'the end of the file'
            continue
        payloads[cid] = Payloads(channels[cid], summary.schemas.get(channels[cid].schema_id),
                                 buffer, starts, lengths)
    count = summary.statistics.message_count if summary.statistics else 0
    return FileContents(path, size, True, dict(summary.schemas), channels, payloads, metadata,
                        count, cut=damage is not None, damage=damage)


def _chunk_records(data: bytes, index: ChunkIndex) -> tuple[int, bytes | None]:
    """(offset of the records in ``data``, None) of an uncompressed chunk; (0, the records)
    of a compressed one, decompressed."""
    offset = index.chunk_start_offset + 9
    compression = index.compression.encode('utf-8')
    # message_start_time, message_end_time, uncompressed_size (8 each), uncompressed_crc (4),
    # compression (4 + its length), records length (8): MCAP spec, "Chunk".
    base = offset + 8 + 8 + 8 + 4 + 4 + len(compression) + 8
    if not compression:
        (records_length,) = struct.unpack_from('<Q', data, base - 8)
        if records_length != index.uncompressed_size or base + records_length > len(data):
            raise McapError(f'the chunk at {index.chunk_start_offset} does not match its index')
        return base, None
    chunk = Chunk.read(ReadDataStream(_BytesReader(data, offset)))
    stream, length = get_chunk_data_stream(chunk)
    return 0, stream.read(length)


class _BytesReader:
    """A read-only stream over ``data`` from ``offset`` (what ReadDataStream reads from)."""

    def __init__(self, data: bytes, offset: int):
        self._view = memoryview(data)
        self._position = offset

    def read(self, size: int) -> bytes:
        chunk = self._view[self._position:self._position + size]
        self._position += len(chunk)
        return bytes(chunk)


def _sequential(path: str, size: int, complete: bool, handle: BinaryIO,
                wanted: set[str] | None) -> FileContents:
    """Record after record, up to the first incomplete one (a file cut short)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    metadata: list[Metadata] = []
    messages: dict[int, list[Message]] = {}
    count = 0
    last = None
    records = CompleteRecords(handle)
    for item in records:
        if isinstance(item, Message):
            count += 1
            last = item.log_time
            bucket = messages.get(item.channel_id)
            if bucket is not None:
                bucket.append(item)
        elif isinstance(item, Channel):
            channels[item.id] = item
            if wanted is None or item.topic in wanted:
                messages.setdefault(item.id, [])
        elif isinstance(item, Schema):
            schemas[item.id] = item
        elif isinstance(item, Metadata):
            metadata.append(item)
    payloads = {}
    for cid, items in messages.items():
        if not items:
            continue
        lengths = np.fromiter((len(m.data) for m in items), dtype=np.int64, count=len(items))
        starts = np.zeros(len(items), dtype=np.int64)
        np.cumsum(lengths[:-1], out=starts[1:])
        channel = channels[cid]
        payloads[cid] = Payloads(
            channel=channel, schema=schemas.get(channel.schema_id),
            buffer=np.frombuffer(b''.join(m.data for m in items), dtype=np.uint8),
            starts=starts, lengths=lengths,
            log_times=np.fromiter((m.log_time for m in items), dtype=np.int64,
                                  count=len(items)),
            publish_times=np.fromiter((m.publish_time for m in items), dtype=np.int64,
                                      count=len(items)))
    return FileContents(path, size, complete, schemas, channels, payloads, metadata, count,
                        cut=records.cut, last_log_time=last)


def read_messages(path: str) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Every message of an MCAP file in file order, also of one a crash cut short.

    Every message of a complete chunk, none of a cut one (:mod:`sea_bagfile.cutfile`); one
    mcap ``Message`` object each (for a few messages; :func:`read_file` for many).
    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(path, 'rb') as handle:
        for item in CompleteRecords(handle):
            if isinstance(item, Schema):
                schemas[item.id] = item
            elif isinstance(item, Channel):
                channels[item.id] = item
            elif isinstance(item, Message):
                channel = channels[item.channel_id]
                yield schemas.get(channel.schema_id), channel, item
