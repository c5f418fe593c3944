"""Both nodes as separate processes over DDS, in lockstep, against sea_core's model.

The processes are found as ``ros2 run`` finds them, configured with ``--params-file`` and
``-p`` as a user would, and driven through topics and the parameter services.
"""

import math
import signal
import time

import control
import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ros_harness import CONFIG
from sea_bringup.client import Parameters, client_node, wait_for
from sea_bringup.processes import NodeProcess
from sea_core.model import ClosedLoopModel
from sea_core.params import ControllerConfig, PlantParameters
from sea_msgs.msg import ImpedanceReference, JointTorque, MotorCurrentCommand
from sea_ros_common import interfaces as io

pytestmark = pytest.mark.process  # every test here starts ROS nodes (not in make test-fast)

STEP = 0.05          # [rad]
STEP_TIME = 0.1      # [s] sim time of the reference step
PERIOD = 1.0 / 5000.0
# The linear model has no current limit (see test_controller.py).
NO_LIMIT = ['-p', 'current_limit:=100000.0']
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def _publish_reference(node, publisher, position, at):
    msg = ImpedanceReference(position=[position])
    msg.header.stamp.sec = int(at)
    msg.header.stamp.nanosec = int(round((at - int(at)) * 1e9))
    publisher.publish(msg)


def _samples(messages):
    """Time, position, effort of each step once: step 0 comes again while the simulator waits
    for a first answer (on a busy machine it may re-send it), identical each time."""
    time = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in messages])
    keep = np.ones(len(time), dtype=bool)
    keep[:-1] = time[1:] != time[:-1]
    position = np.array([m.position[0] for m in messages])
    effort = np.array([m.effort[0] for m in messages])
    return time[keep], position[keep], effort[keep]


#: The simulator's pace for a run whose every message a test's Python client keeps: it takes
#: some 2,000 callbacks/s, and a reliable keep-last writer drops what a reader has not taken
#: once it is its history's depth (1000) behind (a later -p real_time_factor overrides it).
PACED = ('-p', 'real_time_factor:=0.25')


def lockstep_run(tmp_path, tag, duration, controller_args=(), sim_args=(), references=(),
                 during=None):
    """Run controller and simulator until the simulator's ``duration`` ends.

    Returns the joint states the test node received, the controller's parameter client
    results of ``during`` (called with (Parameters, sim-time getter) while the run goes on)
    and the exit codes.
    """
    controller = NodeProcess('sea_control_node', 'sea_control_node',
                             ['--params-file', CONFIG, *controller_args], tmp_path,
                             tag=f'{tag}_controller')
    # PACED: this test's client keeps every joint state.
    sim = NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                      ['--params-file', CONFIG, '-p', f'duration:={duration}',
                       '-p', 'wait_for_subscribers:=2', *PACED, *sim_args],
                      tmp_path, tag=f'{tag}_sim')
    with client_node() as tn, controller:
        states = tn.collect(JointState, io.JOINT_STATES, KEEP_ALL)
        reference_pub = tn.node.create_publisher(ImpedanceReference, io.IMPEDANCE_REFERENCE,
                                                 io.REFERENCE_QOS)
        wait_for(lambda: reference_pub.get_subscription_count() > 0, 30.0,
                 'the controller to subscribe to impedance_reference')
        for at, position in references:
            _publish_reference(tn.node, reference_pub, position, at)
        params = Parameters(tn, '/sea_control_node')
        result = None
        with sim:
            if during is not None:
                def sim_time():
                    with tn.lock:
                        return _samples(states[-1:])[0][0] if states else 0.0
                result = during(params, sim_time, lambda at, pos: _publish_reference(
                    tn.node, reference_pub, pos, at))
            sim_code = sim.wait(timeout=600.0)
        expected = int(round(duration / PERIOD))
        wait_for(lambda: len(states) >= expected, 10.0, f'{expected} joint states')
        controller_code = controller.stop()
    assert sim_code == 0, sim.output()
    assert controller_code == 0, controller.output()
    assert 'Traceback' not in controller.output() + sim.output()
    with tn.lock:
        return list(states), result


def _model_response(config, time, steps):
    """theta_L of eq. (15) with the derivative filters for reference ``steps`` [(t, size)]."""
    tf = ClosedLoopModel(PlantParameters(), config, derivative_filters=True).reference_response()
    output = np.zeros_like(time)
    for at, size in steps:
        start = int(round(at / PERIOD))
        _, y = control.step_response(tf, time[start:] - time[start])
        output[start:] += size * y
    return output


