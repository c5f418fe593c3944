"""The simulator's start waits for the readers of every topic it publishes, not for
joint_states alone: a recorder (``wait_for_recorders``) then has every step of every topic.
The counts without ROS (sea_core.simulator.start_readers), and one process test: the lockstep
simulator holds step 0 while one topic lacks its reader. The recorded runs (lockstep and
realtime) are in test_recorder.py.
"""

from __future__ import annotations

import time

import pytest

from sea_core.params import SeaParameterError
from sea_core.simulator import SIMULATOR_TABLE, START_TOPICS, readers_missing, start_readers


def test_without_recorders_lockstep_waits_as_before_and_realtime_not_at_all():
    """wait_for_recorders 0: joint_states wait_for_subscribers, spring_torque the controller,
    nothing more (what the lockstep simulator always waited for); realtime starts at once."""
    assert start_readers(2, 0, lockstep=True) == {
        'joint_states': 2, 'spring_torque': 1, 'external_torque': 0, 'ground_truth': 0,
        'clock': 0}
    assert start_readers(1, 0, lockstep=False) == {}
    assert [spec.default for spec in SIMULATOR_TABLE if spec.name == 'wait_for_recorders'] == [0]


def test_a_recorder_is_waited_for_on_every_topic_the_simulator_publishes():
    needed = start_readers(3, 1, lockstep=True)          # controller, client, recorder
    assert set(needed) == set(START_TOPICS)
    assert needed == {'joint_states': 3, 'spring_torque': 2, 'external_torque': 1,
                      'ground_truth': 1, 'clock': 1}
    # joint_states at least the controller and the recorders, whatever wait_for_subscribers says.
    assert start_readers(1, 2, lockstep=True)['joint_states'] == 3
    # Realtime publishes no /clock; it waits only when asked to.
    assert start_readers(2, 1, lockstep=False) == {
        'joint_states': 2, 'spring_torque': 2, 'external_torque': 1, 'ground_truth': 1}


def test_readers_missing_names_each_topic_short_of_readers():
    needed = start_readers(3, 1, lockstep=True)
    # The recorder's joint_states reader matched, its ground_truth and /clock ones not yet:
    # the case the simulator used to start in.
    matched = {'joint_states': 3, 'spring_torque': 2, 'external_torque': 1, 'ground_truth': 0}
    assert readers_missing(needed, matched) == {'ground_truth': (0, 1), 'clock': (0, 1)}
    assert readers_missing(needed, {**matched, 'ground_truth': 1, 'clock': 2}) == {}


def test_bad_reader_counts_are_refused_with_their_values():
    with pytest.raises(SeaParameterError, match='wait_for_recorders = -1'):
        start_readers(1, -1, lockstep=True)
    with pytest.raises(SeaParameterError, match='wait_for_subscribers = 0'):
        start_readers(0, 0, lockstep=True)


@pytest.mark.process
def test_the_lockstep_simulator_holds_step_0_until_each_topic_has_its_readers(tmp_path):
    """``wait_for_recorders:=1``: a commander and every reader but the ground truth's there,
    the simulator publishes nothing (for 1.5 s after they matched); once a ground truth reader
    comes, step 0 goes out, on every topic."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from ros_harness import CONFIG
    from sea_bringup.client import client_node, wait_for
    from sea_bringup.processes import NodeProcess
    from sea_msgs.msg import JointTorque, MotorCurrentCommand, PlantGroundTruth
    from sea_ros_common import interfaces as io

    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    truth_topic = '/sea_plant_sim_node/' + io.GROUND_TRUTH[2:]
    with client_node() as client, NodeProcess(
            'sea_plant_sim_node', 'sea_plant_sim_node',
            ['--params-file', CONFIG, '-p', 'wait_for_recorders:=1', '-p', 'duration:=1.0'],
            str(tmp_path), tag='start_readers') as sim:
        commands = client.node.create_publisher(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND,
                                                io.LOOP_QOS)
        # The controller's two readers and the recorder's, on every topic but ground_truth.
        received = {
            'joint_states': client.collect(JointState, io.JOINT_STATES, keep_all),
            'spring_torque': client.collect(JointTorque, io.SPRING_TORQUE, keep_all),
            'external_torque': client.collect(JointTorque, io.EXTERNAL_TORQUE, keep_all),
            'clock': client.collect(Clock, io.CLOCK, io.CLOCK_QOS)}
        client.collect(JointState, io.JOINT_STATES, keep_all)
        client.collect(JointTorque, io.SPRING_TORQUE, keep_all)
        wait_for(lambda: commands.get_subscription_count() > 0 and all(
            subscription.get_publisher_count() > 0 for subscription in client.node.subscriptions),
            60.0, 'the simulator\'s publishers matched')
        time.sleep(1.5)
        with client.lock:
            early = {topic: len(messages) for topic, messages in received.items()}
        assert early == dict.fromkeys(received, 0), early
        received['ground_truth'] = client.collect(PlantGroundTruth, truth_topic, keep_all)
        wait_for(lambda: all(received.values()), 30.0, 'step 0 on every topic')
        with client.lock:
            first = {topic: messages[0] for topic, messages in received.items()}
        code = sim.stop()
    assert code == 0, sim.output()
    stamps = {topic: (msg.clock if topic == 'clock' else msg.header.stamp)
              for topic, msg in first.items()}
    assert {topic: (s.sec, s.nanosec) for topic, s in stamps.items()} == \
        dict.fromkeys(received, (0, 0))
