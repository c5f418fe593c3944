"""FixedLayout: serialized messages written in place give what serialize_message gives."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from sea_msgs.msg import ControllerState, JointTorque, MotorCurrentCommand, PlantGroundTruth
from sea_plant_sim_node.messages import TRUTH_FIELDS
from sea_ros_common.cdr import FixedLayout, KnownLayouts

NAMES = {1: ['sea_joint'], 3: ['hip', 'knee_pitch', 'a'], 25: [f'joint{j:03d}' for j in range(25)]}
TYPES = {JointState: ('position', 'velocity', 'effort'), JointTorque: ('torque',),
         MotorCurrentCommand: ('current',), PlantGroundTruth: TRUTH_FIELDS}


def _fields(msg):
    """Every field's value, arrays as lists and sub-messages as tuples (for ==)."""
    out = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            value = _fields(value)
        elif not isinstance(value, (str, int, float)):
            value = list(value)
        out.append((name, value))
    return tuple(out)


@pytest.mark.parametrize('n', sorted(NAMES))
@pytest.mark.parametrize('msg_type', list(TYPES), ids=lambda t: t.__name__)
def test_written_in_place_is_what_serialize_message_gives(msg_type, n):
    fields = TYPES[msg_type]
    template = msg_type(name=NAMES[n], **{field: [0.0] * n for field in fields})
    template.header.frame_id = 'base' if n == 3 else ''
    layout = FixedLayout(template, fields)
    rng = np.random.default_rng(n)
    for step in range(5):
        values = [rng.normal(size=n) * 10.0 ** rng.integers(-300, 300) for _ in fields]
        values[0][0] = (math.nan, -0.0, math.inf, 5e-324, 1.0)[step]
        stamp = int(rng.integers(0, 2 ** 31)) * 1_000_000_000 + int(rng.integers(0, 10 ** 9))
        for view, value in zip(layout.views, values):
            view[...] = value
        layout.set_stamp(stamp)
        expected = msg_type(name=NAMES[n], **{f: v.tolist() for f, v in zip(fields, values)})
        expected.header.frame_id = template.header.frame_id
        expected.header.stamp.sec, expected.header.stamp.nanosec = divmod(stamp, 10 ** 9)
        payload = layout.payload()
        assert len(payload) == len(serialize_message(expected))
        for got in (deserialize_message(payload, msg_type), layout.message()):
            # Bit for bit (NaN and -0.0 too): the arrays' bytes; then every other field.
            for field in fields:
                assert np.asarray(getattr(got, field)).tobytes() == \
                    np.asarray(getattr(expected, field)).tobytes()
            assert [f for f in _fields(got) if f[0] not in fields] == \
                [f for f in _fields(expected) if f[0] not in fields]


def test_a_float_fills_an_array_of_one_and_a_payload_is_a_copy():
    layout = FixedLayout(MotorCurrentCommand(name=['sea_joint'], current=[0.0]), ('current',))
    layout.views[0][...] = 1.5
    first = layout.payload()
    layout.views[0][...] = -2.0
    assert deserialize_message(first, MotorCurrentCommand).current.tolist() == [1.5]
    assert layout.message().current.tolist() == [-2.0]
    with pytest.raises(ValueError):
        layout.views[0][...] = np.zeros(2)          # not its length: nothing written
    assert layout.message().current.tolist() == [-2.0]


def test_a_stamp_alone_and_empty_arrays():
    clock = FixedLayout(Clock(), stamp='clock')
    clock.set_stamp(3_000_000_123)
    assert deserialize_message(clock.payload(), Clock).clock == Time(sec=3, nanosec=123)
    # A stamp of an int32 sec and a nanosec of 1e9 or more is written normalized; beyond
    # int32, the nearest instant it holds.
    top = 2 ** 31 - 1
    for nanoseconds, expected in (((top - 1) * 10 ** 9 + 1_500_000_000, (top, 500_000_000)),
                                  (top * 10 ** 9 + 4_294_967_295, (top, 999_999_999)),
                                  (-2 ** 31 * 10 ** 9 - 1, (-2 ** 31, 0)),
                                  (-1, (-1, 999_999_999))):
        clock.set_stamp(nanoseconds)
        got = deserialize_message(clock.payload(), Clock).clock
        assert (got.sec, got.nanosec) == expected
    empty = FixedLayout(JointState(name=[], position=[]), ('position', 'velocity'))
    empty.set_stamp(7)
    got = empty.message()
    assert list(got.position) == [] and got.header.stamp.nanosec == 7


