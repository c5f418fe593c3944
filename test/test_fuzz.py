"""No input stops the loop: parameters, messages and killed processes (fixed seeds, bounded).

The fast tests call the stability check in-process; the others start the nodes as processes
the way ``ros2 run`` does and reach them only through what users have: the parameter services
(``ros2 param set``), topics with ``ros2 topic pub``'s default QoS, and SIGKILL. The long
campaigns of the same functions are in ``sea_bench`` (sections ``fuzz`` and ``faults``).
"""

import math
import random
import time
import warnings

import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from ros_harness import CONFIG, controller_process, sim_process
from sea_bringup import fuzz
from sea_bringup.client import Parameters, client_node, wait_for
from sea_bringup.processes import NodeProcess
from sea_control_node.node import check_controller_values
from sea_core.model import ClosedLoopModel, scaled_roots
from sea_core.params import (CONTROLLER_TABLE, PLANT_TABLE, ControllerConfig,
                             SeaParameterError, controller_from_mapping, load_parameter_file)
from sea_msgs.msg import ControllerState, ImpedanceReference, JointTorque
from sea_plant_sim_node.node import NODE_TABLE as SIM_NODE_TABLE
from sea_ros_common import interfaces as io

CURRENT_LIMIT = 30.0       # [A] config/valkyrie_hip.yaml
WATCHDOG = next(s.default for s in SIM_NODE_TABLE if s.name == 'command_watchdog')   # [s]
# Scheduling allowance on top of a watchdog or timeout, on a 2-core machine that runs the
# test's own processes (and maybe another test run): a step or a timer that comes late.
SCHEDULING = 0.1


# -- the stability check, in-process -------------------------------------------------------------

def _draw(rng, spec):
    if spec.type is bool:
        return rng.random() < 0.5
    roll = rng.random()
    if roll < 0.1:
        return spec.low
    if roll < 0.2:
        return spec.high
    low = spec.low if spec.low > 0.0 else spec.high * 1e-9
    return math.exp(rng.uniform(math.log(low), math.log(spec.high)))


def test_stability_check_gives_a_verdict_for_every_in_range_set():
    """Before: ZeroDivisionError, LinAlgError and 'algebraic loop' escaped for about one in
    ten random in-range sets (and wq = 1e-300 was in range). Now each set is accepted or
    refused with a reason."""
    rng = random.Random(12)
    outcomes = {'accepted': 0, 'refused': 0}
    for _ in range(600):
        values = {s.name: _draw(rng, s) for s in CONTROLLER_TABLE if s.name != 'control_rate_hz'}
        values['control_rate_hz'] = rng.choice((1000.0, 5000.0))
        values.update({f'nominal.{s.name}': _draw(rng, s) for s in PLANT_TABLE})
        try:
            check_controller_values(values)
            outcomes['accepted'] += 1
        except SeaParameterError as error:
            assert str(error) and '\n' not in str(error)
            outcomes['refused'] += 1
    assert outcomes['accepted'] > 20 and outcomes['refused'] > 20, outcomes


def test_tiny_wq_is_refused_by_its_range():
    with pytest.raises(SeaParameterError, match=r'wq = 1e-300 is out of range \[0.1, '):
        check_controller_values({'wq': 1e-300})


def test_scaled_roots_agree_with_numpy_and_keep_badly_scaled_roots():
    poly = np.poly([-1.0, -2.0 + 3.0j, -2.0 - 3.0j, 0.5])
    assert np.allclose(np.sort_complex(scaled_roots(poly)), np.sort_complex(np.roots(poly)))
    # Roots six decades apart, and two at the origin (trailing zeros).
    wanted = np.array([-1e-3, -1e3 + 1e3j, -1e3 - 1e3j, -1e6])
    poly = np.concatenate([np.real(np.poly(wanted)), [0.0, 0.0]])
    found = np.sort_complex(scaled_roots(poly))
    assert np.count_nonzero(found == 0.0) == 2
    nonzero = found[found != 0.0]
    assert np.allclose(nonzero, np.sort_complex(wanted), rtol=1e-9)
    with pytest.raises(ValueError, match='not finite'):
        scaled_roots([1.0, math.inf, 1.0])