@pytest.mark.parametrize('dob', [False, True], ids=['no DOB', 'DOB'])
def test_lockstep_step_matches_model(tmp_path, dob):
    states, _ = lockstep_run(tmp_path, 'step', 0.8,
                             controller_args=[*NO_LIMIT, '-p', f'dob_enabled:={str(dob).lower()}'],
                             references=[(STEP_TIME, STEP)])
    time, position, _ = _samples(states)
    assert len(time) == 4000
    assert np.allclose(np.diff(time), PERIOD, atol=1e-9)   # every step, in order
    config = ControllerConfig(dob_enabled=dob, current_limit=1e5)
    model = _model_response(config, time, [(STEP_TIME, STEP)])
    error = np.max(np.abs(position - model))
    assert error < 0.02 * STEP, f'max deviation {100 * error / STEP:.2f} % of the step'


def test_same_seed_same_samples(tmp_path):
    noisy = ['-p', 'nonideal.torque_noise_std:=0.05', '-p', 'nonideal.motor_coulomb:=0.01',
             '-p', 'nonideal.encoder_resolution:=1e-5', '-p', 'seed:=7']
    runs = [_samples(lockstep_run(tmp_path, f'seed{n}', 0.3, sim_args=noisy,
                                  references=[(0.05, STEP)])[0]) for n in range(2)]
    assert len(runs[0][0]) == 1500
    for a, b in zip(*runs):
        assert np.array_equal(a, b)
    assert np.std(np.diff(runs[0][2])) > 0.01     # the noise is really on


def _bad_cases():
    return [
        ('negative', dict(Kpi=-1.0), 'Kpi = -1.0 is out of range [0, 100000] N*m/rad'),
        ('NaN', dict(Kdi=math.nan), 'Kdi = nan must be finite'),
        ('inf', dict(Kpt=math.inf), 'Kpt = inf must be finite'),
        ('string', dict(Kpi='stiff'), "Kpi = 'stiff' must be a number"),
        ('bool for float', dict(Kdi=True), 'Kdi = True must be a number'),
        ('string for bool', dict(dob_enabled='yes'), "dob_enabled = 'yes' must be a bool"),
        ('out of range', dict(Kpi=2.0e5), 'Kpi = 200000.0 is out of range'),
        ('open bound', dict(current_limit=0.0), 'current_limit = 0.0 is out of range [0.001,'),
        ('above Nyquist', dict(wq=20000.0), 'wq = 20000 rad/s must be < pi*control_rate_hz'),
        ('unstable', dict(Kpi=20000.0), 'unstable for the nominal plant: pole at s = '),
        ('unstable when sampled', dict(Kpt=1000.0), 'unstable at 5000 Hz for the nominal '
                                                    'plant: discrete pole at z = '),
        ('read-only', dict(control_rate_hz=1000.0), 'read-only'),
        ('bad nominal', dict(**{'nominal.k': -1.0}), 'nominal.k = -1.0 is out of range'),
    ]


def test_runtime_parameters_take_effect_and_bad_ones_change_nothing(tmp_path):
    """One lockstep run, as a user would drive it: a step with the DOB off; Kpi, Kdi changed
    through the parameter services and a second step; a dozen bad changes refused; the DOB
    switched on and a third step. Each step must follow the model of the gains in force."""
    steps = [(0.1, STEP)]
    plan = {}

    def during(params, sim_time, reference):
        # Settled (the no-DOB step needs ~0.8 s), so each step starts from rest.
        wait_for(lambda: sim_time() > 1.0, 120.0, 'sim time 1.0 s')
        plan['before'] = params.get('Kpi', 'Kdi', 'dob_enabled')
        plan['changes'] = [sim_time()]
        # ros2 param set /sea_control_node Kpi 300 (an integer: taken as 300.0)
        results = params.set(Kpi=300, Kdi=12.0)
        assert all(r.successful for r in results), [r.reason for r in results]
        plan['after_valid'] = params.get('Kpi', 'Kdi')
        at = sim_time() + 0.3
        steps.append((at, STEP))
        reference(at, 2 * STEP)
        refusals = {}
        for name, values, expected in _bad_cases():
            before = params.get(*values)
            result = params.set(**values)[0]
            refusals[name] = (result.successful, result.reason, expected)
            assert params.get(*values) == before, name
        # atomically: one bad value refuses the whole batch
        atomic = params.set_atomically(Kpi=150.0, Kdi=-3.0)
        plan['atomic'] = (atomic.successful, atomic.reason, params.get('Kpi', 'Kdi'))
        # non-atomic: each value gets its own result
        plan['separate'] = [(r.successful, r.reason)
                            for r in params.set(Kdi=-3.0, derivative_cutoff_hz=250.0)]
        plan['refusals'] = refusals
        wait_for(lambda: sim_time() > at + 0.8, 120.0, 'the second step to settle')
        plan['changes'].append(sim_time())
        assert params.set(dob_enabled=True)[0].successful
        at = sim_time() + 0.3
        steps.append((at, STEP))
        reference(at, 3 * STEP)
        plan['descriptor'] = params.describe('Kpi')[0]
        return plan

    states, plan = lockstep_run(tmp_path, 'params', 3.5,
                                controller_args=[*NO_LIMIT, '-p', 'dob_enabled:=false'],
                                references=steps, during=during)
    assert plan['before'] == [100.0, 7.36, False]
    assert plan['after_valid'] == [300.0, 12.0]
    for name, (successful, reason, expected) in plan['refusals'].items():
        assert not successful, name
        assert expected in reason, (name, reason)
    assert plan['atomic'] == (False, plan['atomic'][1], [300.0, 12.0])
    assert 'Kdi = -3.0' in plan['atomic'][1]
    assert not plan['separate'][0][0] and plan['separate'][1][0]
    descriptor = plan['descriptor']
    assert descriptor.floating_point_range[0].to_value == 1e5 and 'N*m/rad' in \
        descriptor.description

    # The response: each step follows the model of the gains in force at the time
    time, position, _ = _samples(states)
    assert np.allclose(np.diff(time), PERIOD, atol=1e-9)
    first, second, third = steps
    # Each segment runs from its step to the next parameter change.
    segments = [
        (ControllerConfig(dob_enabled=False, current_limit=1e5), first, plan['changes'][0]),
        (ControllerConfig(Kpi=300.0, Kdi=12.0, dob_enabled=False, current_limit=1e5),
         second, plan['changes'][1]),
        (ControllerConfig(Kpi=300.0, Kdi=12.0, dob_enabled=True, current_limit=1e5),
         third, time[-1]),
    ]
    for n, (config, (at, size), end) in enumerate(segments):
        window = (time >= at - 1e-9) & (time < end - 1e-9)
        local = time[window] - time[window][0]
        base = position[window][0]
        model = base + size * control.step_response(
            ClosedLoopModel(PlantParameters(), config, derivative_filters=True)
            .reference_response(), local)[1]
        error = np.max(np.abs(position[window] - model))
        assert error < 0.02 * size, f'step {n + 1}: {100 * error / size:.2f} % of the step'