@pytest.mark.parametrize('n', sorted(NAMES))
def test_bool_arrays_and_a_scalar_beside_them(n):
    """ControllerState as the controller lays it out: float64 arrays, two bool arrays
    between them, the fixed time_step scalar."""
    doubles = ('reference_position', 'position', 'current_unlimited', 'kpi', 'kdi')
    template = ControllerState(name=NAMES[n], time_step=2e-4, **{f: [0.0] * n for f in doubles},
                               saturated=[False] * n, dob_enabled=[False] * n)
    layout = FixedLayout(template, doubles, bools=('saturated', 'dob_enabled'))
    rng = np.random.default_rng(n)
    for _ in range(4):
        values = [rng.normal(size=n) for _ in doubles]
        flags = [rng.random(n) < 0.5, rng.random(n) < 0.5]
        for view, value in zip(layout.views + layout.bool_views, values + flags):
            view[...] = value
        layout.set_stamp(123_456_789_012)
        got = layout.message()
        for field, value in zip(doubles + ('saturated', 'dob_enabled'), values + flags):
            assert np.asarray(getattr(got, field)).tolist() == value.tolist()
        assert got.time_step == 2e-4 and list(got.name) == NAMES[n]
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (123, 456_789_012)


def test_known_layouts_read_only_what_they_learnt_and_read_it_right():
    names = NAMES[25]
    fields = ('position', 'velocity', 'effort')
    layout = FixedLayout(JointState(name=names, **{f: [0.0] * 25 for f in fields}), fields)
    reader = KnownLayouts(layout)
    sender = FixedLayout(JointState(name=names, **{f: [0.0] * 25 for f in fields}), fields)
    rng = np.random.default_rng(1)

    def fill(target):
        for view in target.views:
            view[...] = rng.normal(size=len(view))
        target.set_stamp(int(rng.integers(0, 2 ** 62)) % (2 ** 31 * 10 ** 9))
        return target.payload()

    first = fill(sender)
    assert reader.read(first) is None               # not learnt yet
    assert reader.learn(first, deserialize_message(first, JointState))
    read_fast = 0
    for k in range(60):
        if k % 3 == 0:
            # rclpy's own serialization: its padding may differ message to message.
            msg = JointState(name=names, **{f: rng.normal(size=25).tolist() for f in fields})
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(rng.integers(0, 2 ** 31)), 7
            data = serialize_message(msg)
        else:
            data = fill(sender)
        expected = deserialize_message(data, JointState)
        got = reader.read(data)
        if got is None:
            assert k % 3 == 0
            reader.learn(data, expected)
            continue
        read_fast += 1
        stamp, arrays = got
        assert stamp == expected.header.stamp.sec * 10 ** 9 + expected.header.stamp.nanosec
        for field, array in zip(fields, arrays):
            assert array.tobytes() == np.asarray(getattr(expected, field)).tobytes()
    assert read_fast >= 40
    # Other names (the same lengths, another order), other lengths, a learnt layout's
    # bytes with a name changed: never read.
    swapped = FixedLayout(JointState(name=names[1:] + names[:1],
                                     **{f: [0.0] * 25 for f in fields}), fields)
    shorter = FixedLayout(JointState(name=names, position=[0.0] * 25, velocity=[0.0] * 25),
                          fields)
    for other in (swapped, shorter):
        data = fill(other)
        assert reader.read(data) is None
    data = bytearray(fill(sender))
    where = bytes(data).find(b'joint007')
    data[where + 7] = ord('8')
    assert reader.read(bytes(data)) is None
    # take(): read in place, or deserialized (a message), or refused by the serializer.
    assert reader.take(fill(sender))[0] is not None
    key, msg = reader.take(serialize_message(JointState(name=['other'])))
    assert key is None and list(msg.name) == ['other']
    assert reader.take(b'\x00\x01\x00\x00\xff\xff') == (None, None)
    # A message whose values are not where the layout has them is not learnt.
    wrong = deserialize_message(first, JointState)
    wrong.position[3] += 1.0
    assert not KnownLayouts(layout).learn(first, wrong)
    reversed_names = FixedLayout(JointState(name=names[::-1], **{f: [0.0] * 25 for f in fields}),
                                 fields)
    assert not KnownLayouts(reversed_names).learn(first, deserialize_message(first, JointState))


def test_a_field_that_is_not_an_array_of_the_kind_is_refused_by_name():
    """The offsets come from sea_bagfile.layout (the .msg definitions): a field of another
    type, or none of that name, is a ValueError naming it."""
    template = ControllerState(name=['a'], position=[0.0], saturated=[False])
    with pytest.raises(ValueError, match=r"ControllerState\.saturated is not a float64 array"):
        FixedLayout(template, ('saturated',))
    with pytest.raises(ValueError, match=r"ControllerState\.position is not a bool array"):
        FixedLayout(template, (), bools=('position',))
    with pytest.raises(ValueError, match="ControllerState: no field 'nothing'"):
        FixedLayout(template, ('nothing',))
    with pytest.raises(ValueError, match=r"ControllerState\.time_step is not a builtin_"):
        FixedLayout(template, ('position',), stamp='time_step')
