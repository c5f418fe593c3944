"""The loop's pacing and its monitoring load: real_time_factor, the decimated
monitoring topics, the control thread's OS settings. Rates themselves are measured in
``make bench``, never asserted here: only bounds that hold on a loaded machine."""

import os
import time

import pytest

from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ros_harness import CONFIG, controller_process, sim_process
from sea_bringup.processes import NodeProcess
from sea_bringup.client import client_node, wait_for
from sea_msgs.msg import ControllerState, JointTorque, PlantGroundTruth
from sea_ros_common import interfaces as io, realtime
from test_nodes_lockstep import KEEP_ALL, PACED, PERIOD

GROUND_TRUTH = '/sea_plant_sim_node/' + io.GROUND_TRUTH[2:]


def _steps(messages, stamp=lambda m: m.header.stamp):
    """Distinct step indices of ``messages`` (step 0 may come more than once)."""
    return sorted({round((stamp(m).sec + stamp(m).nanosec * 1e-9) / PERIOD) for m in messages})


def _run(tmp_path, tag, duration, sim_args=(), controller_args=(), extra_topics=()):
    """A lockstep run; returns the messages of each topic and the wall time from the first
    joint state to the last [s]. The simulator starts once the controller and this client's
    two joint_states readers are there."""
    with client_node() as tn:
        received = {JointState: tn.collect(JointState, io.JOINT_STATES, KEEP_ALL)}
        times = []
        tn.node.create_subscription(JointState, io.JOINT_STATES,
                                    lambda m: times.append(time.monotonic()), KEEP_ALL)
        for msg_type, topic in extra_topics:
            received[msg_type] = tn.collect(msg_type, topic, KEEP_ALL)
        with controller_process(tmp_path, f'{tag}_controller', *controller_args) as controller:
            # The controller's topics matched before the first step (the simulator waits
            # for its own readers only).
            wait_for(lambda: all(subscription.get_publisher_count() > 0
                                 for subscription in tn.node.subscriptions
                                 if subscription.topic_name == f'/{io.CONTROLLER_STATE}'),
                     30.0, 'the controller\'s publishers')
            sim = sim_process(tmp_path, f'{tag}_sim', '-p', f'duration:={duration}',
                              '-p', 'wait_for_subscribers:=3', *PACED, *sim_args)
            with sim:
                assert sim.wait(timeout=600.0) == 0, sim.output()
            steps = int(round(duration / PERIOD))
            wait_for(lambda: len(_steps(received[JointState])) >= steps, 10.0,
                     f'{steps} joint states')
            assert controller.stop() == 0, controller.output()
        assert 'Traceback' not in controller.output() + sim.output()
        with tn.lock:
            return {k: list(v) for k, v in received.items()}, times[-1] - times[0]


@pytest.mark.process
def test_real_time_factor_keeps_sim_time_behind_wall_time(tmp_path):
    """real_time_factor 0.5: 0.2 s of sim time take at least 0.4 s of wall time, every step
    there, in order."""
    duration, factor = 0.2, 0.5
    received, wall = _run(tmp_path, 'rtf', duration, sim_args=['-p',
                                                               f'real_time_factor:={factor}'])
    steps = int(round(duration / PERIOD))
    assert _steps(received[JointState]) == list(range(steps))
    # Step k is published no earlier than k * PERIOD / factor after step 0's answer.
    assert wall >= (steps - 2) * PERIOD / factor, wall


def test_experiments_ask_for_free_running_lockstep(tmp_path):
    """The simulator's default paces at real time; the LockstepSession every experiment, the
    study and the bench run through passes real_time_factor 0, which a caller's later -p
    (an experiment's simulator section, a paced test) still overrides."""
    from sea_bringup.session import LockstepSession
    from sea_plant_sim_node.node import NODE_TABLE

    def factor(command):
        return [arg.split(':=', 1)[1] for arg in command
                if arg.startswith('real_time_factor:=')][-1]
    assert {spec.name: spec.default for spec in NODE_TABLE}['real_time_factor'] == 1.0
    assert factor(LockstepSession(CONFIG, 1.0, str(tmp_path)).sim.command) == '0.0'
    assert factor(LockstepSession(CONFIG, 1.0, str(tmp_path), sim_args=PACED).sim.command) \
        == '0.25'


