"""A rosbag2 bag with MCAP storage, written as rosbag2 on Jazzy writes it (no ROS needed).

``BagWriter(folder)`` creates ``folder/`` (which must not exist; its parent must) holding
``<folder name>_0.mcap`` and, on :meth:`BagWriter.close`, ``metadata.yaml``. It is the
recorder's writer, kept free of ROS so that tests and the benchmark write bags the same
way; the MCAP layout and its crash safety are in :class:`BagWriter`.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
import zlib
from collections import defaultdict
from dataclasses import dataclass

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message,
                          MessageIndex, Metadata, MetadataIndex, Schema, Statistics,
                          SummaryOffset)

from . import __version__
from .bagformat import TopicSummary, bag_metadata, metadata_yaml, qos_yaml_string, \
    serialized_metadata
from .cutfile import PARAMETER_SNAPSHOT
from .definitions import MessageDefinition

__all__ = ['BagWriter', 'BagFolderError', 'DEFAULT_CHUNK_SIZE', 'PARAMETER_SNAPSHOT']

#: Smaller than Jazzy's 768 KiB, so that a crash loses little: about 70 lockstep steps of the
#: stack's topics.
DEFAULT_CHUNK_SIZE = 64 * 1024
#: The 8 bytes an MCAP file starts and ends with (MCAP specification, "Magic").
MCAP_MAGIC = b'\x89MCAP0\r\n'


class BagFolderError(ValueError):
    """The bag folder cannot be created (it exists, or its parent does not)."""


class _FileSink:
    """An unbuffered file for :class:`_McapFile`: every write reaches the OS at once.

    The MCAP file hands over whole records (a chunk, its message indexes, a metadata record),
    so writing each at once costs a system call per chunk, and what was written survives the
    process.
    """

    def __init__(self, path: str):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._position = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._position += len(data)
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        pass

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class _McapFile:
    """An MCAP file written chunk by chunk, keeping nothing per message once a chunk is out.

    The records and the layout are those of mcap's ``Writer`` (mcap 1.6, foxglove/mcap,
    python/mcap/mcap/writer.py; records serialized by ``mcap.records``): schemas and channels
    in the chunk open when they are registered, each chunk (uncompressed, CRC of its data)
    followed by its message indexes, metadata records between chunks, and on :meth:`finish`
    the data end, the summary (schemas, channels, statistics, chunk indexes, metadata
    indexes), its offsets and the footer. What differs is where the chunk indexes wait for
    the summary: the Writer keeps a ChunkIndex object per chunk, some 1.2 KB (a dataclass
    and a dict of message index offsets), about 2 bytes per message recorded, 60 MiB an
    hour at 1 kHz; here each is serialized at once, as the summary will hold it (some 150
    bytes), into a file without a name in the bag folder, and copied into the summary at
    the end. The memory stays flat however long it records.

    Parameters
    ----------
    sink : _FileSink
        Where the records go (``write`` and ``tell``).
    chunk_size : int > 0
        [bytes] of records at which a chunk is written out.
    folder : str
        Folder of the unnamed file holding the chunk indexes (the bag's: its disk).
    """

    def __init__(self, sink: '_FileSink', chunk_size: int, folder: str):
        self._sink = sink
        self._chunk_size = chunk_size
        self._records = RecordBuilder()      # records outside chunks, written at once
        self._chunk = RecordBuilder()        # the open chunk's records
        self._chunk_messages = 0
        self._chunk_start = self._chunk_end = 0
        self._message_indexes: dict[int, MessageIndex] = {}
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._metadata_indexes: list[MetadataIndex] = []    # one per metadata record
        self._statistics = Statistics(
            attachment_count=0, channel_count=0, channel_message_counts=defaultdict(int),
            chunk_count=0, message_count=0, metadata_count=0, message_start_time=0,
            message_end_time=0, schema_count=0)
        # O_TMPFILE on Linux: no entry in the folder, gone with the process after a crash.
        self._chunk_indexes = tempfile.TemporaryFile(dir=folder)
        self._index_records = RecordBuilder()

    def _write_records(self) -> None:
        self._sink.write(self._records.end())

    def start(self, profile: str, library: str) -> None:
        self._sink.write(MCAP_MAGIC)
        Header(profile=profile, library=library).write(self._records)
        self._write_records()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._statistics.schema_count += 1
        schema.write(self._chunk)
        self._chunk_if_full()
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=metadata)
        self._channels.append(channel)
        self._statistics.channel_count += 1
        channel.write(self._chunk)
        self._chunk_if_full()
        return channel.id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int) -> None:
        statistics = self._statistics
        if statistics.message_count == 0 or log_time < statistics.message_start_time:
            statistics.message_start_time = log_time
        if log_time > statistics.message_end_time:
            statistics.message_end_time = log_time
        statistics.channel_message_counts[channel_id] += 1
        statistics.message_count += 1
        if self._chunk_messages == 0 or log_time < self._chunk_start:
            self._chunk_start = log_time
        if self._chunk_messages == 0 or log_time > self._chunk_end:
            self._chunk_end = log_time
        index = self._message_indexes.get(channel_id)
        if index is None:
            index = self._message_indexes[channel_id] = MessageIndex(channel_id, [])
        index.records.append((log_time, self._chunk.count))
        self._chunk_messages += 1
        Message(channel_id=channel_id, log_time=log_time, data=data,
                publish_time=publish_time, sequence=sequence).write(self._chunk)
        self._chunk_if_full()

    def add_metadata(self, name: str, data: dict) -> None:
        """A Metadata record now, between chunks (the open one goes on filling)."""
        offset = self._sink.tell()
        self._statistics.metadata_count += 1
        Metadata(name=name, metadata=data).write(self._records)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._records.count,
                                                    name=name))
        self._write_records()

    def _chunk_if_full(self) -> None:
        if self._chunk.count > self._chunk_size:
            self.flush()

    def flush(self) -> None:
        """Write out the open chunk, if it holds a message, and its message indexes."""
        if self._chunk_messages == 0:
            return
        self._statistics.chunk_count += 1
        data = self._chunk.end()
        chunk = Chunk(compression='', data=data, message_start_time=self._chunk_start,
                      message_end_time=self._chunk_end, uncompressed_crc=zlib.crc32(data),
                      uncompressed_size=len(data))
        chunk_start = self._sink.tell()
        chunk.write(self._records)
        chunk_length = self._records.count
        self._write_records()
        # The message indexes, by channel in the order their first message came.
        indexes_start = self._sink.tell()
        offsets = {}
        for channel_id, index in self._message_indexes.items():
            offsets[channel_id] = indexes_start + self._records.count
            index.write(self._records)
        indexes_length = self._records.count
        self._write_records()
        ChunkIndex(chunk_length=chunk_length, chunk_start_offset=chunk_start, compression='',
                   compressed_size=len(data), message_end_time=self._chunk_end,
                   message_index_length=indexes_length, message_index_offsets=offsets,
                   message_start_time=self._chunk_start,
                   uncompressed_size=len(data)).write(self._index_records)
        self._chunk_indexes.write(self._index_records.end())
        self._message_indexes = {}
        self._chunk_messages = 0

    def finish(self) -> None:
        """The open chunk, the data end, the summary and the footer."""
        self.flush()
        DataEnd(data_section_crc=0).write(self._records)
        self._write_records()
        summary_start = self._sink.tell()
        summary = RecordBuilder()
        offsets = []

        def group(opcode, write):
            begin = summary.count
            write()
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=summary.count - begin))

        def each(records):
            for record in records:
                record.write(summary)

        group(Opcode.SCHEMA, lambda: each(self._schemas))
        group(Opcode.CHANNEL, lambda: each(self._channels))
        group(Opcode.STATISTICS, lambda: self._statistics.write(summary))
        group(Opcode.CHUNK_INDEX, lambda: self._copy_chunk_indexes(summary))
        group(Opcode.ATTACHMENT_INDEX, lambda: None)
        group(Opcode.METADATA_INDEX, lambda: each(self._metadata_indexes))
        summary_offset_start = summary_start + summary.count
        each(offsets)
        data = summary.end()
        # The footer's CRC covers the summary and the footer's fields before the CRC.
        footer_fields = (0 if not data else summary_start, summary_offset_start)
        head = RecordBuilder()
        head.write1(Opcode.FOOTER)
        head.write8(8 + 8 + 4)
        head.write8(footer_fields[0])
        head.write8(footer_fields[1])
        crc = zlib.crc32(head.end(), zlib.crc32(data))
        self._sink.write(data)
        Footer(summary_start=footer_fields[0], summary_offset_start=footer_fields[1],
               summary_crc=crc).write(self._records)
        self._write_records()
        self._sink.write(MCAP_MAGIC)

    def _copy_chunk_indexes(self, summary: RecordBuilder) -> None:
        handle = self._chunk_indexes
        handle.flush()
        handle.seek(0)
        while block := handle.read(1 << 20):
            summary.write(block)

    def close(self) -> None:
        """Let the chunk indexes' file go (the MCAP file is the sink's)."""
        self._chunk_indexes.close()


@dataclass
class _Topic:
    summary: TopicSummary
    channel_id: int
    written: int = 0


@dataclass
class _Totals:
    count: int = 0
    first: int | None = None
    last: int | None = None


class BagWriter:
    """Write one bag: ``folder/<folder name>_0.mcap``, and ``metadata.yaml`` on :meth:`close`.

    The MCAP file: header profile ``ros2``; one Schema per type (name ``pkg/msg/Type``,
    encoding ``ros2msg``, the full definition, see :mod:`sea_bagfile.definitions`); one
    Channel per topic (message encoding ``cdr``, metadata ``offered_qos_profiles`` and
    ``topic_type_hash``); messages in chunks without compression, each chunk followed by its
    message indexes; a ``rosbag2`` Metadata record (``serialized_metadata``) at open and at
    close; on close the summary (schemas, channels, Statistics, chunk indexes) and the
    footer.

    Crash safety: the file is written unbuffered, a whole chunk (with its message indexes)
    at a time, so after a ``kill -9`` every chunk completed before it is on disk and
    readable (:func:`sea_bagfile.reader.read_messages`); only the chunk being filled is
    lost. Chunks close when they reach ``chunk_size`` bytes, and
    :meth:`close_chunk_if_older` closes one that has held data for too long, so a slow topic
    does not sit in memory for minutes.

    Memory: what the writer keeps per message is counts and first/last times (per topic and
    in total); the chunk indexes the summary needs go to a file without a name in the bag
    folder as each chunk is written (:class:`_McapFile`), so a long recording does not grow
    the writer.

    Parameters
    ----------
    folder : str
        Bag folder to create.
    chunk_size : int > 0
        Chunk size [bytes] at which a chunk is written out.

    Raises
    ------
    BagFolderError
        If ``folder`` exists or its parent folder does not.
    OSError
        If the folder or the file cannot be created for another reason.
    """

    def __init__(self, folder: str, chunk_size: int = DEFAULT_CHUNK_SIZE):
        folder = os.path.normpath(folder)
        parent = os.path.dirname(os.path.abspath(folder))
        if os.path.lexists(folder):
            raise BagFolderError(f'{folder!r} already exists (a bag folder must be new)')
        if not os.path.isdir(parent):
            raise BagFolderError(f'the parent folder {parent!r} of {folder!r} does not exist')
        os.mkdir(folder)
        self.folder = folder
        self.file_name = f'{os.path.basename(folder)}_0.mcap'
        self.path = os.path.join(folder, self.file_name)
        self._sink = _FileSink(self.path)
        # Chunk CRCs on (Jazzy leaves them off): they let a reader check what a crash left.
        self._mcap = _McapFile(self._sink, chunk_size, folder)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._totals = _Totals()
        self._chunk_since: float | None = None   # monotonic time of the open chunk's first message
        self.closed = False
        self._mcap.start(profile='ros2', library=f'sea_bagfile/{__version__} (mcap-python)')
        self._write_metadata_record()

    # -- topics ------------------------------------------------------------------------------

    def add_topic(self, name: str, definition: MessageDefinition, offered_qos_profiles,
                  type_hash: str) -> int:
        """Register a topic (its schema once per type); return its channel id."""
        if name in self._topics:
            return self._topics[name].channel_id
        type_name = definition.type_name
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            schema_id = self._mcap.register_schema(type_name, definition.encoding,
                                                   definition.text.encode('utf-8'))
            self._schemas[type_name] = schema_id
        profiles = list(offered_qos_profiles)
        channel_id = self._mcap.register_channel(
            name, 'cdr', schema_id,
            {'offered_qos_profiles': qos_yaml_string(profiles), 'topic_type_hash': type_hash})
        self._topics[name] = _Topic(TopicSummary(name, type_name, profiles, type_hash),
                                    channel_id)
        return channel_id

    # -- messages ----------------------------------------------------------------------------

    def write(self, topic: str, log_time: int, publish_time: int, data: bytes,
              sequence: int = 0) -> None:
        """Add one serialized message (times in ns); raises if it cannot be written."""
        entry = self._topics[topic]
        before = self._sink.tell()
        self._mcap.add_message(entry.channel_id, log_time, data, publish_time, sequence)
        entry.written += 1
        totals = self._totals
        totals.count += 1
        if totals.first is None or log_time < totals.first:
            totals.first = log_time
        if totals.last is None or log_time > totals.last:
            totals.last = log_time
        if self._sink.tell() != before:
            self._chunk_since = None          # the chunk went out with this message
        elif self._chunk_since is None:
            self._chunk_since = time.monotonic()

    def close_chunk_if_older(self, max_age: float) -> bool:
        """Write out the open chunk if its first message is older than ``max_age`` [s]."""
        since = self._chunk_since
        if since is None or time.monotonic() - since < max_age:
            return False
        # The open chunk and its message indexes go out (the sink has nothing buffered).
        self._mcap.flush()
        self._chunk_since = None
        return True

    def written(self, topic: str) -> int:
        """Messages written on ``topic``."""
        entry = self._topics.get(topic)
        return entry.written if entry is not None else 0

    @property
    def message_count(self) -> int:
        return self._totals.count

    @property
    def bytes_written(self) -> int:
        """Bytes on disk so far (complete chunks)."""
        return self._sink.tell()

    # -- metadata and close ------------------------------------------------------------------

    def metadata(self) -> dict:
        """The metadata.yaml fields for what has been written so far."""
        totals = self._totals
        start = totals.first if totals.first is not None else 0
        duration = (totals.last - totals.first) if totals.first is not None else 0
        summaries = []
        for entry in self._topics.values():
            entry.summary.message_count = entry.written
            summaries.append(entry.summary)
        return bag_metadata(summaries, self.file_name, start, duration, totals.count)

    def add_parameter_snapshot(self, node: str, time_ns: int, values: dict) -> None:
        """A Metadata record ``sea_parameters``: every parameter of ``node`` at ``time_ns``.

        The bag's topics carry a parameter only when it changes (``/parameter_events``); what
        a node was started with (``--params-file``, ``-p``) is in no message. The record maps
        ``node`` (fully qualified name), ``time_ns`` (the recorder's ROS time, sim time in
        lockstep) and ``parameters`` (JSON of ``{name: value}``) as MCAP metadata strings;
        rosbag2 reads only its own ``rosbag2`` record and leaves others alone.
        """
        if self.closed:
            return
        self._mcap.add_metadata(PARAMETER_SNAPSHOT, {
            'node': node, 'time_ns': str(int(time_ns)),
            'parameters': json.dumps(values, sort_keys=True)})

    def _write_metadata_record(self) -> None:
        self._mcap.add_metadata('rosbag2',
                                {'serialized_metadata': serialized_metadata(self.metadata())})

    def close(self) -> dict:
        """Finish the MCAP file (summary, footer) and write metadata.yaml; return its fields."""
        if self.closed:
            return self.metadata()
        self.closed = True
        try:
            self._mcap.flush()
            self._write_metadata_record()
            self._mcap.finish()
        finally:
            self._sink.close()
            self._mcap.close()
        metadata = self.metadata()
        path = os.path.join(self.folder, 'metadata.yaml')
        temporary = path + '.part'
        with open(temporary, 'w', encoding='utf-8') as handle:
            handle.write(metadata_yaml(metadata))
        os.replace(temporary, path)
        return metadata

