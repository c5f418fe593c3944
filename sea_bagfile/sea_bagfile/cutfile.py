"""Reading an MCAP file record by record, also one a crash cut short (mcap only, no ROS).

``mcap.reader.make_reader(f).iter_messages()`` needs the footer and the summary and raises on
a cut file. :class:`CompleteRecords` reads the records one after the other with mcap's
``StreamReader`` instead and stops quietly at the first incomplete record: every record of a
complete chunk is handed over, none of the cut one. (``StreamReader`` alone hands a cut
chunk's leading messages over, the last of them truncated, because a short read is not an
error there: hence the length and CRC checks of :func:`chunk_complete`.)
"""

from __future__ import annotations

import struct
import zlib
from typing import BinaryIO, Iterator

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

__all__ = ['CompleteRecords', 'chunk_complete', 'CUT_ERRORS', 'PARAMETER_SNAPSHOT']

#: Name of the MCAP Metadata records in which sea_record keeps a node's parameters
#: (:meth:`sea_bagfile.writer.BagWriter.add_parameter_snapshot`).
PARAMETER_SNAPSHOT = 'sea_parameters'

#: What a cut record raises inside mcap's readers.
CUT_ERRORS = (McapError, struct.error, ValueError, EOFError, MemoryError, IndexError)


def chunk_complete(chunk: Chunk) -> bool:
    """A chunk read whole: all its bytes there and, when it has one, its CRC right."""
    if chunk.compression == '':
        if len(chunk.data) != chunk.uncompressed_size:
            return False
        if chunk.uncompressed_crc:
            return zlib.crc32(chunk.data) == chunk.uncompressed_crc
    return True


class CompleteRecords:
    """The Schema, Channel, Message and Metadata records of a file, in order, up to a cut.

    Iterate once; afterwards :attr:`cut` says whether the file ended in an incomplete record.

    Parameters
    ----------
    handle : binary file
        Open at the start of the file.
    """

    def __init__(self, handle: BinaryIO):
        self._handle = handle
        self.cut = False

    def __iter__(self) -> Iterator[Schema | Channel | Message | Metadata]:
        records = StreamReader(self._handle, emit_chunks=True).records
        while True:
            try:
                record = next(records)
                if isinstance(record, Chunk):
                    if not chunk_complete(record):
                        self.cut = True
                        return
                    contents = breakup_chunk(record)
                else:
                    contents = [record]
            except StopIteration:
                return
            except CUT_ERRORS:
                self.cut = True
                return
            for item in contents:
                if isinstance(item, (Schema, Channel, Message, Metadata)):
                    yield item
