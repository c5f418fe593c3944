"""The bag writer keeps nothing per message: its memory stays flat however long it records
(mcap's Writer keeps an object per chunk, some 2 bytes a recorded message), and the file it
writes is what mcap reads, its summary indexing every chunk. The soak's growth per message
(sea_bringup.bench.soak) is checked here too; a recorded run is in test_recorder.py.
"""

from __future__ import annotations

import gc
import os
import tracemalloc

import pytest
from mcap.reader import make_reader

from sea_bagfile.definitions import MessageDefinition
from sea_bagfile.reader import read_messages
from sea_bagfile.writer import BagWriter
from sea_bringup.bench.soak import growth_per_message

TOPICS = [f'/topic_{k}' for k in range(6)]


def _writer(folder, chunk_size):
    writer = BagWriter(str(folder), chunk_size=chunk_size)
    for k, topic in enumerate(TOPICS):
        writer.add_topic(topic, MessageDefinition(f'pkg/msg/T{k}', 'ros2msg', 'float64 x', ()),
                         [], '')
    return writer


def _write(writer, first, count, payload=b'\x00' * 96):
    for k in range(first, first + count):
        writer.write(TOPICS[k % len(TOPICS)], k * 1000, k * 1000, payload, k + 1)


def test_the_writer_keeps_no_memory_per_message(tmp_path):
    """Small chunks (about 8 messages each), so that any per-chunk object would show: the
    traced memory grows by less than 0.05 bytes a message over 30,000 messages (mcap's Writer
    keeps a ChunkIndex of some 1.2 KB per chunk, about 150 bytes a message here)."""
    writer = _writer(tmp_path / 'bag', chunk_size=1024)
    _write(writer, 0, 2000)        # the first chunks, the first of each topic
    gc.collect()
    tracemalloc.start()
    try:
        _write(writer, 2000, 1000)
        gc.collect()
        before = tracemalloc.get_traced_memory()[0]
        _write(writer, 3000, 30000)
        gc.collect()
        after = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    writer.close()
    per_message = (after - before) / 30000
    assert per_message < 0.05, f'{after - before} bytes kept over 30000 messages'


def test_the_summary_indexes_every_chunk_and_no_file_is_left_beside_the_bag(tmp_path):
    """The chunk indexes read back at close are the summary's: one per chunk, in the order the
    chunks were written, each pointing at its chunk (mcap reads every message through them);
    the file they wait in has no name in the folder, during the recording and after."""
    folder = tmp_path / 'bag'
    writer = _writer(folder, chunk_size=1024)
    _write(writer, 0, 5000)
    assert sorted(os.listdir(folder)) == ['bag_0.mcap']
    writer.close()
    assert sorted(os.listdir(folder)) == ['bag_0.mcap', 'metadata.yaml']
    with open(folder / 'bag_0.mcap', 'rb') as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        indexes = summary.chunk_indexes
        assert len(indexes) == summary.statistics.chunk_count > 500
        offsets = [index.chunk_start_offset for index in indexes]
        assert offsets == sorted(offsets) and len(set(offsets)) == len(offsets)
        assert [index.message_start_time for index in indexes] == sorted(
            index.message_start_time for index in indexes)
        times = [message.log_time for _, _, message in reader.iter_messages()]
    assert times == [k * 1000 for k in range(5000)]
    assert len(list(read_messages(str(folder / 'bag_0.mcap')))) == 5000


def test_an_empty_bag_closes_with_an_empty_chunk_index(tmp_path):
    writer = _writer(tmp_path / 'bag', chunk_size=1024)
    writer.close()
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as handle:
        summary = make_reader(handle).get_summary()
    assert summary.chunk_indexes == [] and summary.statistics.message_count == 0


@pytest.mark.parametrize('samples, warmup, messages, seconds, expected', [
    # 1 MiB over the last 40 of 60 s, 6e6 messages in 60 s: 4e6 in the window.
    ([70.0, 71.0, 72.0, 72.25, 72.5, 72.75, 73.0], 20.0, 6_000_000, 60.0, 2 ** 20 / 4e6),
    ([70.0, 71.0, 71.0, 71.0], 10.0, 3_000_000, 30.0, 0.0),
    ([70.0, 71.0, 72.0], 20.0, 2_000_000, 20.0, None),      # one sample after the warm-up
    ([70.0, 70.0, 70.0], 0.0, 0, 20.0, None),               # nothing recorded
])
def test_growth_per_message_counts_only_after_the_warm_up(samples, warmup, messages, seconds,
                                                          expected):
    value = growth_per_message(samples, 10.0, warmup, messages, seconds)
    assert value == (None if expected is None else pytest.approx(expected))
