"""sea_plant_sim_node with several joints, driven by this test as the controller would be.

The test answers every joint state with one MotorCurrentCommand for all joints, in lockstep,
and checks what the simulator did per joint: against a SimulatedActuator per joint (the
samples), and with commands that miss, mistake or mis-size a joint (zero for that joint only,
counted). The simulator runs as its own process (``NodeProcess``: stopped by its id, also
when a test fails).
"""

import math
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from sea_bringup.client import client_node, wait_for
from sea_bringup.processes import NodeProcess
from sea_core.actuator import (SimulatedActuator, environment_from_mapping,
                               nonidealities_from_mapping)
from sea_core.actuator_bank import joint_seeds
from sea_core.params import flatten, plant_from_mapping
from sea_msgs.msg import JointTorque, MotorCurrentCommand, PlantGroundTruth
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sea_ros_common import interfaces as io
from sea_ros_common.cdr import FixedLayout

pytestmark = pytest.mark.process  # every test here starts the simulator

KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
PERIOD = 1.0 / 5000.0              # [s] rate_hz's default
PERIOD_NS = round(PERIOD * 1e9)
GROUND_TRUTH = '/sea_plant_sim_node/' + io.GROUND_TRUTH[2:]
JOINTS = ['hip', 'knee', 'ankle']
#: Three joints of different plants, non-idealities and environments (each profile kind the
#: bank switches at edges: a dropped mass, a repeating chirp, a hand).
PHYSICS = {
    'hip': {'plant': {'k': 3700.0, 'JL': 0.15},
            'nonideal': {'motor_coulomb': 0.0535, 'torque_noise_std': 0.02,
                         'encoder_resolution': 4.79e-05},
            'environment': {'hand_enabled': True, 'hand_frequency_hz': 3.0,
                            'hand_amplitude': 0.05}},
    'knee': {'plant': {'k': 5000.0, 'JL': 0.3, 'N': 160.0},
             'nonideal': {'torque_noise_std': 0.05, 'torque_hysteresis': 0.1,
                          'amplifier_bandwidth_hz': 2000.0},
             'environment': {'torque_profile': 'mass_drop', 'torque_start': 0.01,
                             'torque_duration': 0.02, 'torque_period': 0.03}},
    'ankle': {'plant': {'k': 2000.0, 'Jm': 0.0001},
              'nonideal': {'output_coulomb': 0.5, 'torque_bias': 0.1},
              'environment': {'torque_profile': 'chirp', 'torque_amplitude': 2.0,
                              'chirp_start_hz': 5.0, 'chirp_end_hz': 80.0,
                              'chirp_duration': 0.02, 'torque_start': 0.005,
                              'torque_duration': 0.02, 'torque_period': 0.025}},
}


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _params_file(tmp_path, joints, physics, **node):
    path = tmp_path / 'joints.yaml'
    path.write_text(yaml.safe_dump({'sea_plant_sim_node': {'ros__parameters': {
        'joints': joints, **physics, **node}}}))
    return str(path)


def _currents(k: int) -> np.ndarray:
    """The test's open-loop command of step ``k`` [A], one per joint of JOINTS."""
    t = k * PERIOD
    return np.array([2.0 * math.sin(2 * math.pi * 7.0 * t), 1.5 * math.cos(2 * math.pi * 11.0 * t),
                     3.0 * math.sin(2 * math.pi * 23.0 * t) + 0.5])


