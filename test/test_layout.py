"""The one CDR layout finder (sea_bagfile.layout) and the one .msg parser
(sea_bagfile.definitions): offsets against rclpy's serializer, field by field, and the
parser's grammar line by line."""

import numpy as np
import pytest

from sea_bagfile.definitions import DefinitionError, Field, msg_fields, parse_definition
from sea_bagfile.layout import LayoutError, find_layout, message_layout, stamp_offset


def _value(msg, path):
    """The value at field path ``path`` (``a.b[2].c``) of a Python message."""
    for part in path.split('.'):
        name, _, index = part.partition('[')
        msg = getattr(msg, name)
        if index:
            msg = msg[int(index[:-1])]
    return msg


def _messages():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import WrenchStamped
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
    from sensor_msgs.msg import Imu, JointState

    from sea_msgs.msg import ControllerState
    rng = np.random.default_rng(3)
    joints = JointState(name=['a', 'knee_pitch', 'hip'], position=rng.normal(size=3).tolist(),
                        velocity=[], effort=rng.normal(size=3).tolist())
    joints.header.frame_id = 'base_link'
    joints.header.stamp.sec, joints.header.stamp.nanosec = 17, 999_999_999
    wrench = WrenchStamped()
    wrench.wrench.torque.z, wrench.wrench.force.x = -2.5, 1e-300
    imu = Imu()
    imu.orientation_covariance = rng.normal(size=9).tolist()
    imu.linear_acceleration.y = 9.81
    state = ControllerState(name=['x', 'yy'], time_step=2e-4, position=[1.0, -1.0],
                            saturated=[True, False], dob_enabled=[False, True],
                            kpi=[100.0, 200.0])
    status = DiagnosticStatus(level=b'\x02', name='loop', message='late',
                              hardware_id='hw', values=[KeyValue(key='k', value='vvv')])
    diagnostics = DiagnosticArray(status=[status, DiagnosticStatus(name='n')])
    event = ParameterEvent(node='/sea_control_node', new_parameters=[Parameter(
        name='Kpi', value=ParameterValue(type=3, double_value=150.0))])
    return [('sensor_msgs/msg/JointState', joints), ('geometry_msgs/msg/WrenchStamped', wrench),
            ('sensor_msgs/msg/Imu', imu), ('sea_msgs/msg/ControllerState', state),
            ('diagnostic_msgs/msg/DiagnosticArray', diagnostics),
            ('rcl_interfaces/msg/ParameterEvent', event)]


@pytest.mark.parametrize('type_name, msg', _messages(), ids=lambda x: str(x).split('/')[-1])
def test_every_field_is_where_rclpy_serializes_it(type_name, msg):
    """Read every slot of the layout from rclpy's bytes: each value is the message's own."""
    from rclpy.serialization import serialize_message
    data = serialize_message(msg)
    layout = message_layout(type_name, data)
    assert layout.complete and layout.order == '<'
    # rmw_serialize sizes its buffer by an estimate: it may end in bytes of no field.
    assert layout.size <= len(data)
    assert layout.slots, type_name
    for slot in layout.slots:
        count = 1 if slot.count is None else slot.count
        got = np.frombuffer(data, dtype=slot.format, count=count, offset=slot.offset)
        expected = _value(msg, slot.name)
        if slot.format.startswith('S'):
            assert got[0].decode() == expected, slot
        elif isinstance(expected, bytes):
            assert got.tobytes() == expected, slot
        else:
            assert np.asarray(got if slot.count is not None else got[0]).tolist() == \
                np.asarray(expected).tolist(), slot


def test_a_layout_without_bytes_stops_at_the_first_string():
    layout = message_layout('sensor_msgs/msg/JointState')
    assert not layout.complete
    assert [(s.name, s.offset) for s in layout.slots] == \
        [('header.stamp.sec', 4), ('header.stamp.nanosec', 8)]
    with pytest.raises(LayoutError, match="no field 'position'"):
        layout.slot('position')
    wrench = message_layout('std_msgs/msg/Float64')
    assert wrench.complete and [(s.name, s.format, s.offset) for s in wrench.slots] == \
        [('data', '<f8', 4)]