def test_controller_refuses_bad_startup_parameters(tmp_path):
    with NodeProcess('sea_control_node', 'sea_control_node',
                     ['--params-file', CONFIG, '-p', 'wq:=20000.0'], tmp_path) as bad:
        code = bad.wait(timeout=60.0)
    assert code == 2
    lines = [line for line in bad.output().splitlines() if line.strip()]
    assert lines == ['sea_control_node: error: wq = 20000 rad/s must be < pi*control_rate_hz '
                     '= 15708 rad/s (the Nyquist frequency)']


def answer_one_sample(tn, commands, position=0.01, torque=1.0, timeout=30.0):
    """Act as the sensor until the controller answers: publish one joint state + spring torque
    pair (stamp 1 s) again and again until a command stamped with it arrives, and return it.

    An answer is the only proof that the controller's command writer has matched the test's
    reader: the test seeing the controller's publisher (its own side of discovery) does not
    mean the controller has seen the test's subscription yet, and a command published before
    that reaches no one. Re-sending the same stamp is safe: the controller ticks a sample once
    and answers a repeat with the same command.
    """
    joint_pub = tn.node.create_publisher(JointState, io.JOINT_STATES, io.LOOP_QOS)
    torque_pub = tn.node.create_publisher(JointTorque, io.SPRING_TORQUE, io.LOOP_QOS)
    joint = JointState(name=['sea_joint'], position=[position], velocity=[0.0], effort=[torque])
    joint.header.stamp.sec = 1
    spring = JointTorque(name=['sea_joint'], torque=[torque])
    spring.header.stamp.sec = 1

    def answered():
        with tn.lock:
            return [c for c in commands if c.header.stamp.sec == 1 and c.header.stamp.nanosec == 0]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        joint_pub.publish(joint)
        torque_pub.publish(spring)
        try:
            wait_for(answered, 0.1, 'an answer')
            return answered()[0]
        except AssertionError:
            continue
    raise AssertionError(f'timed out after {timeout} s waiting for the controller to answer')


def test_sigterm_ends_cleanly_with_zero_current(tmp_path):
    # sensor_timeout 10 s: the watchdog's zero current cannot come before the SIGTERM's.
    with client_node() as tn:
        commands = tn.collect(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND, KEEP_ALL)
        with NodeProcess('sea_control_node', 'sea_control_node',
                         ['--params-file', CONFIG, '-p', 'sensor_timeout:=10.0'],
                         tmp_path) as controller:
            answer = answer_one_sample(tn, commands)
            count = len(commands)
            code = controller.stop(signal.SIGTERM)
        wait_for(lambda: len(commands) > count, 5.0, 'the last command')
    assert code == 0
    assert 'Traceback' not in controller.output()
    assert answer.current[0] != 0.0       # so the zero below is stop()'s, not a tick's
    last = commands[-1]
    assert list(last.current) == [0.0]
    assert (last.header.stamp.sec, last.header.stamp.nanosec) != (1, 0)