def _lockstep(tmp_path, tag, params_file, command, steps, reported=0):
    """Run the simulator for ``steps`` steps, answering each joint state at once with
    ``command(k)`` (a MotorCurrentCommand); return the joint states, ground truths, spring
    and external torques and /diagnostics received, and the process. ``reported``: wait for
    a /diagnostics report from at least this step on."""
    with client_node() as tn:
        states = tn.collect(JointState, io.JOINT_STATES, KEEP_ALL)
        truths = tn.collect(PlantGroundTruth, GROUND_TRUTH, KEEP_ALL)
        torques = tn.collect(JointTorque, io.SPRING_TORQUE, KEEP_ALL)
        externals = tn.collect(JointTorque, io.EXTERNAL_TORQUE, KEEP_ALL)
        diagnostics = tn.collect(DiagnosticArray, io.DIAGNOSTICS, 100)
        publisher = tn.node.create_publisher(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND,
                                             io.LOOP_QOS)

        def answer(msg):
            reply = command(round(_stamp_ns(msg) / PERIOD_NS))
            reply.header.stamp = msg.header.stamp
            publisher.publish(reply)
        tn.node.create_subscription(JointState, io.JOINT_STATES, answer, KEEP_ALL)
        sim = NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                          ['--params-file', params_file, '-p', f'duration:={steps * PERIOD}',
                           '-p', 'wait_for_subscribers:=2', '-p', 'diagnostics_period:=0.05',
                           '-p', 'real_time_factor:=0.0'],
                          tmp_path, tag=tag)
        with sim:
            code = sim.wait(timeout=60.0)
        wait_for(lambda: len({_stamp_ns(m) for m in states}) >= steps
                 and len({_stamp_ns(m) for m in truths}) >= steps, 10.0, f'{steps} steps')
        wait_for(lambda: any(int(_values(d).get('steps', 0)) >= reported for d in diagnostics),
                 10.0, f'a /diagnostics report from step {reported} on')
        with tn.lock:
            received = [list(x) for x in (states, truths, torques, externals, diagnostics)]
    assert code == 0, sim.output()
    assert 'Traceback' not in sim.output(), sim.output()
    return (*received, sim)


def _last_report(diagnostics) -> dict:
    """The values of the /diagnostics report of the most steps."""
    return max((_values(d) for d in diagnostics if _values(d)), key=lambda v: int(v['steps']))


def _values(msg) -> dict:
    status = [s for s in msg.status if s.name.startswith('/sea_plant_sim_node')]
    return {kv.key: kv.value for kv in status[0].values} if status else {}


def _by_step(messages):
    """One message per step index (step 0 may come again until answered; identical)."""
    return {round(_stamp_ns(m) / PERIOD_NS): m for m in messages}


def test_three_joints_in_lockstep_are_three_simulated_actuators(tmp_path):
    steps, seed = 400, 11
    order = ['knee', 'ankle', 'hip']          # the command names them in an order of its own

    def command(k):
        currents = dict(zip(JOINTS, _currents(k)))
        return MotorCurrentCommand(name=order, current=[float(currents[j]) for j in order])
    params = _params_file(tmp_path, JOINTS, PHYSICS, seed=seed)
    states, truths, torques, externals, diagnostics, sim = _lockstep(
        tmp_path, 'three', params, command, steps)
    assert "simulating 3 joints (hip, knee, ankle)" in sim.output()

    # The reference: one SimulatedActuator per joint, each with its joint's noise seed.
    singles = []
    for name, seed_j in zip(JOINTS, joint_seeds(seed, 3)):
        flat = flatten(PHYSICS[name])
        singles.append(SimulatedActuator(plant_from_mapping(flat), PERIOD, 10,
                                         nonidealities_from_mapping(flat),
                                         environment_from_mapping(flat), seed_j))
    states, truths = _by_step(states), _by_step(truths)
    torques, externals = _by_step(torques), _by_step(externals)
    assert sorted(states) == list(range(steps)) == sorted(truths)
    want = {key: np.empty((steps, 3)) for key in ('position', 'velocity', 'spring_torque',
                                                   'load_velocity', 'external_torque',
                                                   'applied_current')}
    for k in range(steps):
        if k:
            for j, single in enumerate(singles):
                single.step(_currents(k - 1)[j])
        for j, single in enumerate(singles):
            m, g = single.measurement(), single.ground_truth()
            for key, value in (('position', m.position), ('velocity', m.velocity),
                               ('spring_torque', m.spring_torque),
                               ('load_velocity', g.load_velocity),
                               ('external_torque', g.external_torque),
                               ('applied_current', g.applied_current)):
                want[key][k, j] = value
    got = {'position': [states[k].position for k in range(steps)],
           'velocity': [states[k].velocity for k in range(steps)],
           'spring_torque': [states[k].effort for k in range(steps)],
           'load_velocity': [truths[k].load_velocity for k in range(steps)],
           'external_torque': [truths[k].external_torque for k in range(steps)],
           'applied_current': [truths[k].applied_current for k in range(steps)]}
    for key, values in got.items():
        values = np.array(values)
        assert values.shape == (steps, 3), key
        peak = np.max(np.abs(want[key]), axis=0)
        error = np.abs(values - want[key])
        assert np.all(error <= 1e-9 * (np.abs(want[key]) + peak)), (
            key, np.unravel_index(np.argmax(error), error.shape))
    # Every message names the joints in the simulator's order, frame_id empty.
    for k in range(steps):
        for msg in (states[k], truths[k], torques[k], externals[k]):
            assert list(msg.name) == JOINTS and msg.header.frame_id == ''
        assert list(torques[k].torque) == list(states[k].effort)
        assert list(externals[k].torque) == list(truths[k].external_torque)
    # The environments really acted: the mass drops and lifts, the chirp repeats.
    external = np.array(got['external_torque'])
    assert np.count_nonzero(np.diff(external[:, 1] != 0.0)) >= 4
    assert np.count_nonzero(np.diff(external[:, 2] != 0.0)) >= 4