def test_paper_operating_points_keep_their_verdicts():
    """Scaling the roots changed no verdict of the paper's cases."""
    base = controller_from_mapping(load_parameter_file(CONFIG, 'sea_control_node'))
    for Kpi, Kdi, dob, verdict in [(100.0, 7.36, True, 'stable'), (1000.0, 23.27, True, 'stable'),
                                   (0.0, 0.0, False, 'marginal'), (100.0, 0.0, True, 'unstable')]:
        config = ControllerConfig(**{**{f: getattr(base, f) for f in (
            'Kpt', 'Kdt', 'wq', 'derivative_cutoff_hz', 'current_limit', 'control_rate_hz')},
            'Kpi': Kpi, 'Kdi': Kdi, 'dob_enabled': dob, 'nominal': base.nominal})
        got, _ = ClosedLoopModel(config.nominal, config, derivative_filters=True).stability()
        assert got == verdict, (Kpi, Kdi, dob)


# -- parameters through the services ---------------------------------------------------------------

@pytest.mark.process
@pytest.mark.parametrize('node, batches', [('sea_control_node', 300),
                                           ('sea_plant_sim_node', 60)])
def test_parameter_fuzz_never_stops_a_node(tmp_path, node, batches):
    """Every declared parameter with edge values of every type, then atomic batches: the
    node lives, a refused set changes nothing, an accepted one reads back."""
    with client_node() as tn, NodeProcess(node, node, ['--params-file', CONFIG], tmp_path,
                                          tag=node) as process:
        params = Parameters(tn, f'/{node}')
        stats = fuzz.parameter_fuzz(params, process.is_running, random.Random(2026),
                                    batches=batches)
        assert process.is_running(), process.output()
    assert stats['violations'] == [], '\n'.join(stats['violations'][:10])
    assert stats['sets'] > 1000 and stats['accepted'] > 20 and stats['refused'] > 500, stats
    assert 'Traceback' not in process.output(), process.output()


@pytest.mark.process
def test_named_edge_cases_of_the_issue_are_refused_with_a_reason(tmp_path):
    with client_node() as tn, controller_process(tmp_path, 'controller') as process:
        params = Parameters(tn, '/sea_control_node')
        for name, value, reason in [
                ('wq', 1.0e-300, 'wq = 1e-300 is out of range [0.1, 1e+06] rad/s'),
                ('nominal.Jm', 5e-324, 'nominal.Jm = 5e-324 is out of range [1e-07, 1]'),
                ('position_min', 10.0, 'position_min = 10 rad must be < position_max'),
                ('Kpi', 1.0e5, 'unstable')]:
            result = params.set(**{name: value})[0]
            assert not result.successful and reason in result.reason, (name, result.reason)
        result = params.set_raw([Parameter('Kpi', Parameter.Type.NOT_SET)])[0]
        assert not result.successful
        assert params.get('Kpi', 'wq', 'position_min') == [100.0, 188.5, -math.pi]
        assert process.is_running()


# -- messages with ros2 topic pub's default QoS --------------------------------------------------

@pytest.mark.process
def test_odd_messages_never_give_a_bad_command(tmp_path):
    with client_node() as tn, controller_process(tmp_path, 'controller') as process:
        stats = fuzz.controller_message_campaign(tn, process.is_running, random.Random(7),
                                                 pairs=1500, references=400,
                                                 current_limit=CURRENT_LIMIT)
    assert stats['alive'] and stats['answered_after'], stats
    assert stats['nonfinite_commands'] == 0 and stats['commands_over_limit'] == 0, stats
    assert stats['commands'] > 100, stats
    output = process.output()
    assert 'Traceback' not in output, output
    for warning in ('non-finite joint state', 'outside the joint limits', 'spring torque',
                    'impedance reference'):
        assert warning in output, (warning, output)


@pytest.mark.process
def test_odd_commands_fault_the_amplifier_and_its_watchdog_zeroes_the_current(tmp_path):
    limit = 30.0
    with client_node() as tn, sim_process(
            tmp_path, 'sim', '-p', 'time_mode:=realtime', '-p', 'rate_hz:=500.0',
            '-p', f'nonideal.amplifier_current_limit:={limit}') as process:
        stats = fuzz.simulator_command_campaign(tn, process.is_running, random.Random(9), 1500,
                                                limit, WATCHDOG)
    assert stats['alive'], process.output()
    assert stats['nonfinite_applied'] == 0 and stats['applied_over_limit'] == 0, stats
    assert stats['zero_after_s'] is not None, stats
    assert stats['zero_after_s'] < WATCHDOG + SCHEDULING, stats
    output = process.output()
    assert 'amplifier fault' in output and 'command_watchdog' in output, output
    assert 'Traceback' not in output, output


