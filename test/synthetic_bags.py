"""Synthetic bags for the analysis' tests, laid out as the nodes and sea_record write them.

Written with sea_bagfile's writer (messages serialized by rclpy, schemas from the installed
interfaces) from the discrete closed loop of sea_core.closed_loop.simulate, one run per
joint; and a bag of the one-joint layout of before the joint arrays (schemas and CDR by
hand).
"""

from __future__ import annotations

import os
import struct

import numpy as np

from sea_bagfile.definitions import MessageDefinition

PERIOD = 2e-4                  # [s], 5 kHz
PERIOD_NS = 200_000

TOPICS = {'/joint_states': 'sensor_msgs/msg/JointState',
          '/controller_state': 'sea_msgs/msg/ControllerState',
          '/impedance_reference': 'sea_msgs/msg/ImpedanceReference',
          '/external_torque': 'sea_msgs/msg/JointTorque',
          '/parameter_events': 'rcl_interfaces/msg/ParameterEvent'}


def _writer(folder, topics, types=TOPICS):
    from sea_bagfile.definitions import message_definition
    from sea_bagfile.writer import BagWriter
    writer = BagWriter(str(folder))
    for topic in topics:
        writer.add_topic(topic, message_definition(types[topic]), [], '')
    return writer


def _stamp(header, ns):
    header.stamp.sec, header.stamp.nanosec = divmod(int(ns), 1_000_000_000)


def _parameter_event(ns, values, declared=False):
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
    event = ParameterEvent(node='/sea_control_node')
    params = []
    for name, value in values.items():
        if isinstance(value, bool):
            params.append(Parameter(name=name, value=ParameterValue(type=1, bool_value=value)))
        else:
            params.append(Parameter(name=name,
                                    value=ParameterValue(type=3, double_value=float(value))))
    if declared:
        event.new_parameters = params
    else:
        event.changed_parameters = params
    _stamp(event, ns)
    return event


#: The synthetic run: DOB on; +0.05 rad at 0.05 s; +2 N*m at 0.6 s; DOB off at 1.0 s;
#: back to 0 rad at 1.1 s; 1.5 s in all.
SYNTHETIC = {'duration': 1.5, 'ref': [(0.05, 0.05), (1.1, 0.0)], 'torque': (0.6, 2.0),
             'dob_off': 1.0}
#: In a bag of several joints the first joint runs SYNTHETIC; each other one steps twice as
#: far with Kpi = 200 N*m/rad and keeps its DOB on.
OTHER_JOINT = {'scale': 2.0, 'Kpi': 200.0}


def _joint_runs(joints, duration):
    """The closed loop of each joint (sea_core.closed_loop.simulate) and its config."""
    from sea_core.closed_loop import simulate
    from sea_core.params import ControllerConfig, PlantParameters
    spec = SYNTHETIC
    runs = []
    for index, _ in enumerate(joints):
        scale = 1.0 if index == 0 else OTHER_JOINT['scale']
        (t1, r1), (t2, r2) = spec['ref']

        def reference(t, r1=r1 * scale, r2=r2 * scale):
            return np.where(t >= t2 - 1e-9, r2, np.where(t >= t1 - 1e-9, r1, 0.0))

        def torque(t):
            return np.where(t >= spec['torque'][0] - 1e-9, spec['torque'][1], 0.0)

        config = ControllerConfig(current_limit=1.0e5, dob_enabled=True,
                                  Kpi=100.0 if index == 0 else OTHER_JOINT['Kpi'])
        switches = [(spec['dob_off'], False)] if index == 0 else []
        runs.append((simulate(PlantParameters(), config, duration, theta_ref=reference,
                              tau_ext=torque, dob_switches=switches), config, scale))
    return runs