def test_one_joint_gives_a_simulated_actuators_samples_exactly(tmp_path):
    """The default joint with plain parameter names: every sample bit for bit a
    SimulatedActuator's of the same seed (what a one-joint run gave before joints)."""
    steps, seed = 300, 4
    physics = PHYSICS['hip']
    path = tmp_path / 'one.yaml'
    path.write_text(yaml.safe_dump({'sea_plant_sim_node': {'ros__parameters': {
        **physics, 'seed': seed}}}))

    def command(k):
        return MotorCurrentCommand(name=['sea_joint'], current=[float(_currents(k)[0])])
    states, truths, torques, _, _, sim = _lockstep(tmp_path, 'one', str(path), command, steps)
    assert "simulating joint 'sea_joint'" in sim.output()
    flat = flatten(physics)
    single = SimulatedActuator(plant_from_mapping(flat), PERIOD, 10,
                               nonidealities_from_mapping(flat), environment_from_mapping(flat),
                               seed)
    states, truths, torques = _by_step(states), _by_step(truths), _by_step(torques)
    for k in range(steps):
        if k:
            single.step(_currents(k - 1)[0])
        m, g = single.measurement(), single.ground_truth()
        assert (list(states[k].name), states[k].position[0], states[k].velocity[0],
                states[k].effort[0], torques[k].torque[0]) == (
            ['sea_joint'], m.position, m.velocity, m.spring_torque, m.spring_torque), k
        assert [getattr(truths[k], field)[0] for field in (
            'motor_position', 'load_velocity', 'external_torque', 'motor_friction_torque',
            'applied_current')] == [g.motor_position, g.load_velocity, g.external_torque,
                                    g.motor_friction_torque, g.applied_current], k