@pytest.mark.process
def test_reference_published_as_ros2_topic_pub_does_is_applied(tmp_path):
    """The README's `ros2 topic pub --once /impedance_reference ... "{position: [0.05]}"`: it
    waits for one matching subscription (with its default QoS), publishes once, and the
    controller applies it (before: incompatible durability, never delivered)."""
    with client_node() as tn, controller_process(tmp_path, 'controller') as process:
        states = tn.collect(ControllerState, io.CONTROLLER_STATE, 100)
        publisher = tn.node.create_publisher(ImpedanceReference, io.IMPEDANCE_REFERENCE,
                                             fuzz.ROS2_TOPIC_PUB_QOS)
        wait_for(lambda: publisher.get_subscription_count() >= 1, 30.0,
                 'a matching subscription, as ros2 topic pub --once waits for')
        publisher.publish(ImpedanceReference(position=[0.05]))
        joint_pub = tn.node.create_publisher(JointState, io.JOINT_STATES,
                                             fuzz.ROS2_TOPIC_PUB_QOS)
        torque_pub = tn.node.create_publisher(JointTorque, io.SPRING_TORQUE,
                                              fuzz.ROS2_TOPIC_PUB_QOS)
        wait_for(lambda: joint_pub.get_subscription_count() and torque_pub.get_subscription_count()
                 and tn.node.count_subscribers(io.CONTROLLER_STATE) > 0
                 and tn.node.count_publishers(io.CONTROLLER_STATE) > 0, 30.0, 'the topics')

        def applied(position):
            joint, torque = fuzz.fresh_pair('sea_joint')
            joint_pub.publish(joint)
            torque_pub.publish(torque)
            with tn.lock:
                return any(list(s.reference_position) == [position] for s in states)
        wait_for(lambda: applied(0.05), 10.0, 'a controller state with the reference 0.05 rad',
                 period=0.05)
        # A flood of references due far ahead fills the pending list; one due now still
        # gets in (the one due last is dropped instead).
        for k in range(1100):
            flood = ImpedanceReference(position=[0.01])
            flood.header.stamp.sec = 2 ** 31 - 1 - k
            publisher.publish(flood)
            if k % 5 == 4:
                time.sleep(0.002)      # the controller's reader (keep-last 10) keeps up
        time.sleep(0.5)
        publisher.publish(ImpedanceReference(position=[0.07]))
        wait_for(lambda: applied(0.07), 10.0, 'the reference due now after the flood',
                 period=0.05)
    output = process.output()
    assert 'incompatible QoS' not in output, output
    assert 'more than 1000 impedance references pending' in output, output


# -- kill -9 ----------------------------------------------------------------------------------------

@pytest.mark.process
def test_kill_either_node_in_realtime_zeroes_the_current_and_a_restart_resumes(tmp_path):
    sensor_timeout = 0.1
    starts = {'controller': 0, 'sim': 0}

    def start_controller():
        starts['controller'] += 1
        return controller_process(tmp_path, f'controller_{starts["controller"]}',
                                  '-p', 'control_rate_hz:=1000.0',
                                  '-p', f'sensor_timeout:={sensor_timeout}').start()

    def start_simulator():
        starts['sim'] += 1
        return sim_process(tmp_path, f'sim_{starts["sim"]}', '-p', 'time_mode:=realtime',
                           '-p', 'rate_hz:=1000.0', '-p', 'environment.torque_profile:=step',
                           '-p', 'environment.torque_amplitude:=1.0').start()

    with client_node() as tn:
        # settle: a simulator killed within a couple of seconds of the controller's restart
        # can block the new controller in a synchronous Fast DDS publish for seconds (see
        # fault_campaign); the bench measures that case, the test the watchdogs' own timing.
        result = fuzz.fault_campaign(tn, start_controller, start_simulator, random.Random(3),
                                     rounds=2, watchdog=WATCHDOG, sensor_timeout=sensor_timeout,
                                     settle=3.0)
    for name, limit in (('controller', WATCHDOG), ('simulator', sensor_timeout)):
        stats = result[name]
        assert stats['kills'] == 1 and stats['resumed'] == 1, result
        delay, stall = stats['zero_delays_s'][0], stats['stall_s'][0]
        assert delay is not None, f'no zero after the kill of the {name}: {stats}'
        if delay < limit + SCHEDULING:
            continue
        # The survivor itself went silent (a Fast DDS publish to the just-killed peer blocks
        # it, 0.3-3 s, measured by sea_bench's faults section): its watchdog must
        # still zero within the limit of it running again.
        assert stall is not None and stall > limit and delay < stall + limit + SCHEDULING, \
            f'zero {delay:.3f} s after the kill of the {name}: {stats}'
        warnings.warn(f'the survivor of the {name} kill was silent for {stall:.2f} s '
                      f'(Fast DDS publish stall); its zero came {delay:.2f} s after the kill')
