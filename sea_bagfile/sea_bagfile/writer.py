"""A rosbag2 bag with MCAP storage, written as rosbag2 on Jazzy writes it (no ROS needed).

``BagWriter(folder)`` creates ``folder/`` (which must not exist; its parent must) holding
``<folder name>_0.mcap`` and, on :meth:`BagWriter.close`, ``metadata.yaml``. It is the
recorder's writer, kept free of ROS so that tests and the benchmark write bags the same
way; the MCAP layout and its crash safety are in :class:`BagWriter`.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass

from mcap.writer import CompressionType, Writer

from . import __version__
from .bagformat import TopicSummary, bag_metadata, metadata_yaml, qos_yaml_string, \
    serialized_metadata
from .cutfile import PARAMETER_SNAPSHOT
from .definitions import MessageDefinition

__all__ = ['BagWriter', 'BagFolderError', 'DEFAULT_CHUNK_SIZE', 'PARAMETER_SNAPSHOT']

#: Smaller than Jazzy's 768 KiB, so that a crash loses little: about 70 lockstep steps of the
#: stack's topics.
DEFAULT_CHUNK_SIZE = 64 * 1024


class BagFolderError(ValueError):
    """The bag folder cannot be created (it exists, or its parent does not)."""


class _FileSink:
    """An unbuffered file for mcap's Writer: every write reaches the OS at once.

    The Writer hands over whole records (a chunk, its message indexes, a metadata record),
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
        self._mcap = Writer(self._sink, chunk_size=chunk_size, compression=CompressionType.NONE)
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
        # Writer.flush() writes out the open chunk and its message indexes (the sink's own
        # flush is a no-op: every write already reached the OS).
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
        metadata = self.metadata()
        path = os.path.join(self.folder, 'metadata.yaml')
        temporary = path + '.part'
        with open(temporary, 'w', encoding='utf-8') as handle:
            handle.write(metadata_yaml(metadata))
        os.replace(temporary, path)
        return metadata