def test_a_faulty_entry_zeroes_its_joint_only_and_is_counted(tmp_path):
    """Per step band, one fault: the other joints follow their commands, the faulty joint
    applies zero (read back as the ground truth's applied current one step later); a
    command beyond a joint's limit is no fault: the amplifier applies the limit."""
    steps = 400           # faults in the first 100 steps; reports during the rest
    plain = {name: {'plant': {'k': 3700.0}} for name in JOINTS}
    plain['ankle']['nonideal'] = {'amplifier_current_limit': 30.0}
    good = [1.0, 2.0, 3.0]

    def command(k):
        band = k // 20
        if band == 1:      # knee missing
            return MotorCurrentCommand(name=['hip', 'ankle'], current=[1.0, 3.0])
        if band == 2:      # an unknown joint besides the three: counted, all three follow
            return MotorCurrentCommand(name=['elbow', *JOINTS], current=[9.0, *good])
        if band == 3:      # three names, two currents: ankle has no entry
            return MotorCurrentCommand(name=JOINTS, current=[1.0, 2.0])
        if band == 4:      # NaN for hip, beyond the limit for ankle
            return MotorCurrentCommand(name=JOINTS, current=[math.nan, 2.0, 1.0e6])
        return MotorCurrentCommand(name=[], current=good)   # empty name: the joints in order
    params = _params_file(tmp_path, JOINTS, plain)
    _, truths, _, _, diagnostics, sim = _lockstep(tmp_path, 'faults', params, command, steps,
                                                  reported=100)
    truths = _by_step(truths)
    applied = np.array([truths[k].applied_current for k in range(1, steps)])  # of step k - 1
    expected = {1: [1.0, 0.0, 3.0], 3: [1.0, 2.0, 0.0], 4: [0.0, 2.0, 30.0]}
    for k in range(steps - 1):
        assert list(applied[k]) == expected.get(k // 20, good), (k, applied[k])
    final = _last_report(diagnostics)
    assert int(final['steps']) >= 100
    assert final['amplifier_faults_missing'] == '20'
    assert final['amplifier_faults_unknown'] == '20'
    assert final['amplifier_faults_length'] == '20'
    assert final['amplifier_faults_value'] == '20'     # hip's NaN in band 4
    assert final['amplifier_faults'] == str(20 + 20 + 20)  # joint-commands zeroed
    assert final['amplifier_saturations'] == '20'      # ankle's 1e6 A in band 4
    assert (final['hip.amplifier_faults'], final['knee.amplifier_faults'],
            final['ankle.amplifier_faults']) == ('20', '20', '20')
    output = sim.output()
    for kind in ('joint not in the command', 'name not a joint of this simulator',
                 'name and current of different lengths', 'current not finite'):
        assert output.count(f'amplifier fault ({kind})') == 1, (kind, output)
    assert output.count('amplifier at its current limit') == 1, output
    assert "'ankle': current 1e+06 A is beyond ankle.nonideal.amplifier_current_limit = 30 A" \
        in output, output
    assert "unknown joint(s) ['elbow']" in output and "joint(s) ['knee'] not in" in output


@pytest.mark.parametrize('override, message', [
    ('knee.plant.k:=-1.0', 'knee.plant.k = -1.0 is out of range [10, 1e+06] N*m/rad'),
    ('ankle.environment.torque_period:=0.01',
     'ankle.environment.torque_duration = 0.02 s must be > 0 and < '
     'ankle.environment.torque_period = 0.01 s'),
    ('hip.nonideal.motor_coulomb:=50.0',
     'hip.nonideal.friction_smoothing_velocity = 0.02 rad/s is too small for '
     'hip.nonideal.motor_coulomb + hip.nonideal.motor_stribeck = 50 N*m'),
    ('joints:=[hip, hip]', "joints: joint 'hip' is named more than once"),
    ('joints:=[sea_joint]', 'plant.k = -1.0 is out of range [10, 1e+06] N*m/rad'),
], ids=['range', 'window', 'friction', 'joints', 'one joint: plain names'])
def test_startup_errors_name_the_joints_parameter(tmp_path, override, message):
    params = _params_file(tmp_path, JOINTS, {**PHYSICS, 'plant': {'k': -1.0}})
    with NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                     ['--params-file', params, '-p', override], tmp_path) as bad:
        code = bad.wait(timeout=60.0)
    assert code == 2, bad.output()
    with open(bad.stderr_path, encoding='utf-8') as stderr:
        lines = [line for line in stderr.read().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f'sea_plant_sim_node: error: {message}'), \
        lines


WATCHDOG = 0.2      # [s] command_watchdog of the watchdog test (long: a loaded machine)
PHASE = 0.8         # [s] each phase of it


