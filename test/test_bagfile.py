"""The bag library sea_bagfile: its columnar reader against mcap-ros2-support, field by field.

``test/data/fig9_head`` is a recorded bag: the first 30 messages of each topic (4 of
/diagnostics) of a ``sea_study`` run of config/experiments/fig9.yaml, their recorded bytes,
times, schemas and channel metadata copied by ``sea_bagfile.writer.BagWriter`` (8 KiB chunks,
so that it has several; ``tools/head_of_bag.py`` makes it). mcap-ros2-support decodes each message alone; the columnar reader
must give the same values, every field of every message.
"""

import os
import pathlib
import shutil

import numpy as np
import pytest
from mcap.writer import CompressionType, IndexType, Writer

from sea_bagfile.columnar import columns, decode_each, fixed_layout
from sea_bagfile.reader import BagError, read_file
from sea_bagfile.stamps import stamp_ns, stamps_ns

HERE = pathlib.Path(__file__).resolve().parent
TINY = HERE / 'data' / 'fig9_head' / 'fig9_head_0.mcap'

#: The stack's fixed-layout topics of the bag: read in bulk, not message by message.
FIXED = ('/joint_states', '/controller_state', '/external_torque', '/motor_current_command',
         '/spring_torque', '/sea_plant_sim_node/ground_truth', '/clock')


def _reference(message, prefix=''):
    """``{path: value}`` of an mcap-ros2-support message, walked through its ``__slots__``."""
    values = {}
    for name in message.__slots__:
        value = getattr(message, name)
        path = prefix + name
        if hasattr(value, '__slots__'):
            values.update(_reference(value, path + '.'))
        elif isinstance(value, str):
            values[path] = value.encode('utf-8')
        elif isinstance(value, (list, tuple)) and value and \
                (hasattr(value[0], '__slots__') or isinstance(value[0], str)):
            for index, element in enumerate(value):
                if isinstance(element, str):
                    values[f'{path}[{index}]'] = element.encode('utf-8')
                else:
                    values.update(_reference(element, f'{path}[{index}].'))
        elif isinstance(value, (list, tuple, bytes)):
            values[path] = np.asarray(list(value))
        else:
            values[path] = value
    return values


def _assert_same(cols, decoded, topic):
    rows = [_reference(message) for message in decoded]
    assert sorted(cols) == sorted(rows[0]), topic
    for name, column in cols.items():
        assert len(column) == len(rows), (topic, name)
        for index, row in enumerate(rows):
            expected, got = row[name], column[index]
            if isinstance(expected, np.ndarray):
                assert np.array_equal(np.asarray(got), expected), (topic, name, index)
            else:
                assert got == expected, (topic, name, index, got, expected)


def _payloads(path=TINY):
    contents = read_file(str(path))
    return {p.channel.topic: p for p in contents.payloads.values()}


def test_the_bag_has_the_stacks_topics():
    topics = _payloads()
    assert set(FIXED) <= set(topics)
    assert {'/parameter_events', '/rosout', '/diagnostics'} <= set(topics)


@pytest.mark.parametrize('topic', FIXED)
def test_fixed_layout_columns_equal_mcap_ros2_field_by_field(topic):
    payloads = _payloads()[topic]
    assert fixed_layout(payloads), f"{topic} was not read in bulk"
    _assert_same(columns(payloads), decode_each(payloads), topic)


@pytest.mark.parametrize('topic', ['/parameter_events', '/rosout', '/diagnostics'])
def test_other_topics_fall_back_to_mcap_ros2(topic):
    payloads = _payloads()[topic]
    decoded = decode_each(payloads)
    cols = columns(payloads)
    first = _reference(decoded[0])
    # The columns of the first message hold its values (a field other messages lack is None;
    # an empty string or message sequence has no column, its elements would be its columns).
    for name, value in first.items():
        if name not in cols:
            assert isinstance(value, np.ndarray) and value.size == 0, (topic, name)
            continue
        got = cols[name][0]
        assert np.array_equal(np.asarray(got), np.asarray(value)), (topic, name)


