"""Workspace tests: the built packages are where ROS tools look, and sea_msgs is right.

Needs the environment `make test` gives: the venv's python, and the workspace overlay
(install/local_setup.bash) on top of the venv's ROS wheels.
"""

import ast
import importlib
import os
import pathlib
import re

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent
MSG_DIR = REPO / 'sea_msgs' / 'msg'

HEADER = ('header', 'std_msgs/Header')


NAMES = ('name', 'sequence<string>')


def _arrays(*names):
    # Every message is laid out as sensor_msgs/JointState: one entry per joint of name.
    return [(name, 'sequence<double>') for name in names]


# Every sea_msgs message with its fields, in declaration order, as rosidl names the types in
# get_fields_and_field_types() (float64[] -> sequence<double>, bool[] -> sequence<boolean>).
EXPECTED_FIELDS = {
    'MotorCurrentCommand': [HEADER, NAMES, *_arrays('current')],
    'JointTorque': [HEADER, NAMES, *_arrays('torque')],
    'ImpedanceReference': [HEADER, NAMES, *_arrays('position', 'velocity', 'feedforward_torque')],
    'ControllerState': [
        HEADER,
        ('time_step', 'double'),
        NAMES,
        *_arrays('reference_position', 'reference_velocity', 'position',
                 'velocity', 'spring_torque', 'position_error', 'impedance_torque',
                 'disturbance_estimate', 'torque_command', 'current_command',
                 'current_unlimited'),
        ('saturated', 'sequence<boolean>'),
        ('dob_enabled', 'sequence<boolean>'),
        *_arrays('kpi', 'kdi'),
    ],
    'PlantGroundTruth': [
        HEADER,
        NAMES,
        *_arrays('motor_position', 'motor_velocity', 'load_position', 'load_velocity',
                 'spring_torque', 'external_torque', 'motor_friction_torque',
                 'output_friction_torque', 'applied_current'),
    ],
}

PACKAGES = ['sea_msgs', 'sea_core', 'sea_ros_common', 'sea_control_node', 'sea_plant_sim_node',
            'sea_bringup', 'sea_bagfile', 'sea_bag', 'sea_analysis']


def _message_class(name):
    return getattr(importlib.import_module('sea_msgs.msg'), name)


def test_msg_files_match_expected_messages():
    on_disk = sorted(path.stem for path in MSG_DIR.glob('*.msg'))
    assert on_disk == sorted(EXPECTED_FIELDS)


@pytest.mark.parametrize('name', sorted(EXPECTED_FIELDS))
def test_message_fields(name):
    fields = _message_class(name).get_fields_and_field_types()
    assert list(fields.items()) == EXPECTED_FIELDS[name]


def _filled(name):
    """Return a message with every field set to a distinct non-default value."""
    from std_msgs.msg import Header  # noqa: E402 - needs the ROS environment
    msg = _message_class(name)()
    for index, (field, kind) in enumerate(EXPECTED_FIELDS[name]):
        if kind == 'std_msgs/Header':
            header = Header(frame_id='sea_joint')
            header.stamp.sec = 1_700_000_000
            header.stamp.nanosec = 123_456_789
            setattr(msg, field, header)
        elif kind == 'double':
            setattr(msg, field, index + 0.25)
        elif kind == 'boolean':
            setattr(msg, field, True)
        elif kind == 'sequence<string>':
            setattr(msg, field, ['hip_pitch', 'knee'])
        elif kind == 'sequence<double>':
            setattr(msg, field, [index + 0.25, -index - 0.5])
        elif kind == 'sequence<boolean>':
            setattr(msg, field, [True, False])
        else:
            raise AssertionError(f'{name}.{field}: no test value for type {kind}')
    return msg


@pytest.mark.parametrize('name', sorted(EXPECTED_FIELDS))
def test_message_serialization_round_trip(name):
    from rclpy.serialization import deserialize_message, serialize_message
    msg = _filled(name)
    data = serialize_message(msg)
    assert isinstance(data, bytes) and len(data) > 0
    back = deserialize_message(data, _message_class(name))
    assert back == msg
    assert back != _message_class(name)()  # the values survived, not just the defaults


# A field line: type, name, optional default or constant value, optional comment.
_FIELD_LINE = re.compile(r'^(?P<type>\S+)\s+(?P<name>\w+)(?P<value>[^#]*)(?:#(?P<comment>.*))?$')
_UNIT = re.compile(r'\[[^\]]+\]|\bunitless\b')


def _field_lines(path):
    for number, raw in enumerate(path.read_text(encoding='utf-8').splitlines(), start=1):
        line = raw.strip()
        if line and not line.startswith('#'):
            yield number, line


@pytest.mark.parametrize('path', sorted(MSG_DIR.glob('*.msg')), ids=lambda p: p.name)
def test_msg_file_documents_units(path):
    lines = path.read_text(encoding='utf-8').splitlines()
    assert lines and lines[0].startswith('# '), f'{path.name}: first line must say what it is'
    missing = []
    for number, line in _field_lines(path):
        match = _FIELD_LINE.match(line)
        assert match, f'{path.name}:{number}: cannot parse {line!r}'
        if not _UNIT.search(match.group('comment') or ''):
            missing.append(f'{path.name}:{number}: {line}')
    assert not missing, 'fields without a [unit] or "unitless" in their comment:\n' + \
        '\n'.join(missing)


@pytest.mark.parametrize('package', PACKAGES)
def test_package_found_in_ament_index(package):
    from ament_index_python.packages import get_package_share_directory
    share = pathlib.Path(get_package_share_directory(package))
    assert (share / 'package.xml').is_file()


def _console_scripts():
    """(package, executable) of every console_scripts entry of the workspace's setup.py files."""
    found = []
    for setup in sorted(REPO.glob('*/setup.py')):
        for name in re.findall(r"'([A-Za-z_][\w]*) *= *[\w.]+:\w+'", setup.read_text()):
            found.append((setup.parent.name, name))
    return found


def test_every_package_has_its_executables():
    assert ('sea_core', 'sea_fig5') in _console_scripts()
    assert ('sea_analysis', 'sea_map') in _console_scripts()


@pytest.mark.parametrize('package, executable', _console_scripts())
def test_executable_is_where_ros2_run_looks(package, executable):
    from ament_index_python.packages import get_package_prefix
    exe = pathlib.Path(get_package_prefix(package)) / 'lib' / package / executable
    assert exe.is_file() and os.access(exe, os.X_OK), exe


@pytest.mark.parametrize('module', ['rclpy', 'sea_msgs.msg', *PACKAGES[1:]])
def test_module_imports(module):
    importlib.import_module(module)


def _imported_modules(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield node.lineno, [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, [node.module]


def _is_ros_module(name):
    parts = name.split('.')
    return parts[0] == 'rclpy' or any(part.endswith('_msgs') for part in parts)


#: Packages that never import rclpy or a message type: the control law, the bag library and
#: the analysis (which read bags where no ROS is installed).
ROS_FREE = ('sea_core', 'sea_bagfile', 'sea_analysis')


@pytest.mark.parametrize('package', ROS_FREE)
def test_sea_core_imports_no_ros(package):
    sources = sorted((REPO / package).rglob('*.py'))
    assert sources, f'no .py files found under {package}/'
    offending = []
    for path in sources:
        tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
        for lineno, names in _imported_modules(tree):
            offending += [f'{path.relative_to(REPO)}:{lineno}: import {name}'
                          for name in names if _is_ros_module(name)]
    assert not offending, f'{package} must stay ROS-free:\n' + '\n'.join(offending)