def test_watchdog_trips_per_joint_in_realtime(tmp_path):
    """Commands for all three joints, then for hip alone, then all three again, then none:
    knee and ankle trip while hip follows; all come back; then all three trip."""
    plain = {name: {'plant': {'k': 3700.0}} for name in JOINTS}
    params = _params_file(tmp_path, JOINTS, plain)
    phases = []                     # (name, wall time [s] it began)
    with client_node() as tn, NodeProcess(
            'sea_plant_sim_node', 'sea_plant_sim_node',
            ['--params-file', params, '-p', 'time_mode:=realtime', '-p', 'rate_hz:=1000.0',
             '-p', 'diagnostics_period:=0.05', '-p', f'command_watchdog:={WATCHDOG}'],
            tmp_path, tag='watchdog') as sim:
        truths = tn.collect(PlantGroundTruth, GROUND_TRUTH, KEEP_ALL)
        diagnostics = []
        tn.node.create_subscription(DiagnosticArray, io.DIAGNOSTICS,
                                    lambda m: diagnostics.append((time.monotonic(), m)), 100)
        publisher = tn.node.create_publisher(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND,
                                             io.LOOP_QOS)
        wait_for(lambda: publisher.get_subscription_count() > 0 and len(truths) > 10, 30.0,
                 'the simulator')
        for name, command in (('all', MotorCurrentCommand(name=JOINTS, current=[1.0, 2.0, 3.0])),
                              ('hip', MotorCurrentCommand(name=['hip'], current=[1.0])),
                              ('again', MotorCurrentCommand(name=JOINTS,
                                                            current=[1.0, 2.0, 3.0]))):
            phases.append((name, time.monotonic()))
            while time.monotonic() < phases[-1][1] + PHASE:
                publisher.publish(command)
                time.sleep(0.005)
        phases.append(('none', time.monotonic()))
        time.sleep(PHASE)
        with tn.lock:
            reports = [(rx, _values(d)) for rx, d in diagnostics if _values(d)]
            applied = [np.array(t.applied_current) for t in truths]
        code = sim.stop()
    assert code == 0 and 'Traceback' not in sim.output(), sim.output()
    began = dict(phases)

    def during(phase):
        # From well after the watchdog's delay to before the next phase (receive times).
        start = began[phase] + 2.0 * WATCHDOG
        end = began[phase] + PHASE - 0.05
        chosen = [values for rx, values in reports if start < rx < end]
        assert chosen, f'no /diagnostics report in phase {phase!r}'
        return chosen
    for values in during('all') + during('again'):
        assert values['watchdog'] == 'ok' and values['watchdog_tripped_joints'] == '', values
    for values in during('hip'):
        assert values['watchdog_tripped_joints'] == 'knee,ankle', values
        assert values['amplifier_faults_missing'] != '0'
    for values in during('none'):
        assert values['watchdog_tripped_joints'] == 'hip,knee,ankle', values
    # Two trips, then three (more only if this test's publisher stalled past the watchdog).
    assert int(reports[-1][1]['watchdog_trips']) >= 5
    assert any(list(a) == [1.0, 0.0, 0.0] for a in applied)        # hip alone followed
    assert list(applied[-1]) == [0.0, 0.0, 0.0]
    output = sim.output()
    assert "(command_watchdog) for joints 'knee', 'ankle': zero current" in output, output
    assert "valid commands again for joints 'knee', 'ankle'" in output, output


def _snapshot(msg):
    """Every field of ``msg`` at this moment, arrays as their bytes (bit for bit; -0.0 and
    NaN too); serialized messages would differ in their padding."""
    fields = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            value = _snapshot(value)
        elif hasattr(value, 'tobytes'):
            value = value.tobytes()
        elif isinstance(value, list):
            value = tuple(value)
        fields.append((name, value))
    return tuple(fields)