def test_joint_states_in_bulk_are_the_recorded_numbers():
    cols = columns(_payloads()['/joint_states'])
    assert cols['position'].shape == (30, 1) and cols['position'].dtype == np.float64
    assert set(cols['name[0]'].tolist()) == {b'sea_joint'}
    stamps = cols['header.stamp.sec'].astype(np.int64) * 10**9 + cols['header.stamp.nanosec']
    assert np.all(np.diff(stamps) > 0)


def _write(folder, messages, compression=CompressionType.NONE, index_types=IndexType.ALL,
           chunk_size=4096):
    """An .mcap of ``messages`` [(schema, channel, log, publish, data)] with mcap's Writer."""
    path = os.path.join(folder, 'out.mcap')
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=chunk_size, compression=compression,
                        index_types=index_types)
        writer.start(profile='ros2')
        ids = {}
        for schema, channel, log_time, publish_time, data in messages:
            if channel.topic not in ids:
                schema_id = writer.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.topic] = writer.register_channel(channel.topic, 'cdr', schema_id)
            writer.add_message(ids[channel.topic], log_time, data, publish_time)
        writer.finish()
    return path


def _messages():
    out = []
    for payloads in _payloads().values():
        for index, data in enumerate(payloads):
            out.append((payloads.starts[index], payloads.schema, payloads.channel,
                        int(payloads.log_times[index]), int(payloads.publish_times[index]),
                        data))
    out.sort(key=lambda item: item[0])
    return [item[1:] for item in out]


@pytest.mark.parametrize('compression,index_types', [
    (CompressionType.ZSTD, IndexType.ALL),
    (CompressionType.LZ4, IndexType.ALL),
    (CompressionType.NONE, IndexType.CHUNK),      # chunk indexes, no message indexes
])
def test_compressed_or_unindexed_chunks_read_the_same(tmp_path, compression, index_types):
    path = _write(str(tmp_path), _messages(), compression, index_types)
    again = _payloads(path)
    for topic, payloads in _payloads().items():
        assert list(again[topic]) == list(payloads), topic
        assert np.array_equal(again[topic].log_times, payloads.log_times)
        assert np.array_equal(again[topic].publish_times, payloads.publish_times)


def test_a_cut_file_gives_its_complete_chunks(tmp_path):
    data = TINY.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(0.6 * len(data))])
    contents = read_file(str(cut))
    assert not contents.complete and contents.cut
    whole = _payloads()
    assert 0 < contents.message_count < sum(len(p) for p in whole.values())
    for payloads in contents.payloads.values():
        topic = payloads.channel.topic
        assert list(payloads) == list(whole[topic])[:len(payloads)], topic
        assert np.array_equal(payloads.log_times, whole[topic].log_times[:len(payloads)])


def test_messages_of_different_lengths_are_decoded_one_by_one(tmp_path):
    """A frame_id that changes length: no common layout; the columns stay right."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    schema = _payloads()['/joint_states'].schema
    channel = _payloads()['/joint_states'].channel
    messages = []
    for k, frame in enumerate(['a', 'bb', 'ccc', '']):
        msg = JointState(name=['j1', 'joint2'], position=[k + 0.5, -k * 1.0],
                         velocity=[1.0, 2.0], effort=[])
        msg.header.frame_id = frame
        msg.header.stamp.sec = k
        messages.append((schema, channel, k, k, serialize_message(msg)))
    payloads = _payloads(_write(str(tmp_path), messages))['/joint_states']
    assert not fixed_layout(payloads)
    cols = columns(payloads)
    _assert_same(cols, decode_each(payloads), '/joint_states')
    assert cols['position'].shape == (4, 2) and cols['effort'].shape == (4, 0)


def test_same_length_but_other_string_lengths_are_not_read_in_bulk(tmp_path):
    """frame_id 'a' + joint 'bcd' and frame_id 'abc' + joint 'b': one message length, two
    layouts; the string lengths tell them apart."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    schema = _payloads()['/joint_states'].schema
    channel = _payloads()['/joint_states'].channel
    messages = []
    for k, (frame, joint) in enumerate([('a', 'bcd'), ('abc', 'b'), ('a', 'bcd')]):
        msg = JointState(name=[joint], position=[k + 0.25], velocity=[-1.0], effort=[2.0 * k])
        msg.header.frame_id = frame
        messages.append((schema, channel, k, k, serialize_message(msg)))
    assert len({len(data) for *_, data in messages}) == 1
    payloads = _payloads(_write(str(tmp_path), messages))['/joint_states']
    assert not fixed_layout(payloads)
    _assert_same(columns(payloads), decode_each(payloads), '/joint_states')
    # One of them alone is read in bulk.
    os.mkdir(tmp_path / 'one')
    assert fixed_layout(_payloads(_write(str(tmp_path / 'one'), messages[:1]))['/joint_states'])


