"""sea_control_node with several joints, driven by a test client as the sensors and a user.

The controller runs as its own process (``NodeProcess``, ended by its id also when a test
fails); the test publishes JointState and JointTorque arrays, each sample answered before the
next, and replays the same samples through one sea_core DobImpedanceController per joint.
"""

import math
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ros_harness import CONFIG
from sea_bringup.client import Parameters, client_node, wait_for
from sea_bringup.processes import NodeProcess
from sea_control_node.node import check_controller_values
from sea_core.controller import DobImpedanceController
from sea_core.params import (PlantParameters, SeaParameterError,
                             controller_from_mapping, flatten, load_parameter_file)
from sea_msgs.msg import ControllerState, ImpedanceReference, JointTorque, MotorCurrentCommand
from sea_ros_common import interfaces as io

pytestmark = pytest.mark.process  # every test here starts the controller (not in test-fast)

KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
PERIOD_NS = 200_000          # [ns] one tick at the default 5 kHz
RUN_BASE = 10_000_000_000    # [ns] stamp of the run's first sample
WALL_CLOCK = 10 ** 15        # [ns] stamps above: the controller's own (watchdog, stop)
RTOL = 1e-12


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def stamped(msg, nanoseconds):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return msg


def controller(tmp_path, tag, parameters=None, *args):
    """The controller with ``parameters`` ({name: value}, nested as a file nests them) in a
    parameter file of its own (not started yet)."""
    files = []
    if parameters is not None:
        path = tmp_path / f'{tag}.yaml'
        path.write_text(yaml.safe_dump({'sea_control_node': {'ros__parameters': parameters}}))
        files = ['--params-file', str(path)]
    return NodeProcess('sea_control_node', 'sea_control_node', [*files, *args], tmp_path,
                       tag=tag)


def random_joint(rng):
    """Per-joint parameters a user might give (gains, torque loop, nominal plant, limit),
    drawn until the stability check accepts them."""
    while True:
        base = PlantParameters()
        values = {
            'Kpi': float(np.exp(rng.uniform(np.log(20.0), np.log(1500.0)))),
            'Kdi': float(np.exp(rng.uniform(np.log(0.5), np.log(40.0)))),
            'Kpt': float(rng.uniform(0.3, 3.0)), 'Kdt': float(rng.uniform(0.0, 0.03)),
            'wq': float(rng.uniform(60.0, 600.0)),
            'derivative_cutoff_hz': float(rng.uniform(100.0, 600.0)),
            'dob_enabled': bool(rng.random() < 0.6),
            'current_limit': float(rng.uniform(3.0, 30.0)),
            'nominal': {name: float(getattr(base, name) * rng.uniform(0.5, 2.0))
                        for name in ('Jm', 'bm', 'JL', 'k', 'kt', 'N')},
        }
        try:
            check_controller_values(flatten(values))
            return values
        except SeaParameterError:
            continue