def _in_process_lockstep(general, steps, raw=False):
    """Run a one-joint lockstep simulator in this process for ``steps`` commands (valid ones
    and, by step, each kind of faulty one, and one watchdog timeout), as HotPath would hand
    them over; ``general``: the numpy path of today for every command and step (no float
    lane, new messages per step); ``raw``: the commands serialized, to the raw handler (as
    the hot path hands them over; the controller's layout, read in place, when they name the
    joint with one current). Returns what was published (:func:`_snapshot` at publish
    time) per topic, the counters, and the types of the current the node held."""
    import rclpy
    from rclpy.parameter import Parameter

    import sea_core.actuator_bank as actuator_bank
    from sea_core.simulator import AmplifierFailSafe
    from sea_plant_sim_node.messages import StepMessages
    from sea_plant_sim_node.node import SeaPlantSimNode

    def command(k):
        c = float(_currents(k)[0])
        kind = k % 40
        name, current = {7: ([], [c]), 11: (['sea_joint'], [math.nan]),
                         13: (['sea_joint'], [2.0e5]), 14: ([], [-math.inf]),
                         17: (['knee'], [c]), 19: (['sea_joint', 'sea_joint'], [c, c]),
                         23: (['sea_joint'], [c, c]), 29: ([], []),
                         31: (['sea_joint', 'knee'], [c, 1.0])}.get(kind, (['sea_joint'], [c]))
        return MotorCurrentCommand(name=name, current=current)

    context = rclpy.Context()
    rclpy.init(context=context)
    physics = {key: value for key, value in flatten(PHYSICS['hip']).items()}
    node = SeaPlantSimNode(context=context, parameter_overrides=[
        Parameter(key, value=value) for key, value in {
            **physics, 'seed': 5, 'monitor_decimation': 3, 'command_watchdog': 0.001,
            'command_timeout': 60.0, 'nonideal.amplifier_current_limit': 5.0,
            'real_time_factor': 0.0}.items()])
    published, kinds = {}, []
    plain_float = actuator_bank._plain_float
    layout = FixedLayout(MotorCurrentCommand(name=['sea_joint'], current=[0.0]), ('current',))
    try:
        node.stop()                     # this test takes the stepping thread's place
        for attribute in ('_joint_pub', '_torque_pub', '_external_pub', '_truth_pub',
                          '_clock_pub'):
            publisher = getattr(node, attribute)
            out = published.setdefault(attribute, [])
            real = publisher.publish
            # The node publishes serialized messages (FixedLayout's bytes).
            publisher.publish = lambda msg, out=out, real=real, kind=publisher.msg_type: (
                out.append(_snapshot(deserialize_message(msg, kind))), real(msg))
        if general:
            amplifier = node._amplifier
            node._amplifier = AmplifierFailSafe(node._joints, amplifier.limits,
                                                amplifier.watchdog, node._log, float_lane=False)
            actuator_bank._plain_float = lambda values: None

            class Fresh:
                def fill(self, actuator, monitor=True):
                    return StepMessages(node._joints).fill(actuator, monitor)
            node._step_messages = Fresh()
        read_in_place = []
        if raw:
            read = node._command_reader.read
            node._command_reader.read = lambda data: (
                lambda found: (read_in_place.append(found is not None), found)[1])(read(data))
        with node._lock:
            node._publish_step()
        for k in range(steps):
            if k == 150:
                # No answer within command_timeout with the watchdog's time gone by: the
                # step is taken late with zero current, then the next valid one untrips.
                time.sleep(0.005)
                with node._lock:
                    node._schedule.deadline = time.monotonic() - 1.0
                    node._lockstep_due(time.monotonic())
            msg = command(k)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(node._awaiting, 10 ** 9)
            with node._lock:
                if not raw:
                    node._on_command(msg)
                elif list(msg.name) == ['sea_joint'] and len(msg.current) == 1:
                    layout.views[0][...] = msg.current[0]
                    layout.set_stamp(node._awaiting)
                    node._on_command_data(layout.payload())
                else:
                    node._on_command_data(serialize_message(msg))
                kinds.append(type(node._current).__name__)
        counters = node.counters
        counters['fault_kinds'] = dict(node._amplifier.fault_kinds)
        if raw:
            # In place: every command naming the joint with one current (NaN and 2e5 too,
            # refused after), but the first (deserialized, learnt).
            assert sum(read_in_place) == steps - 10 * 7 - 1, sum(read_in_place)
    finally:
        actuator_bank._plain_float = plain_float
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return published, counters, kinds


