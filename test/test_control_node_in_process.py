"""sea_control_node in this process, its handlers and timers called directly (deterministic).

The float lane: one joint's usual sample (valid, named as the joint or unnamed, no fault) is ticked on
floats, without numpy; everything else on the general path. Two nodes in this process take
the same messages, handlers called directly (no executor, no timers: deterministic), one with
the lane, one without; every command and controller state they publish must be the same, bit
for bit, through references, parameter sets, invalid, lost, re-sent and older samples, a
fault and the re-prime after it, and saturation. The watchdog: a burst of overdue runs is
one look, not two.
"""

import math
import time

import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from sea_msgs.msg import ControllerState, ImpedanceReference, JointTorque, MotorCurrentCommand
from sea_ros_common.cdr import FixedLayout

pytestmark = pytest.mark.process  # rclpy.init in this process

PERIOD_NS = 200_000     # [ns] one tick at the default 5 kHz
START_NS = 10_000_000_000
STATE_FIELDS = ('reference_position', 'reference_velocity', 'position', 'velocity',
                'spring_torque', 'position_error', 'impedance_torque', 'disturbance_estimate',
                'torque_command', 'current_command', 'current_unlimited', 'saturated',
                'dob_enabled', 'kpi', 'kdi')


class _Capture:
    """Stands in for a publisher: keeps a copy of each message's values (the node reuses
    its message objects)."""

    def __init__(self, fields, msg_type=None):
        self.fields, self.taken, self.msg_type = fields, [], msg_type

    def publish(self, msg):
        if isinstance(msg, bytes):                  # published serialized (FixedLayout)
            msg = deserialize_message(msg, self.msg_type)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.taken.append((stamp, *(tuple(getattr(msg, f)) for f in self.fields)))

    def wait_for_all_acked(self, *_):
        return True


def _stamp(msg, nanoseconds):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(nanoseconds, 1_000_000_000)
    return msg


def _joint_state(k, position, velocity=(0.0,), names=('sea_joint',)):
    return _stamp(JointState(name=list(names), position=list(position),
                             velocity=list(velocity)), START_NS + k * PERIOD_NS)


def _torque(k, torque, names=('sea_joint',)):
    return _stamp(JointTorque(name=list(names), torque=list(torque)), START_NS + k * PERIOD_NS)


def _script():
    """(kind, argument) steps: samples, references, parameter sets, a fault."""
    steps = []
    for k in range(1, 330):
        theta = 0.02 * math.sin(0.05 * k)
        tau = 3.0 * math.cos(0.03 * k)
        names = ('sea_joint',) if k % 3 else ()          # unnamed: the joints in order
        velocity = (0.1 * math.cos(0.05 * k),) if k % 5 else ()   # none: 0
        if k == 40:
            steps.append(('reference', _stamp(ImpedanceReference(position=[0.05]),
                                              START_NS + 60 * PERIOD_NS)))
            steps.append(('reference', _stamp(ImpedanceReference(
                name=['sea_joint'], position=[-0.03], velocity=[0.2],
                feedforward_torque=[1.5]), START_NS + 90 * PERIOD_NS)))
        if k == 100:
            steps.append(('parameters', [Parameter('Kpi', value=300.0),
                                         Parameter('dob_enabled', value=False)]))
        if k == 140:
            steps.append(('parameters', [Parameter('dob_enabled', value=True)]))
        if k == 120:
            steps.append(('joint', _joint_state(k, (math.nan,), velocity, names)))
            steps.append(('torque', _torque(k, (tau,), names)))
            continue
        if k == 121:
            steps.append(('joint', _joint_state(k, (theta,), velocity, names)))
            steps.append(('torque', _torque(k, (1.0e9,), names)))     # beyond the sensor
            continue
        if k == 122:
            steps.append(('joint', _joint_state(k, (theta,), velocity, names)))
            continue                                                 # its torque lost
        if k == 124:
            steps.append(('torque', _torque(k, (tau,), names)))       # its joint state lost
            continue
        if k == 130:
            steps.append(('joint', _joint_state(129, (theta,), velocity, names)))   # re-sent
            steps.append(('torque', _torque(129, (tau,), names)))
            continue
        if k == 131:
            steps.append(('joint', _joint_state(125, (theta,), velocity, names)))   # older
            steps.append(('torque', _torque(125, (tau,), names)))
            continue
        if k == 135:
            steps.append(('joint', _joint_state(k, (theta,), velocity, ('elbow',))))
        if k == 201:
            steps.append(('fault', None))
        if 201 <= k <= 205:
            continue                                # a gap: the joint resumes, re-primed
        if k == 260:
            steps.append(('parameters', [Parameter('current_limit', value=0.5)]))
            steps.append(('reference', _stamp(ImpedanceReference(position=[2.5]), 0)))
        steps.append(('joint', _joint_state(k, (theta,), velocity, names)))
        steps.append(('torque', _torque(k, (tau,), names)))
    return steps