def test_float64_and_several_joints_in_bulk(tmp_path):
    """std_msgs/Float64 and a JointState of three joints, serialized by rclpy."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from sea_bagfile.definitions import message_definition
    from mcap.records import Channel, Schema
    messages = []
    for type_name, topic, make in (
            ('std_msgs/msg/Float64', '/x', lambda k: Float64(data=k * 0.1 - 3.0)),
            ('sensor_msgs/msg/JointState', '/js', lambda k: JointState(
                name=['a', 'b', 'c'], position=[k, 2.0 * k, 3.0 * k], velocity=[],
                effort=[0.5, 0.25, -k]))):
        definition = message_definition(type_name)
        assert definition.encoding == 'ros2msg', type_name
        schema = Schema(id=0, name=type_name, encoding='ros2msg',
                        data=definition.text.encode('utf-8'))
        channel = Channel(id=0, topic=topic, message_encoding='cdr', schema_id=0, metadata={})
        messages += [(schema, channel, k, k, serialize_message(make(k))) for k in range(50)]
    found = _payloads(_write(str(tmp_path), messages))
    for topic in ('/x', '/js'):
        assert fixed_layout(found[topic]), topic
        _assert_same(columns(found[topic]), decode_each(found[topic]), topic)
    assert np.allclose(columns(found['/x'])['data'], np.arange(50) * 0.1 - 3.0)


def test_stamps_in_bulk_equal_one_by_one():
    for payloads in _payloads().values():
        bulk = stamps_ns(payloads.buffer, payloads.starts, payloads.lengths)
        single = [stamp_ns(data) for data in payloads]
        assert [s if s is not None else -1 for s in single] == bulk.tolist()
    short = np.frombuffer(b'\x00\x01\x00\x00\xff\xff\xff\xff\x01\x00\x00\x00' b'\x00\x01\x00',
                          dtype=np.uint8)
    assert stamps_ns(short, np.array([0, 12]), np.array([12, 3])).tolist() == [-1, -1]
    assert stamp_ns(short[:12].tobytes()) is None      # negative seconds: no stamp


def test_not_an_mcap_file_is_a_one_line_error(tmp_path):
    path = tmp_path / 'x.mcap'
    path.write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match=r"x\.mcap' is not an MCAP file"):
        read_file(str(path))


def test_the_writer_uses_only_public_mcap_api():
    import sea_bagfile
    folder = os.path.dirname(sea_bagfile.__file__)
    for name in os.listdir(folder):
        if name.endswith('.py'):
            text = pathlib.Path(folder, name).read_text(encoding='utf-8')
            assert '_Writer__' not in text, name


def test_the_tiny_bag_is_a_rosbag2_folder(tmp_path):
    from sea_bagfile.reader import locate_bag
    copy = tmp_path / 'bag'
    shutil.copytree(TINY.parent, copy)
    bag = locate_bag(str(copy))
    assert bag.metadata['message_count'] == 264 and len(bag.files) == 1


def _exec_depends(package):
    import xml.etree.ElementTree as ElementTree
    root = ElementTree.parse(HERE.parent / package / 'package.xml').getroot()
    return [element.text.strip() for element in root.iter('exec_depend')]


@pytest.mark.parametrize('package', ['sea_analysis', 'sea_bagfile'])
def test_package_xml_needs_no_ros_client_library(package):
    """The analysis installs without rclpy: no rclpy and no message package among its
    exec_depends, nor among those of the workspace packages it depends on."""
    seen, todo, found = set(), [package], []
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        for dependency in _exec_depends(name):
            if dependency == 'rclpy' or dependency.endswith('_msgs') or \
                    dependency.endswith('_interfaces'):
                found.append(f'{name}: {dependency}')
            if (HERE.parent / dependency / 'package.xml').is_file():
                todo.append(dependency)
    assert not found and 'sea_bagfile' in seen, found