def test_alignment_counts_from_the_end_of_the_encapsulation_header():
    types = parse_definition('p/msg/T', 'uint8 a\nfloat64 b\nstd_msgs/Empty e\nint16 c\n'
                             'float32[2] d\n' + '=' * 80 + '\nMSG: std_msgs/Empty\n')
    layout = find_layout(types, 'p/T')
    # a at 4; b aligned to 8 after the header: 12; the empty message one byte (rosidl's
    # structure_needs_at_least_one_member) at 20; c aligned to 2: 22; d aligned to 4: 24.
    assert [(s.name, s.offset, s.count) for s in layout.slots] == \
        [('a', 4, None), ('b', 12, None), ('c', 22, None), ('d', 24, 2)]
    assert layout.size == 32 and layout.complete
    big = find_layout(types, 'p/T', b'\x00\x00\x00\x00' + bytes(28))
    assert big.order == '>' and big.slots[1].format == '>f8'


@pytest.mark.parametrize('data, match', [(b'\x00\x07\x00\x00' + bytes(28), 'not a CDR message'),
                                         (b'\x00\x01\x00\x00' + bytes(20), 'shorter than')])
def test_bytes_that_do_not_fit_are_refused(data, match):
    types = parse_definition('p/msg/T', 'uint8 a\nfloat64 b\nfloat64[2] d\n')
    with pytest.raises(LayoutError, match=match):
        find_layout(types, 'p/T', data)


def test_stamp_offset_of_a_leading_time_only():
    for type_name in ('sensor_msgs/msg/JointState', 'sea_msgs/msg/ControllerState',
                      'rosgraph_msgs/msg/Clock', 'rcl_interfaces/msg/Log',
                      'geometry_msgs/msg/WrenchStamped'):
        assert stamp_offset(type_name) == 4, type_name
    for type_name in ('std_msgs/msg/Float64', 'builtin_interfaces/msg/Time',
                      'std_msgs/msg/Empty', 'sensor_msgs/msg/NavSatStatus', 'no_pkg/msg/X'):
        assert stamp_offset(type_name) is None, type_name


def test_msg_fields_reads_the_grammar_line_by_line():
    text = '\n'.join([
        '# a comment line', '', '  int32 A=1', 'string B = "x#y"', 'uint8 C =3',
        'float64 x 0.5   # a default and a comment', 'string<=10 bounded',
        'int8[] seq', 'int8[<=4] bounded_seq', 'float32[3] fixed', 'Header header',
        'geometry_msgs/Vector3 v', 'pkg/msg/Type full#tight comment', 'wstring w'])
    assert msg_fields(text) == [
        Field('float64', 'x'), Field('string', 'bounded'), Field('int8', 'seq', -1),
        Field('int8', 'bounded_seq', -1), Field('float32', 'fixed', 3),
        Field('Header', 'header'), Field('geometry_msgs/Vector3', 'v'),
        Field('pkg/msg/Type', 'full'), Field('wstring', 'w')]
    with pytest.raises(DefinitionError, match="cannot read the field line 'int32\\[x\\] bad'"):
        msg_fields('int32[x] bad')


def test_parse_definition_names_types_as_rosidl_does():
    text = ('Header header\nPoint p\ngeometry_msgs/msg/Vector3[] vs\n' + '=' * 80 +
            '\nMSG: geometry_msgs/Point\nfloat64 x\n' + '=' * 80 +
            '\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\n')
    types = parse_definition('geometry_msgs/msg/Thing', text)
    assert types['geometry_msgs/Thing'] == [Field('std_msgs/Header', 'header'),
                                            Field('geometry_msgs/Point', 'p'),
                                            Field('geometry_msgs/Vector3', 'vs', -1)]
    assert types['std_msgs/Header'] == [Field('builtin_interfaces/Time', 'stamp')]
    assert set(types) == {'geometry_msgs/Thing', 'geometry_msgs/Point', 'std_msgs/Header'}