def test_one_joint_fast_lane_publishes_what_the_general_path_does():
    """The one-joint lane (floats from the command to the messages, messages reused) against
    the numpy path: the same values, bit for bit, on every topic, the same counters; faulty
    commands and the watchdog take the general path in both. The commands taken serialized
    (read in place, or deserialized) give the same again."""
    steps = 400
    fast, fast_counters, fast_kinds = _in_process_lockstep(False, steps)
    general, general_counters, general_kinds = _in_process_lockstep(True, steps)
    raw, raw_counters, raw_kinds = _in_process_lockstep(False, steps, raw=True)
    assert fast_counters == general_counters == raw_counters
    assert raw == fast and raw_kinds == fast_kinds
    assert fast_counters['steps'] == steps + 1 and fast_counters['late_commands'] == 1
    assert fast_counters['watchdog_trips'] == 1
    # Per 40 steps: nan, -inf (value), knee (unknown, missing), duplicate, 2 currents and
    # none (length), an unknown name besides the joint; 2e5 A is applied at the limit.
    assert fast_counters['fault_kinds'] == {'value': 20, 'missing': 10, 'unknown': 20,
                                            'duplicate': 10, 'length': 20}
    assert fast_counters['amplifier_saturations'] == 10
    for topic in fast:
        assert len(fast[topic]) == len(general[topic]) > 0, topic
        different = [k for k, (a, b) in enumerate(zip(fast[topic], general[topic])) if a != b]
        assert not different, (topic, different[:5])
    assert len(fast['_joint_pub']) == steps + 2 and len(fast['_truth_pub']) == (steps + 2) // 3
    # Each message carries its own step's values: external_torque as the ground truth's,
    # spring_torque as the joint state's effort.
    for external, truth in zip(fast['_external_pub'], fast['_truth_pub']):
        assert dict(external)['torque'] == dict(truth)['external_torque'] != b''
    for torque, state in zip(fast['_torque_pub'], fast['_joint_pub']):
        assert dict(torque)['torque'] == dict(state)['effort'] != b''
    # The lane was taken by the valid commands (a float held), and only then.
    assert set(general_kinds) == {'ndarray'}
    assert fast_kinds.count('float') == steps - 10 * 8 - 1     # less the untripping one