class Sensors:
    """The test as the sensors: publishes samples and waits for the controller's answer."""

    def __init__(self, tn):
        self.tn = tn
        self.commands = tn.collect(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND, KEEP_ALL)
        self.states = tn.collect(ControllerState, io.CONTROLLER_STATE, KEEP_ALL)
        self.diagnostics = tn.collect(DiagnosticArray, io.DIAGNOSTICS, KEEP_ALL)
        self.joint_pub = tn.node.create_publisher(JointState, io.JOINT_STATES, io.LOOP_QOS)
        self.torque_pub = tn.node.create_publisher(JointTorque, io.SPRING_TORQUE, io.LOOP_QOS)

    def answers(self, stamp, received=None):
        with self.tn.lock:
            return [m for m in (self.commands if received is None else received)
                    if stamp_ns(m) == stamp]

    def send(self, stamp, names, position, velocity, torque_names, torque):
        self.joint_pub.publish(stamped(JointState(
            name=list(names), position=list(position), velocity=list(velocity)), stamp))
        self.torque_pub.publish(stamped(JointTorque(name=list(torque_names),
                                                    torque=list(torque)), stamp))

    def warm_up(self, joints):
        """Samples that no joint may use (NaN positions) until one is answered within 0.3 s,
        less than pair_timeout (1 s): both halves got through and the command came back, so
        every path is matched; the controller has had no valid sample yet."""
        n = len(joints)
        for attempt in range(200):
            stamp = 1_000_000_000 + attempt * 1_000_000
            self.send(stamp, joints, [math.nan] * n, [0.0] * n, joints, [0.0] * n)
            try:
                wait_for(lambda: self.answers(stamp), 0.3, 'warm-up')
                return attempt + 1
            except AssertionError:
                continue
        raise AssertionError('the controller never answered a sample')

    def exchange(self, k, *sample):
        stamp = RUN_BASE + k * PERIOD_NS
        self.send(stamp, *sample)
        wait_for(lambda: self.answers(stamp), 10.0, f'the answer to sample {k}')
        return np.array(self.answers(stamp)[0].current)

    def fresh_report(self):
        """The controller's /diagnostics values of a report made after this call (the second
        one to come)."""
        with self.tn.lock:
            count = len(self.diagnostics)
        wait_for(lambda: len(self.diagnostics) >= count + 2, 10.0, 'two reports')
        with self.tn.lock:
            return {kv.key: kv.value for kv in self.diagnostics[count + 1].status[0].values}

    def report(self, after_ticks):
        """The controller's last /diagnostics values once they count ``after_ticks`` ticks."""
        def current():
            with self.tn.lock:
                found = [{kv.key: kv.value for kv in s.values}
                         for msg in self.diagnostics for s in msg.status
                         if s.name.startswith('/sea_control_node:')]
            return found[-1] if found and int(found[-1]['ticks']) >= after_ticks else None
        wait_for(current, 10.0, '/diagnostics after the run')
        return current()


def _configs(joints, parameters):
    """Each joint's ControllerConfig from a parameter mapping as the node reads it."""
    flat = flatten(parameters)
    if len(joints) == 1:
        return [controller_from_mapping(flat, others='ignore')]
    return [controller_from_mapping({**flat, **{k[len(j) + 1:]: v for k, v in flat.items()
                                                 if k.startswith(j + '.')}}, others='ignore')
            for j in joints]