_LAYOUTS = {}


def _serialized(msg):
    """``msg`` serialized as the simulator sends it (a FixedLayout: the controller reads it
    in place) when it names the joint with one entry in every array it uses; anything else
    as rclpy serializes it (deserialized by the controller)."""
    fields = ('position', 'velocity', 'effort') if isinstance(msg, JointState) else ('torque',)
    values = [list(getattr(msg, field)) for field in fields]
    if isinstance(msg, JointState):
        values[2] = values[2] or [0.0]          # effort: the controller does not read it
    if list(msg.name) != ['sea_joint'] or any(len(value) != 1 for value in values):
        return serialize_message(msg)
    layout = _LAYOUTS.get(type(msg))
    if layout is None:
        layout = _LAYOUTS[type(msg)] = FixedLayout(
            type(msg)(name=['sea_joint'], **{field: [0.0] for field in fields}), fields)
    for view, value in zip(layout.views, values):
        view[...] = value
    layout.set_stamp(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    return layout.payload()


def _run(node, steps, raw=False):
    """Feed ``steps`` to the handlers (``raw``: the messages serialized, to the raw
    handlers, as the hot path hands them over); returns what was published."""
    node._hot.stop()        # the handlers are called here, one at a time
    node._command_pub = commands = _Capture(('current',), MotorCurrentCommand)
    node._state_pub = states = _Capture(STATE_FIELDS, ControllerState)
    for kind, argument in steps:
        if kind == 'parameters':
            results = node.set_parameters(argument)
            assert all(result.successful for result in results), results
            continue
        with node._lock:
            if kind == 'joint' and raw:
                node._on_joint_state_data(_serialized(argument))
            elif kind == 'joint':
                node._on_joint_state(argument)
            elif kind == 'torque' and raw:
                node._on_spring_torque_data(_serialized(argument))
            elif kind == 'torque':
                node._on_spring_torque(argument)
            elif kind == 'reference':
                node._on_reference(argument)
            elif kind == 'fault':
                node.loop.enter_fault(0, 'a fault of the test')
    return commands.taken, states.taken


def _assert_same(got, want, mine, theirs):
    """Two runs' commands and states (:func:`_run`) equal, message for message."""
    for name, a_run, b_run in zip(('command', 'controller_state'), got, want):
        assert len(a_run) == len(b_run), name
        for i, (a, b) in enumerate(zip(a_run, b_run)):
            assert a == b, f'{name} {i} (stamp {a[0]}): {mine} {a}, {theirs} {b}'


def test_the_float_lane_publishes_what_the_general_path_does():
    rclpy.init()
    from sea_control_node.node import SeaControlNode
    overrides = [Parameter('sensor_timeout', value=10.0)]
    lane = SeaControlNode(parameter_overrides=overrides)
    general = SeaControlNode(parameter_overrides=overrides)
    try:
        general.loop.float_lane = False
        used = []
        tick_one = lane.loop._tick_one

        def counted(*args):
            ticked = tick_one(*args)
            used.append(ticked)
            return ticked
        lane.loop._tick_one = counted
        steps = _script()
        got = _run(lane, steps)
        _assert_same(got, _run(general, steps), 'lane', 'general')
        assert lane.counters == general.counters
        # The run went through what it is meant to test.
        commands, states = got
        assert sum(used) > 250 and not all(used)
        assert lane.counters['invalid_samples'] == 3 and lane.counters['late_samples'] >= 2
        field = {name: i + 1 for i, name in enumerate(STATE_FIELDS)}
        dob = [s[field['dob_enabled']] for s in states]
        assert (True,) in dob and (False,) in dob
        saturated = [s[field['saturated']] for s in states]
        assert (True,) in saturated and (False,) in saturated
        assert {s[field['reference_position']] for s in states} >= {(0.05,), (-0.03,), (2.5,)}
        assert lane.counters['sensor_timeouts'] == 1
    finally:
        lane.destroy_node()
        general.destroy_node()
        rclpy.shutdown()



@pytest.mark.parametrize('one', [True, False], ids=['lane', 'general'])
def test_serialized_messages_read_in_place_publish_what_messages_do(one):
    """The raw handlers (the simulator's layout read in place, anything else deserialized)
    against the message handlers, on the float lane and on the general path: the same
    commands and states, bit for bit, the same counters."""
    rclpy.init()
    from sea_control_node.node import SeaControlNode
    overrides = [Parameter('sensor_timeout', value=10.0)]
    raw = SeaControlNode(parameter_overrides=overrides)
    plain = SeaControlNode(parameter_overrides=overrides)
    try:
        raw.loop.float_lane = plain.loop.float_lane = one
        fast = []
        for reader in (raw._joint_reader, raw._torque_reader):
            def counted(data, read=reader.read):
                found = read(data)
                fast.append(found is not None)
                return found
            reader.read = counted
        steps = _script()
        _assert_same(_run(raw, steps, raw=True), _run(plain, steps), 'raw', 'message')
        assert raw.counters == plain.counters
        # Most were read in place, the rest (unnamed, no velocity, other names) deserialized.
        assert 300 < sum(fast) < len(fast) - 100
    finally:
        raw.destroy_node()
        plain.destroy_node()
        rclpy.shutdown()


def test_a_burst_of_watchdog_runs_is_one_look():
    """Two watchdog runs back to back (the executor catching up on overdue timers after a
    long callback, the control thread not scheduled in between) do not trip; two runs a
    period apart with no sample do."""
    rclpy.init()
    from sea_control_node.node import SeaControlNode
    node = SeaControlNode(parameter_overrides=[Parameter('sensor_timeout', value=0.1)])
    try:
        node._hot.stop()
        node._command_pub = commands = _Capture(('current',), MotorCurrentCommand)
        with node._lock:
            for k in range(1, 4):
                node._on_joint_state(_joint_state(k, (0.01,)))
                node._on_spring_torque(_torque(k, (1.0,)))
        assert len(commands.taken) == 3 and not node.loop.any_fault
        node.loop.last_valid_rx[0] = time.monotonic() - 1.0       # no sample for 1 s
        node.loop.ticked = False
        with node._lock:
            node.loop.watchdog()
            node.loop.watchdog()                               # at once: a burst
        assert not node.loop.any_fault and node.counters['sensor_timeouts'] == 0
        time.sleep(0.1 / 5.0)
        with node._lock:
            node.loop.watchdog()                               # a period later: tripped
        assert node.loop.any_fault and node.counters['sensor_timeouts'] == 1
        assert commands.taken[-1][1] == (0.0,)
    finally:
        node.destroy_node()
        rclpy.shutdown()


@pytest.mark.parametrize('lane', [True, False])
def test_a_joint_state_waits_beside_the_next_for_its_torque(lane):
    """A controller a step behind its simulator can take joint state k+1 before spring torque
    k: joint state k still pairs with its torque (no miss). Only a torque that never comes
    makes a miss: joint state k ticks alone when the torque of k+1 comes, or when a third
    joint state does (two of a topic wait)."""
    rclpy.init()
    from sea_control_node.node import SeaControlNode
    node = SeaControlNode(parameter_overrides=[Parameter('sensor_timeout', value=10.0)])
    try:
        node.loop.float_lane = lane
        node._hot.stop()
        node._command_pub = commands = _Capture(('current',), MotorCurrentCommand)
        node._state_pub = states = _Capture(('position', 'spring_torque'), ControllerState)

        def feed(*messages):
            with node._lock:
                for kind, k in messages:
                    if kind == 'joint':
                        node._on_joint_state(_joint_state(k, (0.001 * k,)))
                    else:
                        node._on_spring_torque(_torque(k, (1.0 + k,)))

        feed(('joint', 1), ('torque', 1))
        # The torques one sample behind the joint states: every sample pairs.
        feed(('joint', 2), *[(kind, k + offset) for k in range(2, 12)
                             for kind, offset in (('joint', 1), ('torque', 0))])
        feed(('torque', 12))
        assert node.counters['late_samples'] == 0
        assert [s[1:] for s in states.taken] == [((0.001 * k,), (1.0 + k,))
                                                  for k in range(1, 13)]
        # Torque 13 lost: joint state 13 ticks alone (with the last torque) when torque 14
        # comes, then 14 pairs.
        feed(('joint', 13), ('joint', 14), ('torque', 14))
        assert node.counters['late_samples'] == 1
        assert [s[1:] for s in states.taken[-2:]] == [((0.001 * 13,), (13.0,)),
                                                      ((0.001 * 14,), (15.0,))]
        # A dead torque sensor: pair_timeout counts from the oldest half's arrival (not the
        # newer one's) ...
        feed(('joint', 15))
        time.sleep(1.5 * node.loop.pair_timeout)
        feed(('joint', 16))
        with node._lock:
            node.loop.pair_timeout_check()
        assert len(commands.taken) == 15 and node.counters['late_samples'] == 2
        assert states.taken[-1][1:] == ((0.001 * 15,), (15.0,))
        with node._lock:
            node.loop.pair_timeout_check()         # joint state 16 waits a timeout of its own
        assert len(commands.taken) == 15
        # ... and the third joint state flushes the oldest.
        feed(('joint', 17))
        assert len(commands.taken) == 15
        feed(('joint', 18))
        assert len(commands.taken) == 16 and node.counters['late_samples'] == 3
        assert states.taken[-1][1:] == ((0.001 * 16,), (15.0,))
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_bytes_that_are_no_message_are_dropped_and_counted():
    """What the serializer refuses (empty, cut short, garbage: only a raw publisher can send
    it) is dropped and counted; the samples around it tick as usual."""
    rclpy.init()
    from sea_control_node.node import SeaControlNode
    node = SeaControlNode(parameter_overrides=[Parameter('sensor_timeout', value=10.0)])
    try:
        node._hot.stop()
        node._command_pub = commands = _Capture(('current',), MotorCurrentCommand)
        garbage = [b'', b'\x00\x01\x00\x00' + b'\xff' * 40,
                   serialize_message(_joint_state(1, (0.01,)))[:20]]
        with node._lock:
            for k in range(1, 4):
                node._on_joint_state_data(_serialized(_joint_state(k, (0.01,))))
                node._on_spring_torque_data(garbage[k - 1])
                node._on_joint_state_data(garbage[k - 1])
                node._on_spring_torque_data(_serialized(_torque(k, (1.0,))))
        assert node.counters['undecodable_messages'] == 6
        assert [stamp for stamp, _ in commands.taken] == \
            [START_NS + k * PERIOD_NS for k in range(1, 4)]
        assert node.counters['late_samples'] == 0
    finally:
        node.destroy_node()
        rclpy.shutdown()