def test_realtime_takes_an_answered_step_at_once_and_sends_it_at_the_deadline():
    """Realtime: the step a command answers in time is taken when the command comes, and its
    measurements go out at the deadline (not before, and nothing later changes them); a
    command after it (an older or re-sent one) is held for the step after, as a late one is;
    a deadline with no answer in time is counted late and steps with the held command. The
    measurements published equal an actuator stepped with exactly those commands."""
    import copy

    import rclpy
    from rclpy.parameter import Parameter

    from sea_plant_sim_node.node import SeaPlantSimNode

    context = rclpy.Context()
    rclpy.init(context=context)
    node = SeaPlantSimNode(context=context, parameter_overrides=[
        Parameter('time_mode', value='realtime'), Parameter('rate_hz', value=1000.0),
        Parameter('command_watchdog', value=0.0)])
    published = []
    try:
        node.stop()                     # this test takes the stepping thread's place
        real = node._joint_pub.publish
        def capture(data):
            msg = deserialize_message(data, JointState)     # published serialized
            published.append((msg.position[0], msg.header.stamp.sec * 10 ** 9
                              + msg.header.stamp.nanosec))
            real(data)
        node._joint_pub.publish = capture
        # (The stepping thread may have taken some steps, unanswered, before it stopped.)
        start = node.counters
        reference = copy.deepcopy(node._actuator)

        def send(current, key):
            msg = MotorCurrentCommand(current=[current])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(key, 10 ** 9)
            with node._lock:
                node._on_command(msg)

        def deadline():
            with node._lock:
                node._realtime_step()

        started = node._started
        deadline()              # step 0 out, or (thread started) a step with the held 0 A
        if started:
            reference.step(0.0)
        expected, held, late = [reference.measurement().position], 0.0, 0
        for k in range(60):
            awaited, index = published[-1][1], node._actuator.step_index
            current, other = 0.5 * math.sin(0.3 * k), -0.2 - 0.01 * k
            case = k % 5
            if case in (0, 1, 4):
                send(current, awaited)
                # Taken at once, not yet sent.
                assert node._actuator.step_index == index + 1 and len(published) == k + 1
                applied = held = current
                if case == 1:
                    send(other, awaited)       # the same stamp again: held for the next
                    send(other, awaited - 1)   # an older one: likewise
                    held = other
            else:
                if case == 3:
                    send(other, awaited - 10 ** 6)    # the previous step's, too late
                    held = other
                assert node._actuator.step_index == index
                applied = held
                late += 1
            deadline()
            assert len(published) == k + 2 and published[-1][1] > awaited
            reference.step(applied)
            expected.append(reference.measurement().position)
        assert [p for p, _ in published] == expected
        counters = node.counters
        assert counters['late_commands'] - start['late_commands'] == late == 24
        assert counters['steps'] - start['steps'] == 60 + started
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_command_bytes_that_are_no_message_are_dropped_and_counted():
    """What the serializer refuses (only a raw publisher can send it) is dropped and counted;
    the step waits for the next valid command, which takes it as usual."""
    import rclpy
    from rclpy.parameter import Parameter

    from sea_plant_sim_node.node import SeaPlantSimNode

    context = rclpy.Context()
    rclpy.init(context=context)
    node = SeaPlantSimNode(context=context, parameter_overrides=[
        Parameter('command_timeout', value=60.0), Parameter('real_time_factor', value=0.0)])
    layout = FixedLayout(MotorCurrentCommand(name=['sea_joint'], current=[0.0]), ('current',))
    try:
        node.stop()                     # this test takes the stepping thread's place
        with node._lock:
            node._publish_step()
            start = node._actuator.step_index
            for k in range(3):
                awaited = node._awaiting
                node._on_command_data(b'\x00\x01\x00\x00' + b'\xff' * (13 * k))
                assert node._actuator.step_index == start + k and node._awaiting == awaited
                layout.views[0][...] = 0.5
                layout.set_stamp(awaited)
                node._on_command_data(layout.payload())
                assert node._actuator.step_index == start + k + 1
        assert node.counters['undecodable_commands'] == 3
        assert node.counters['amplifier_faults'] == 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_the_node_applies_what_an_offline_actuator_does_beyond_the_limit_and_for_nan():
    """The same commands, beyond the amplifier's limit and not finite among them, to the
    node (in this process, as HotPath hands them over) and to the SimulatedActuator an
    offline run steps: the same ground truth, bit for bit (the limit, zero for NaN and inf),
    and the node counts the saturations and faults."""
    import rclpy
    from rclpy.parameter import Parameter

    from sea_plant_sim_node.node import SeaPlantSimNode

    physics = {**flatten(PHYSICS['hip']), 'nonideal.amplifier_current_limit': 30.0,
               'nonideal.amplifier_bandwidth_hz': 2000.0}
    commands = [1.0, 45.0, math.nan, -2.0, -1.0e3, math.inf, 0.5] * 5
    context = rclpy.Context()
    rclpy.init(context=context)
    node = SeaPlantSimNode(context=context, parameter_overrides=[
        Parameter(key, value=value) for key, value in {
            **physics, 'seed': 4, 'command_timeout': 60.0, 'command_watchdog': 0.0,
            'real_time_factor': 0.0}.items()])
    truths = []
    try:
        node.stop()                     # this test takes the stepping thread's place
        real = node._truth_pub.publish
        node._truth_pub.publish = lambda data: (
            truths.append(deserialize_message(data, PlantGroundTruth)), real(data))
        with node._lock:
            node._publish_step()
            for current in commands:
                msg = MotorCurrentCommand(name=['sea_joint'], current=[current])
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(node._awaiting, 10 ** 9)
                node._on_command(msg)
        counters = node.counters
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    offline = SimulatedActuator(plant_from_mapping(physics), PERIOD, 10,
                                nonidealities_from_mapping(physics),
                                environment_from_mapping(physics), seed=4)
    expected = [offline.ground_truth()]
    for current in commands:
        offline.step(current)
        expected.append(offline.ground_truth())
    assert len(truths) == len(commands) + 1
    fields = ('applied_current', 'motor_position', 'motor_velocity', 'load_position',
              'external_torque', 'motor_friction_torque')
    for k, (msg, truth) in enumerate(zip(truths, expected)):
        assert [getattr(msg, field)[0] for field in fields] == \
            [getattr(truth, field) for field in fields], k
    assert counters['amplifier_saturations'] == 10 and counters['faults_value'] == 10
    assert counters['amplifier_faults'] == 10