@pytest.mark.parametrize('n', [1, 3])
def test_commands_equal_one_single_controller_per_joint(tmp_path, n):
    """Random gains, nominal plants and inputs; names in the messages in another order than
    `joints`, with a joint of no one's; references by name at a stamp. N = 1 (the plain
    parameters of config/valkyrie_hip.yaml) must give today's commands bit for bit."""
    rng = np.random.default_rng(900 + n)
    if n == 1:
        joints = ['sea_joint']
        parameters = load_parameter_file(CONFIG, 'sea_control_node')
    else:
        joints = ['hip', 'knee', 'ankle']
        parameters = {'joints': joints, **{j: random_joint(rng) for j in joints}}
    parameters = {**parameters, 'sensor_timeout': 10.0, 'pair_timeout': 1.0}
    configs = _configs(joints, parameters)
    singles = [DobImpedanceController(config) for config in configs]
    samples = 400
    # Reference: for every joint (empty names) at sample 60; for two by name at sample 200.
    ref_at = (60, 200)
    first_ref = rng.uniform(-0.1, 0.1, n)
    second_names = joints[::-1][:max(1, n - 1)]
    second_ref = rng.uniform(-0.1, 0.1, len(second_names))
    second_ff = rng.uniform(-2.0, 2.0, len(second_names))
    theta_ref, tau_ff = np.zeros(n), np.zeros(n)
    order = list(range(n))[::-1]                  # the messages name the joints reversed
    with client_node() as tn, controller(tmp_path, f'controller{n}', parameters) as process:
        sensors = Sensors(tn)
        reference_pub = tn.node.create_publisher(ImpedanceReference, io.IMPEDANCE_REFERENCE,
                                                 io.REFERENCE_QOS)
        wait_for(lambda: reference_pub.get_subscription_count() > 0, 30.0, 'the reference topic')
        sensors.warm_up(joints)
        reference_pub.publish(stamped(ImpedanceReference(position=first_ref.tolist()),
                                      RUN_BASE + ref_at[0] * PERIOD_NS))
        reference_pub.publish(stamped(ImpedanceReference(
            name=second_names, position=second_ref.tolist(),
            feedforward_torque=second_ff.tolist()), RUN_BASE + ref_at[1] * PERIOD_NS))
        got, want = [], []
        for k in range(samples):
            t = k * PERIOD_NS * 1e-9
            position = 0.08 * np.sin(2 * np.pi * (3 + np.arange(n)) * t + rng.uniform(0, 0.1)) \
                + 0.01 * rng.normal(size=n)
            velocity = rng.normal(size=n)
            torque = 20.0 * rng.normal(size=n)
            if k == ref_at[0]:
                theta_ref[:] = first_ref
            if k == ref_at[1]:
                for name, value, ff in zip(second_names, second_ref, second_ff):
                    theta_ref[joints.index(name)], tau_ff[joints.index(name)] = value, ff
            if n > 1 and k % 2:
                names = [joints[j] for j in order] + ['elbow']
                sample = (names, [*position[order], 0.3], [*velocity[order], 0.0],
                          names, [*torque[order], 1.0])
            else:
                sample = (joints, position, velocity, joints, torque)
            got.append(sensors.exchange(k, *sample))
            if k == 0:
                for j, single in enumerate(singles):
                    single.prime(position[j], torque[j], theta_ref[j], tau_ff[j])
            want.append([single.step(position[j], torque[j], theta_ref[j], tau_ff=tau_ff[j])
                         .current for j, single in enumerate(singles)])
        report = sensors.report(samples)
        states = {stamp_ns(s): s for s in sensors.states if stamp_ns(s) >= RUN_BASE}
        code = process.stop()
    assert code == 0, process.output()
    got, want = np.array(got), np.array(want)
    assert got.shape == (samples, n)
    if n == 1:
        assert np.array_equal(got, want), np.argwhere(got != want)[:5]
    else:
        scale = np.max(np.abs(want), axis=0)
        bad = np.argwhere(np.abs(got - want) > RTOL * (np.abs(want) + scale))
        assert bad.size == 0, (bad[:5], got[tuple(bad[0])], want[tuple(bad[0])])
    assert np.any(np.abs(got) == np.array([c.current_limit for c in configs])), \
        'no joint reached its current limit'
    # The controller state: one per tick, arrays in `joints` order, the references in force.
    last = states[RUN_BASE + (samples - 1) * PERIOD_NS]
    assert list(last.name) == joints and len(states) == samples
    assert np.allclose(last.reference_position, theta_ref, rtol=0, atol=0)
    assert list(last.kpi) == [c.Kpi for c in configs]
    assert list(last.dob_enabled) == [c.dob_enabled for c in configs]
    assert report['invalid_references'] == '0'
    # Both halves of every other sample named a joint of no one's.
    assert report['unknown_joint_messages'] == ('0' if n == 1 else str(samples))
    if n > 1:
        assert report['knee.Kpi'] == f'{configs[1].Kpi:g}' and report['ankle.watchdog'] == 'ok'
        assert "names joint 'elbow', which this controller does not control" in \
            process.output()