def synthetic_bag(folder, topics=None, duration=None, joints=('sea_joint',), state_names=None):
    """Write a bag of the discrete closed loop (sea_core.closed_loop.simulate) of each joint
    in ``joints``, laid out as the nodes publish it (one message per topic and step naming
    every joint; controller_state in the reverse order of joint_states when there are
    several, or naming ``state_names``); return the folder."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from sea_msgs.msg import ControllerState, ImpedanceReference, JointTorque
    spec = SYNTHETIC
    joints = list(joints)
    several = len(joints) > 1
    runs = _joint_runs(joints, duration or spec['duration'])
    os.makedirs(os.path.dirname(folder), exist_ok=True)
    wanted = topics or list(TOPICS)
    writer = _writer(folder, wanted)

    def write(topic, ns, msg):
        if topic in wanted:
            writer.write(topic, int(ns), int(ns), serialize_message(msg))

    prefixes = [f'{joint}.' for joint in joints] if several else ['']
    write('/parameter_events', 0, _parameter_event(
        0, {f'{prefix}current_limit': 1.0e5 for prefix in prefixes}, True))
    order = joints[::-1] if several else joints      # the controller's joints
    for n, (at, value) in enumerate(spec['ref']):
        values = {joint: value * scale for joint, (_, _, scale) in zip(joints, runs)}
        # The first with no names (the controller's joints in order), the second by name.
        msg = ImpedanceReference(position=[values[j] for j in order]) if n == 0 else \
            ImpedanceReference(name=joints, position=[values[j] for j in joints],
                               velocity=[0.0] * len(joints))
        _stamp(msg.header, round(at * 1e9))
        write('/impedance_reference', 0, msg)
    index = {joint: n for n, joint in enumerate(joints)}
    for k in range(runs[0][0].time.size):
        ns = k * PERIOD_NS
        if abs(ns - spec['dob_off'] * 1e9) < PERIOD_NS / 2:
            write('/parameter_events', ns,
                  _parameter_event(ns, {f'{prefixes[0]}dob_enabled': False}))
        joint = JointState(name=joints, position=[float(r.theta_L[k]) for r, _, _ in runs],
                           velocity=[0.0] * len(joints),
                           effort=[float(r.tau_k[k]) for r, _, _ in runs])
        _stamp(joint.header, ns)
        write('/joint_states', ns, joint)
        torque = JointTorque(name=joints, torque=[float(r.tau_ext[k]) for r, _, _ in runs])
        _stamp(torque.header, ns)
        write('/external_torque', ns, torque)
        mine = [runs[index[j]] for j in order]
        state = ControllerState(
            time_step=PERIOD, name=list(state_names or order),
            reference_position=[float(r.theta_ref[k]) for r, _, _ in mine],
            position=[float(r.theta_L[k]) for r, _, _ in mine],
            current_command=[float(r.current[k]) for r, _, _ in mine],
            disturbance_estimate=[float(r.d_hat[k]) for r, _, _ in mine],
            saturated=[bool(r.saturated[k]) for r, _, _ in mine],
            dob_enabled=[bool(r.dob_enabled[k]) for r, _, _ in mine],
            kpi=[c.Kpi for _, c, _ in mine], kdi=[c.Kdi for _, c, _ in mine])
        _stamp(state.header, ns)
        write('/controller_state', ns, state)
    writer.close()
    return folder


#: The one-joint layouts of before the joint arrays (sea_msgs/SpringTorque; ControllerState of
#: scalars) as their .msg text: what a bag recorded then holds as schemas.
_HEADER = """builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""
OLD_SCHEMAS = {
    'sea_msgs/msg/SpringTorque': 'std_msgs/Header header\nfloat64 torque\n',
    'sea_msgs/msg/ControllerState': 'std_msgs/Header header\nfloat64 time_step\n' + ''.join(
        f'float64 {name}\n' for name in (
            'reference_position', 'reference_velocity', 'position', 'velocity',
            'spring_torque', 'position_error', 'impedance_torque', 'disturbance_estimate',
            'torque_command', 'current_command', 'current_unlimited')) +
    'bool saturated\nbool dob_enabled\nfloat64 kpi\nfloat64 kdi\n',
}


def _old_cdr(ns: int, frame: bytes, floats: int, bools: int = 0, tail: int = 0) -> bytes:
    """Little-endian CDR of a Header (stamp ns, frame_id) then ``floats`` float64 zeros,
    ``bools`` false bools and ``tail`` more float64 zeros."""
    sec, nanosec = divmod(ns, 1_000_000_000)
    data = b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nanosec)
    data += struct.pack('<I', len(frame) + 1) + frame + b'\x00'
    data += b'\x00' * ((-(len(data) - 4)) % 8) + b'\x00' * (8 * floats) + b'\x00' * bools
    return data + b'\x00' * ((-(len(data) - 4)) % 8) + b'\x00' * (8 * tail)


def old_layout_bag(folder, topic: str) -> str:
    """A bag with joint_states (as the nodes publish it) and ``topic`` in its one-joint
    layout of before the joint arrays: ``/spring_torque`` as sea_msgs/SpringTorque or
    ``/controller_state`` as the one-joint ControllerState (same type name, no ``name[]``)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from sea_bagfile.definitions import message_definition
    from sea_bagfile.writer import BagWriter
    type_name = 'sea_msgs/msg/SpringTorque' if topic == '/spring_torque' \
        else 'sea_msgs/msg/ControllerState'
    os.makedirs(os.path.dirname(folder), exist_ok=True)
    writer = BagWriter(str(folder))
    writer.add_topic('/joint_states', message_definition('sensor_msgs/msg/JointState'), [], '')
    text = OLD_SCHEMAS[type_name] + '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' + _HEADER
    writer.add_topic(topic, MessageDefinition(type_name, 'ros2msg', text,
                                              ('std_msgs/Header', 'builtin_interfaces/Time')),
                     [], '')
    for k in range(20):
        ns = k * PERIOD_NS
        state = JointState(name=['sea_joint'], position=[0.0], velocity=[0.0], effort=[0.0])
        state.header.stamp.sec, state.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        writer.write('/joint_states', ns, ns, serialize_message(state))
        data = _old_cdr(ns, b'sea_joint', 1) if topic == '/spring_torque' else \
            _old_cdr(ns, b'sea_joint', 12, 2, 2)
        writer.write(topic, ns, ns, data)
    writer.close()
    return folder