@pytest.mark.process
def test_simulator_run_by_hand_paces_at_real_time(tmp_path):
    """Started without real_time_factor, as the README's first example does: it reports 1 in
    /diagnostics, and 1.5 s of wall time take at most twice that of sim time (bounds for a
    loaded machine: at 5 kHz the pair here is slower than real time anyway)."""
    from diagnostic_msgs.msg import DiagnosticArray
    with client_node() as tn:
        stamps = []

        def on_state(msg):
            with tn.lock:
                stamps.append((time.monotonic(), msg.header.stamp.sec
                               + msg.header.stamp.nanosec * 1e-9))
        tn.node.create_subscription(JointState, io.JOINT_STATES, on_state, 10)
        reports = tn.collect(DiagnosticArray, io.DIAGNOSTICS)
        with controller_process(tmp_path, 'by_hand_controller') as controller, \
                NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                            ['--params-file', CONFIG, '-p', 'wait_for_subscribers:=2',
                             '-p', 'diagnostics_period:=0.2'], tmp_path,
                            tag='by_hand_sim') as sim:
            wait_for(lambda: len(stamps) > 10, 120.0, 'the pair to step')
            time.sleep(1.5)
            with tn.lock:
                window = [s for s in stamps if s[0] >= stamps[-1][0] - 1.5]

            def factors():
                with tn.lock:
                    return [kv.value for msg in reports for status in msg.status
                            if 'sea_plant_sim_node' in status.name for kv in status.values
                            if kv.key == 'real_time_factor']
            wait_for(lambda: factors(), 30.0, 'the simulator\'s diagnostics')
            assert set(factors()) == {'1'}, factors()
            assert sim.stop() == 0, sim.output()
            assert controller.stop() == 0, controller.output()
    wall = window[-1][0] - window[0][0]
    sim_time = window[-1][1] - window[0][1]
    assert wall > 1.0 and 0.0 < sim_time <= 2.0 * wall + 0.05, (wall, sim_time)


@pytest.mark.process
def test_monitoring_topics_follow_their_decimation(tmp_path):
    """monitor_decimation 10 and state_decimation 4: ground truth, external torque and /clock
    every 10th step, controller_state every 4th tick, joint_states every step."""
    duration = 0.1
    steps = int(round(duration / PERIOD))
    received, _ = _run(
        tmp_path, 'decimation', duration, sim_args=['-p', 'monitor_decimation:=10'],
        controller_args=['-p', 'state_decimation:=4'],
        extra_topics=[(PlantGroundTruth, GROUND_TRUTH), (JointTorque, io.EXTERNAL_TORQUE),
                      (Clock, io.CLOCK), (ControllerState, io.CONTROLLER_STATE)])
    assert _steps(received[JointState]) == list(range(steps))
    every_tenth = list(range(0, steps, 10))
    assert _steps(received[PlantGroundTruth]) == every_tenth
    assert _steps(received[JointTorque]) == every_tenth
    assert _steps(received[Clock], stamp=lambda m: m.clock) == every_tenth
    # The controller ticks steps 0..steps-1: its 4th, 8th, ... tick is step 3, 7, ...
    assert _steps(received[ControllerState]) == list(range(3, steps, 4))


@pytest.mark.process
def test_thread_settings_never_fail_a_node(tmp_path):
    """A core that does not exist: a one-line warning, and the realtime loop runs."""
    with controller_process(tmp_path, 'core_controller', '-p', 'cpu_core:=1023') as controller:
        # Up first: the simulator's 1 s run could end while the controller still imports (some
        # seconds on a loaded machine), and the stop would then interrupt the import.
        wait_for(lambda: 'controlling joint' in controller.output(), 120.0,
                 'the controller\'s start line')
        with sim_process(tmp_path, 'core_sim', '-p', 'time_mode:=realtime', '-p',
                         'rate_hz:=200.0', '-p', 'duration:=1.0', '-p', 'cpu_core:=1023',
                         '-p', 'realtime_priority:=10') as sim:
            assert sim.wait(timeout=120.0) == 0, sim.output()
        assert controller.stop() == 0, controller.output()
    for output in (sim.output(), controller.output()):
        assert 'cpu_core = 1023: cannot pin the control thread' in output, output
        assert 'Traceback' not in output
    assert '200 steps' in sim.output()


def test_configure_thread_warns_where_the_process_may_not(monkeypatch):
    def refuse(*args):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    warnings = realtime.configure_thread(50, -1)
    assert len(warnings) == 1 and '\n' not in warnings[0]
    assert warnings[0].startswith('realtime_priority = 50: SCHED_FIFO not permitted')
    assert realtime.configure_thread(0, -1) == []


def test_the_bench_quotes_reaction_times_of_a_full_window():
    """A run's last controller report often holds its few final ticks (p50 = max): the bench
    quotes the last report with a window of a quarter of the largest or more."""
    from sea_bringup.bench import _reaction_reports

    def report(samples, p50):
        return {'reaction_time_samples': str(samples), 'reaction_time_p50_us': p50}
    reports = [report(0, '-'), report(900, '210.0'), report(1000, '200.0'),
               report(1000, '190.0'), report(3, '150.0'), report(0, '-')]
    chosen = _reaction_reports(reports)
    assert [r['reaction_time_p50_us'] for r in chosen] == ['210.0', '200.0', '190.0']
    assert _reaction_reports([report(3, '99.0')]) == [report(3, '99.0')]
    assert _reaction_reports([report(0, '-')]) == []