def test_a_bad_joint_holds_or_zeroes_and_the_others_go_on(tmp_path):
    """Per joint: a NaN, a position out of limits, a joint missing from a message, a wrong
    array length; then one joint's sensor dead (NaN) for longer than sensor_timeout: that
    joint alone gets zero current, and is re-primed (no kick) when it comes back."""
    joints = ['hip', 'knee', 'ankle']
    timeout = 0.5
    parameters = {'joints': joints, 'sensor_timeout': timeout, 'pair_timeout': 1.0,
                  'diagnostics_period': 0.1, 'knee': {'position_max': 0.5}}
    configs = _configs(joints, parameters)
    samples = 260
    dead = range(120, 200)                        # ankle's NaN: paced to outlast the timeout
    plan = []
    for k in range(samples):
        position = 0.05 * np.sin(0.05 * k + np.arange(3))
        plan.append({'names': list(joints), 'position': position, 'velocity': np.zeros(3),
                     'torque_names': list(joints), 'torque': 5.0 * np.cos(0.05 * k + np.arange(3))})
    plan[20]['position'][0] = math.nan                       # hip: NaN position
    plan[30]['position'][1] = 0.7                            # knee: beyond its position_max
    plan[40]['names'], plan[40]['position'] = ['hip', 'ankle'], plan[40]['position'][[0, 2]]
    plan[40]['velocity'] = np.zeros(2)                       # knee missing from joint_states
    plan[50]['torque'] = plan[50]['torque'][:2]              # 3 names, 2 torques: all held
    plan[60]['torque'][2] = math.inf                         # ankle: inf torque
    for k in dead:
        plan[k]['position'][2] = math.nan
    bad_entries = 1 + 1 + 1 + 3 + 1 + len(dead)
    with client_node() as tn, controller(tmp_path, 'controller', parameters) as process:
        sensors = Sensors(tn)
        sensors.warm_up(joints)
        before = sensors.fresh_report()       # the warm-up's invalid samples
        got = []
        for k, p in enumerate(plan):
            got.append(sensors.exchange(k, p['names'], p['position'], p['velocity'],
                                        p['torque_names'], p['torque']))
            if k in dead and k - dead[0] < 60:
                time.sleep(timeout / 40)    # pacing: the dead stretch outlasts the timeout
        report = sensors.report(samples)
        with tn.lock:
            zeros = [np.array(m.current) for m in sensors.commands if stamp_ns(m) > WALL_CLOCK]
        code = process.stop()
    assert code == 0, process.output()
    got = np.array(got)

    # The replay: one fresh controller per joint, primed at the first sample; each entry
    # that cannot be used replaced by the joint's last valid value (position and velocity
    # together); the ankle zeroed from the first zero it got until valid samples return,
    # then a fresh controller primed on that sample.
    singles = [DobImpedanceController(c) for c in configs]
    held = [None] * 3
    want = np.zeros_like(got)
    faulted = [False] * 3
    fault_ticks = []
    for k, p in enumerate(plan):
        names = p['names']
        for j, joint in enumerate(joints):
            pos = p['position'][names.index(joint)] if joint in names else math.nan
            joint_ok = joint in names and math.isfinite(pos) and \
                -math.pi <= pos <= (0.5 if joint == 'knee' else math.pi)
            tau = p['torque'][j] if len(p['torque']) == 3 else math.nan
            torque_ok = math.isfinite(tau)
            if not joint_ok:
                pos = held[j][0]
            if not torque_ok:
                tau = held[j][1]
            if j == 2 and got[k, j] == 0.0 and not (joint_ok and torque_ok):
                faulted[j] = True
                fault_ticks.append(k)
                continue
            if joint_ok and torque_ok:
                held[j] = (pos, tau)
            if k == 0 or faulted[j]:
                singles[j] = DobImpedanceController(configs[j])
                singles[j].prime(pos, tau)
                faulted[j] = False
            want[k, j] = singles[j].step(pos, tau).current
    scale = np.max(np.abs(want), axis=0)
    bad = np.argwhere(np.abs(got - want) > RTOL * (np.abs(want) + scale))
    assert bad.size == 0, (bad[:5], got[tuple(bad[0])], want[tuple(bad[0])])
    # The ankle: held first, then zero (a fault) to the end of the dead stretch, then back.
    assert fault_ticks and fault_ticks == list(range(fault_ticks[0], dead[-1] + 1))
    assert fault_ticks[0] > dead[0]
    assert got[dead[-1] + 1, 2] != 0.0
    # ...while hip and knee were never zeroed. (Samples kept coming, so the ankle's zero came
    # with them; a watchdog zero, if a stall brought one, may zero no other joint.)
    assert np.all(got[:, :2] != 0.0)
    assert all(z[2] == 0.0 and z[0] != 0.0 and z[1] != 0.0 for z in zeros)
    # Counted per joint and in all; warned once per kind naming the joint.
    def counted(key):
        return int(report[key]) - int(before[key])
    assert counted('invalid_samples') == bad_entries
    assert [counted(f'{j}.invalid_samples') for j in joints] == [2, 3, 2 + len(dead)]
    assert [counted(f'{j}.sensor_timeouts') for j in joints] == [0, 0, 1]
    assert report['watchdog'] == 'ok' and report['ankle.fault'] == '-'
    output = process.output()
    for text in ("joint 'hip': non-finite joint state", "joint 'knee': joint position 0.7 rad "
                 'outside the joint limits [-3.14159, 0.5]', "joint_states without joint 'knee'",
                 'spring_torque with 3 names and 2 torques: every joint (hip, knee, ankle) '
                 'holds its last valid spring torque',
                 "joint 'ankle': non-finite spring torque",
                 "joint 'ankle': invalid measurements for longer than sensor_timeout",
                 "joint 'ankle': valid measurements again after"):
        assert text in output, (text, output)
    assert output.count("joint 'ankle': non-finite joint state") == 1


def test_one_unstable_joint_refuses_the_whole_atomic_batch(tmp_path):
    joints = ['hip', 'knee', 'ankle']
    # A plain Kpi (a one-joint file's) declares nothing here: ignored, with a warning.
    with client_node() as tn, controller(tmp_path, 'controller',
                                         {'joints': joints, 'Kpi': 250.0}) as process:
        params = Parameters(tn, '/sea_control_node')
        names = params.list_names()
        refused = params.set_atomically(**{'hip.Kpi': 300.0, 'knee.Kpi': 20000.0})
        after_refusal = params.get('hip.Kpi', 'knee.Kpi')
        accepted = params.set_atomically(**{'hip.Kpi': 300.0, 'knee.Kdi': 12.0,
                                            'ankle.dob_enabled': False})
        after = params.get('hip.Kpi', 'knee.Kdi', 'ankle.dob_enabled', 'knee.Kpi')
        bad_range = params.set(**{'ankle.Kpi': -1.0})[0]
        descriptor = params.describe('knee.Kpi')[0]
        sensors = Sensors(tn)

        def reported():
            with tn.lock:
                found = [{kv.key: kv.value for kv in s.values} for msg in sensors.diagnostics
                         for s in msg.status]
            return found and found[-1]['hip.Kpi'] == '300' and found[-1]
        wait_for(reported, 10.0, "/diagnostics with hip's new Kpi")
        report = reported()
        code = process.stop()
    assert code == 0, process.output()
    for joint in joints:
        for name in ('Kpi', 'Kdi', 'dob_enabled', 'nominal.k', 'position_max',
                     'torque_sensor_range'):
            assert f'{joint}.{name}' in names
    assert 'Kpi' not in names and 'control_rate_hz' in names and 'joints' in names
    assert 'hip.control_rate_hz' not in names
    assert not refused.successful
    assert refused.reason.startswith('knee: Kpi = 20000, Kdi = 7.36'), refused.reason
    assert 'unstable' in refused.reason
    assert after_refusal == [100.0, 100.0]
    assert accepted.successful, accepted.reason
    assert after == [300.0, 12.0, False, 100.0]
    assert not bad_range.successful
    assert bad_range.reason == 'ankle.Kpi = -1.0 is out of range [0, 100000] N*m/rad'
    assert descriptor.floating_point_range[0].to_value == 1e5 and not descriptor.read_only
    assert report['ankle.dob_enabled'] == 'false' and report['knee.Kdi'] == '12'
    assert report['Kpi'] == '300, 100, 100'
    assert ('Kpi given without a joint, but this node controls 3 joints: ignored; per joint '
            'they are <joint>.<name> (hip.Kpi)') in process.output()


@pytest.mark.parametrize('args, message', [
    (['-p', 'joints:=[hip,knee]', '-p', 'knee.Kpi:=-1.0'],
     'knee.Kpi = -1.0 is out of range [0, 100000] N*m/rad'),
    (['-p', 'joints:=[hip,knee]', '-p', 'knee.Kpi:=20000.0'],
     'knee: Kpi = 20000, Kdi = 7.36, Kpt = 1, Kdt = 0.0143, wq = 188.5 with dob_enabled = '
     'true make the closed loop of eqs. (14)-(15) unstable for the nominal plant: pole at s = '),
    (['-p', 'joints:=[hip,knee]', '-p', 'hip.nominal.k:=1.0'],
     'hip.nominal.k = 1.0 is out of range [10, 1e+06] N*m/rad'),
    (['-p', 'joints:=[hip,hip]'], "joints: joint 'hip' is named more than once"),
    (['-p', 'joints:=[hip,2knee]'], "joints: joint '2knee' is not a valid name"),
], ids=['range', 'unstable', 'nominal', 'twice', 'name'])
def test_bad_startup_parameters_name_the_joint(tmp_path, args, message):
    with controller(tmp_path, 'bad', None, *args) as bad:
        code = bad.wait(timeout=60.0)
    assert code == 2, bad.output()
    lines = [line for line in bad.output().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f'sea_control_node: error: {message}'), lines

