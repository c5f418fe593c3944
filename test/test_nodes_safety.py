"""Safety of the node processes: dead sensors, NaN, namespaces, realtime mode, a dead controller.

Each test starts the nodes as separate processes the way ``ros2 run`` does (``NodeProcess``,
always as a context manager so they are ended, by their id, also when the test fails) and
drives them through topics and the parameter services, as a user or another node would.
"""

import math
import os
import signal
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ros_harness import CONFIG, controller_process, sim_process
from sea_bringup.client import Parameters, client_node, wait_for
from sea_control_node.node import NODE_TABLE as CONTROL_NODE_TABLE
from sea_core.controller import DobImpedanceController
from sea_core.params import controller_from_mapping, load_parameter_file
from sea_msgs.msg import ControllerState, ImpedanceReference, JointTorque, MotorCurrentCommand
from sea_ros_common import interfaces as io

pytestmark = pytest.mark.process  # every test here starts ROS nodes (not in make test-fast)

KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
PERIOD = 1.0 / 5000.0      # [s] lockstep step of config/valkyrie_hip.yaml
CURRENT_LIMIT = 30.0       # [A] config/valkyrie_hip.yaml
KPI = 100.0                # [N*m/rad] config/valkyrie_hip.yaml
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
SENSOR_TIMEOUT_DEFAULT = next(s.default for s in CONTROL_NODE_TABLE if s.name == 'sensor_timeout')
# [ns] Command stamps above this are the controller's wall-clock time: the watchdog's zeros
# (and stop()'s). A command that answers a sample carries the sample's stamp (sim time here).
WALL_CLOCK = 10 ** 15


# -- helpers -------------------------------------------------------------------------------------

def subscribe(tn, msg_type, topic, qos=KEEP_ALL):
    """Subscribe; return the list that (receive time on the steady clock [s], msg) go to, and
    the subscription."""
    received = []

    def callback(msg):
        now = time.monotonic()
        with tn.lock:
            received.append((now, msg))
    return received, tn.node.create_subscription(msg_type, topic, callback, qos)


def record(tn, msg_type, topic, qos=KEEP_ALL):
    """Subscribe; return the list that (receive time [s], msg) go to."""
    return subscribe(tn, msg_type, topic, qos)[0]


def snapshot(tn, received):
    with tn.lock:
        return list(received)


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def set_stamp(msg, nanoseconds: int):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return msg


def statuses(tn, diagnostics, node):
    """(receive time, level, message, values) of every /diagnostics status of ``node``
    (its fully qualified name, e.g. ``/left_hip/sea_control_node``)."""
    out = []
    for rx, msg in snapshot(tn, diagnostics):
        for status in msg.status:
            if status.name.split(':')[0] == node:
                out.append((rx, status.level, status.message,
                            {kv.key: kv.value for kv in status.values}))
    return out


def publish_reference(tn, topic, position):
    """Publish a reference that applies at once (stamp 0) once the controller subscribes."""
    publisher = tn.node.create_publisher(ImpedanceReference, topic, io.REFERENCE_QOS)
    wait_for(lambda: publisher.get_subscription_count() > 0, 30.0,
             f'the controller to subscribe to {topic}')
    publisher.publish(ImpedanceReference(position=[position]))
    return publisher


def assert_clean_exit(code, process):
    assert code == 0, process.output()
    assert 'Traceback' not in process.output(), process.output()


# -- 1. a simulator that dies --------------------------------------------------------------------

# The external torque keeps the command away from zero at rest: the impedance holds the output
# at theta_ref + tau_ext/Kpi with a spring torque of -tau_ext, about -tau_ext/(N kt) = -0.17 A.
EXTERNAL = ['-p', 'environment.torque_profile:=step', '-p', 'environment.torque_amplitude:=1.0']
REFERENCE = 0.05                   # [rad]
EQUILIBRIUM = REFERENCE + 1.0 / KPI
# Scheduling margin on the sensor timeout. The watchdog runs every sensor_timeout/5 and trips
# at its second stale run after 0.6 sensor_timeout, so the zero leaves the controller within
# sensor_timeout of the last valid sample on its own clock. On top of that, measured here from
# the test's clock: the two deliveries' latencies (under 5 ms) and a late timer or a late
# receive on a 2-core machine that runs three rclpy processes flat out (tens of ms). Half the
# timeout covers that; a watchdog that waits for a second timeout, or never trips, fails.
WATCHDOG_MARGIN = 0.5 * SENSOR_TIMEOUT_DEFAULT


def test_dead_simulator_gives_zero_current_and_a_new_one_resumes_control(tmp_path):
    timeout = SENSOR_TIMEOUT_DEFAULT
    sim_args = ['-p', 'wait_for_subscribers:=2', '-p', 'diagnostics_period:=0.1', *EXTERNAL]
    with client_node() as tn, controller_process(
            tmp_path, 'controller', '-p', f'sensor_timeout:={timeout}',
            '-p', 'diagnostics_period:=0.1') as controller:
        # Keep-last readers: at the lockstep rate a keep-all reader in this Python node can
        # fall seconds behind on a busy machine, and its receive times are what is measured
        # here. The last 20 of each are all the checks need (after the kill, commands come
        # every 20 ms at most).
        recent = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
        commands = record(tn, MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND, recent)
        states = record(tn, JointState, io.JOINT_STATES, recent)
        diagnostics = record(tn, DiagnosticArray, io.DIAGNOSTICS)
        publish_reference(tn, io.IMPEDANCE_REFERENCE, REFERENCE)

        def sim_time():
            with tn.lock:
                return stamp_ns(states[-1][1]) * 1e-9 if states else 0.0

        with sim_process(tmp_path, 'sim1', *sim_args) as sim1:
            wait_for(lambda: sim_time() >= 0.5, 120.0, 'sim time 0.5 s')
            sim1.kill()
        killed = time.monotonic()
        wall_offset = time.time() - killed      # the watchdog's stamps are wall-clock time

        def zero_after_kill():
            cmds = snapshot(tn, commands)
            nonzero = [n for n, (_, c) in enumerate(cmds) if c.current[0] != 0.0]
            return nonzero and any(c.current[0] == 0.0 for _, c in cmds[nonzero[-1]:])
        wait_for(zero_after_kill, 5.0, 'zero current after the simulator died')
        wait_for(lambda: any(rx > killed and level == ERROR and values['watchdog'] == 'tripped'
                             for rx, level, _, values in statuses(tn, diagnostics,
                                                                  '/sea_control_node')),
                 5.0, 'the controller to report the watchdog tripped')

        restarted = time.monotonic()
        with sim_process(tmp_path, 'sim2', *sim_args) as sim2:
            def new_states():
                return [(rx, m) for rx, m in snapshot(tn, states) if rx > restarted]
            wait_for(lambda: new_states() and stamp_ns(new_states()[-1][1]) * 1e-9 >= 0.6,
                     120.0, 'sim time 0.6 s of the new simulator')
            wait_for(lambda: any(rx > restarted and level in (OK, WARN)
                                 and values['watchdog'] == 'ok'
                                 for rx, level, _, values in statuses(tn, diagnostics,
                                                                      '/sea_control_node')),
                     5.0, 'the controller to report OK or WARN again')
            stopping = time.monotonic()
            sim2_code = sim2.stop()
        code = controller.stop()
    assert_clean_exit(code, controller)
    assert_clean_exit(sim2_code, sim2)

    cmds = snapshot(tn, commands)
    # Commands of the new run: stamped with its sim time (from 0), after the restart.
    new_run = [n for n, (rx, c) in enumerate(cmds) if rx > restarted and stamp_ns(c) < WALL_CLOCK]
    assert new_run, 'no command answered the new simulator'
    first_new = new_run[0]
    before = cmds[:first_new]
    last_nonzero = max(n for n, (_, c) in enumerate(before) if c.current[0] != 0.0)
    dead = before[last_nonzero + 1:]
    # The simulator was running with a nonzero command when it died...
    assert abs(before[last_nonzero][1].current[0]) > 0.05
    # ...zero current came within the sensor timeout of the last measurement...
    assert dead, 'no zero-current command after the simulator died'
    latency = dead[0][0] - before[last_nonzero][0]
    published = stamp_ns(dead[0][1]) * 1e-9 - wall_offset   # on the test's steady clock
    assert latency <= timeout + WATCHDOG_MARGIN, (
        f'zero current {latency:.3f} s after the last nonzero command (sent by the controller '
        f'{published - before[last_nonzero][0]:.3f} s after it, {published - killed:.3f} s '
        'after the kill)')
    # ...and nothing but zero while the simulator was dead (about a second: a process start).
    assert all(c.current[0] == 0.0 for _, c in dead)
    assert dead[-1][0] - dead[0][0] > 0.3
    # The controller reported it: ERROR, watchdog tripped, one more sensor timeout. (Before:
    # usually none, but on a loaded machine a lockstep step can take longer than the timeout.)
    earlier = [s for s in statuses(tn, diagnostics, '/sea_control_node') if s[0] < killed]
    report = [s for s in statuses(tn, diagnostics, '/sea_control_node')
              if killed < s[0] < restarted and s[1] == ERROR]
    assert report and report[-1][3]['watchdog'] == 'tripped'
    assert (int(report[-1][3]['sensor_timeouts'])
            == int(earlier[-1][3]['sensor_timeouts']) + 1)

    # The new simulator: its step 0 answered first (again if it re-sent it before our answer
    # got through), then its steps in order, with nonzero current again. (The answers to a
    # re-sent step 0 may be zero: when the handshake outlasts sensor_timeout the watchdog
    # trips again, and a re-sent sample never brings an old command back.)
    new_run_cmds = [c for _, c in cmds[first_new:] if stamp_ns(c) < WALL_CLOCK]
    new_stamps = [stamp_ns(c) for c in new_run_cmds]
    repeats = new_stamps.count(0)
    assert new_stamps[:repeats] == [0] * repeats and repeats >= 1
    # (a sample whose second half came late is answered again: equal stamps, never older)
    assert np.all(np.diff(new_stamps[repeats - 1:]) >= 0)
    assert all(c.current[0] != 0.0 for c in new_run_cmds[repeats:])
    assert new_stamps[-1] >= 0.6e9
    # ...and the output settles on the impedance's equilibrium again, from rest at 0.
    new = [m for rx, m in snapshot(tn, states) if rx > restarted]
    assert stamp_ns(new[0]) < 0.1e9
    settled = [m.position[0] for m in new if stamp_ns(m) >= 0.5e9]
    assert len(settled) >= 20
    assert max(abs(p - EQUILIBRIUM) for p in settled) < 0.02 * REFERENCE, settled[-5:]
    after = [s for s in statuses(tn, diagnostics, '/sea_control_node')
             if restarted < s[0] < stopping]
    assert after[-1][1] in (OK, WARN) and after[-1][3]['watchdog'] == 'ok'


# -- 2. NaN and inf measurements -----------------------------------------------------------------

NAN_TIMEOUT = 0.2          # [s] sensor_timeout of the NaN test
NAN_RATE = 300.0           # [Hz] samples the test publishes
PERSISTENT = range(200, 320)   # 0.4 s of NaN torque: longer than the timeout


def _nan_plan():
    """(position, velocity, torque) of each sample the test sends, with invalid values."""
    plan = []
    for k in range(380):
        t = k / NAN_RATE
        w = 2.0 * math.pi * 1.5
        # a position step at k = 150 asks for far more than the current limit
        position = 0.02 * math.sin(w * t) + (0.03 if k >= 150 else 0.0)
        velocity = 0.02 * w * math.cos(w * t)
        torque = 2.0 * math.cos(w * t) - 0.5
        plan.append([position, velocity, torque])
    for k in (40, 80, 81, 82, 83, 84):
        plan[k][2] = math.nan                  # a lost torque sample; a burst of them
    plan[60][2] = math.inf
    plan[100][0] = math.nan                    # a bad encoder reading
    plan[110][1] = math.nan                    # and a bad velocity
    plan[120][0], plan[120][2] = -math.inf, math.nan   # both at once
    for k in PERSISTENT:
        plan[k][2] = math.nan
    return plan


def _valid(sample):
    return all(math.isfinite(x) for x in sample)


def _invalid_messages(plan):
    joint = sum(not (math.isfinite(p) and math.isfinite(v)) for p, v, _ in plan)
    return joint + sum(not math.isfinite(tau) for _, _, tau in plan)


def _replay(plan, got, tripped):
    """The commands the controller must give, from sea_core's controller.

    The controller is primed (a new DobImpedanceController) on the first valid sample after a
    fault; a NaN or inf is replaced by the last valid value (position and velocity together,
    as one joint state). Faults: the watchdog (``tripped``: the samples a watchdog zero came
    before, seen in the command stream) and invalid samples past sensor_timeout (the invalid
    samples the node answered with 0 A; the test checks their timing separately). In a fault
    an invalid sample gets 0 A and does not step the controller. Returns the commands, the
    position each tick used (None: no tick), and how many faults began.
    """
    config = controller_from_mapping(load_parameter_file(CONFIG, 'sea_control_node'))
    controller = None
    faulted = True                 # the warm-up ended in a watchdog trip
    held = (0.0, 0.0, 0.0)
    commands, used, faults = [], [], 0
    for k, sample in enumerate(plan):
        if k in tripped and not faulted:
            faulted, faults = True, faults + 1
        position, velocity, torque = sample
        if not _valid(sample) and (faulted or got[k] == 0.0):
            faults += not faulted
            faulted = True
            commands.append(0.0)
            used.append(None)
            continue
        joint_ok = math.isfinite(position) and math.isfinite(velocity)
        p, v = (position, velocity) if joint_ok else held[:2]
        tau = torque if math.isfinite(torque) else held[2]
        if _valid(sample):
            held = (p, v, tau)
        if faulted:
            controller = DobImpedanceController(config)
            controller.prime(p, tau, 0.0, 0.0)
            faulted = False
        commands.append(controller.step(p, tau, 0.0).current)
        used.append(p)
    return commands, used, faults


def test_nan_and_inf_measurements_never_reach_the_command(tmp_path):
    plan = _nan_plan()
    # pair_timeout 1 s: the two halves of a sample always pair, even when the test node is
    # descheduled between its two publishes (each sample is answered before the next is sent,
    # so no newer sample can end the wait early); the replay pairs them too.
    with client_node() as tn, controller_process(
            tmp_path, 'controller', '-p', f'sensor_timeout:={NAN_TIMEOUT}',
            '-p', 'pair_timeout:=1.0', '-p', 'diagnostics_period:=0.1') as controller:
        commands = record(tn, MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND)
        states = record(tn, ControllerState, io.CONTROLLER_STATE)
        diagnostics = record(tn, DiagnosticArray, io.DIAGNOSTICS)
        joint_pub = tn.node.create_publisher(JointState, io.JOINT_STATES, io.LOOP_QOS)
        torque_pub = tn.node.create_publisher(JointTorque, io.SPRING_TORQUE, io.LOOP_QOS)

        def send(stamp, position, velocity, torque):
            joint_pub.publish(set_stamp(JointState(
                name=['sea_joint'], position=[position], velocity=[velocity], effort=[torque]),
                stamp))
            torque_pub.publish(set_stamp(JointTorque(name=['sea_joint'], torque=[torque]),
                                         stamp))

        def answers(stamp, received):
            return [m for _, m in snapshot(tn, received) if stamp_ns(m) == stamp]

        # Warm-up (stamps from 1 s): valid samples until one comes back in a controller state
        # with both its position and its torque, i.e. every path between test and controller
        # is matched both ways (a sample sent before that may be lost, or ticked with one half).
        deadline = time.monotonic() + 30.0
        stamp = 1_000_000_000
        while True:
            stamp += 1_000_000
            value = (stamp - 1_000_000_000) * 1e-9
            send(stamp, value, 0.0, 10.0 * value)
            try:
                wait_for(lambda: [s for s in answers(stamp, states)
                                  if list(s.position) == [value]
                                  and list(s.spring_torque) == [10.0 * value]]
                         and answers(stamp, commands), 0.05, 'warm-up')
                break
            except AssertionError:
                assert time.monotonic() < deadline, 'the controller never answered a sample'
        # Then silence for longer than the timeout: the watchdog trips, so the controller
        # primes a fresh DobImpedanceController on the first sample below, as the replay does.
        quiet = time.monotonic()
        wait_for(lambda: any(rx > quiet and level == ERROR and values['watchdog'] == 'tripped'
                             for rx, level, _, values in
                             statuses(tn, diagnostics, '/sea_control_node')),
                 5.0, 'the watchdog to trip after the warm-up')
        warm_up = statuses(tn, diagnostics, '/sea_control_node')[-1][3]
        wait_for(lambda: any(stamp_ns(m) > WALL_CLOCK for _, m in snapshot(tn, commands)),
                 5.0, "the watchdog's zero")

        # The run: stamps from 10 s, NAN_RATE samples a second, each answered before the next.
        base = 10_000_000_000
        step_ns = round(1e9 / NAN_RATE)
        sent = []
        start = time.monotonic()
        for k, (position, velocity, torque) in enumerate(plan):
            delay = start + k / NAN_RATE - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)        # pacing at NAN_RATE, not waiting for a condition
            sent.append(time.monotonic())
            send(base + k * step_ns, position, velocity, torque)
            wait_for(lambda: answers(base + k * step_ns, commands), 5.0, f'the answer to {k}')
        done = time.monotonic()
        wait_for(lambda: [s for s in statuses(tn, diagnostics, '/sea_control_node')
                          if s[0] > done], 5.0, '/diagnostics after the run')
        report = [s for s in statuses(tn, diagnostics, '/sea_control_node') if s[0] > done][0]
        code = controller.stop()
    assert_clean_exit(code, controller)

    # The commands in the order they came (one writer: the order they were sent in): the
    # first answer to each sample, and where the watchdog's zeros (wall-clock stamps) fell.
    stream = snapshot(tn, commands)
    assert all(len(m.current) == 1 and math.isfinite(m.current[0])
               and abs(m.current[0]) <= CURRENT_LIMIT for _, m in stream)
    first = {}
    for n, (rx, m) in enumerate(stream):
        k, rest = divmod(stamp_ns(m) - base, step_ns)
        if rest == 0 and 0 <= k < len(plan) and k not in first:
            first[k] = n
    assert sorted(first) == list(range(len(plan)))
    got = [stream[first[k]][1].current[0] for k in range(len(plan))]
    answered = [stream[first[k]][0] for k in range(len(plan))]
    watchdog = [n for n, (_, m) in enumerate(stream) if stamp_ns(m) > WALL_CLOCK]
    assert all(stream[n][1].current[0] == 0.0 for n in watchdog)
    tripped = {k for k in range(len(plan))
               if any((first[k - 1] if k else -1) < n < first[k] for n in watchdog)}
    assert 0 in tripped and all(_valid(plan[k]) or got[k] == 0.0 for k in tripped)

    # Every command is what holding the last valid value gives, sample by sample.
    expected, used, faults = _replay(plan, got, tripped)
    for k, (a, b) in enumerate(zip(got, expected)):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12), (k, plan[k], a, b, sorted(tripped))
    assert any(abs(g) == CURRENT_LIMIT for g in got)    # the limit was needed (the step)

    # An invalid sample gets 0 A only once sensor_timeout has passed since the last valid one
    # (or after a watchdog trip), and is held until then. The controller's receive time of a
    # sample lies between its sending and its answer, on the same steady clock as the test's.
    for k, sample in enumerate(plan):
        if _valid(sample):
            continue
        last = max(j for j in range(k) if _valid(plan[j]))
        if got[k] != 0.0:
            assert sent[k] - answered[last] < NAN_TIMEOUT, f'{k} held past the timeout'
        elif not any(last < j <= k for j in tripped):
            assert answered[k] - sent[last] > NAN_TIMEOUT, f'{k} zeroed within the timeout'
    # The persistent NaN: held first, then zero until valid samples return.
    zero = [k for k in PERSISTENT if got[k] == 0.0]
    assert zero and zero == list(range(zero[0], PERSISTENT[-1] + 1))
    assert zero[0] > PERSISTENT[0] or PERSISTENT[0] in tripped
    assert got[PERSISTENT[-1] + 1] != 0.0                 # control resumed

    # controller_state: one per tick that stepped, every field finite, the held position used.
    ticked = {}
    for _, m in snapshot(tn, states):
        k, rest = divmod(stamp_ns(m) - base, step_ns)
        if rest == 0 and 0 <= k < len(plan):
            ticked.setdefault(k, m)
    assert sorted(ticked) == [k for k in range(len(plan)) if used[k] is not None]
    fields = ('reference_position', 'reference_velocity', 'position', 'velocity',
              'spring_torque', 'position_error', 'impedance_torque', 'disturbance_estimate',
              'torque_command', 'current_command', 'current_unlimited', 'kpi', 'kdi')
    for _, state in snapshot(tn, states):
        assert all(len(getattr(state, f)) == 1 and math.isfinite(getattr(state, f)[0])
                   for f in fields), state
    for k, state in ticked.items():
        assert state.position[0] == used[k] and state.current_command[0] == got[k], k
    assert any(abs(s.current_unlimited[0]) > CURRENT_LIMIT for s in ticked.values())

    # /diagnostics counted every invalid message, no unpaired sample (as the replay assumes;
    # the warm-up may have had some), and every fault: the warm-up's and the run's.
    rx, level, _, values = report
    assert values['invalid_samples'] == str(_invalid_messages(plan))
    assert values['late_samples'] == warm_up['late_samples']
    after = level == ERROR               # the watchdog tripped again after the last sample
    assert not after or rx - answered[-1] > 0.6 * NAN_TIMEOUT
    assert values['sensor_timeouts'] == str(int(warm_up['sensor_timeouts']) + faults + after)
    assert (level, values['watchdog']) in ((WARN, 'ok'), (ERROR, 'tripped'))


# -- 3. two actuators side by side ---------------------------------------------------------------

def test_namespaces_keep_two_actuators_apart(tmp_path):
    sides = {'/left_hip': (0.05, 100.0), '/right_hip': (-0.03, 200.0)}   # reference, Kpi
    duration = 0.6
    with client_node() as tn, \
            controller_process(tmp_path, 'left_controller', '-r', '__ns:=/left_hip') as left, \
            controller_process(tmp_path, 'right_controller', '-r', '__ns:=/right_hip',
                               '-p', 'Kpi:=200.0') as right:
        states = {ns: record(tn, JointState, f'{ns}/joint_states') for ns in sides}
        for ns, (reference, _) in sides.items():
            publish_reference(tn, f'{ns}/impedance_reference', reference)
        gains = {ns: Parameters(tn, f'{ns}/sea_control_node').get('Kpi') for ns in sides}
        services = {name for name, _ in tn.node.get_service_names_and_types()}
        sim_args = ['-p', f'duration:={duration}', '-p', 'wait_for_subscribers:=2']
        with sim_process(tmp_path, 'left_sim', '-r', '__ns:=/left_hip', *sim_args) as left_sim, \
                sim_process(tmp_path, 'right_sim', '-r', '__ns:=/right_hip',
                            *sim_args) as right_sim:
            sim_codes = [left_sim.wait(timeout=300.0), right_sim.wait(timeout=300.0)]
        steps = int(round(duration / PERIOD))
        last = round((steps - 1) * PERIOD * 1e9)
        for ns in sides:
            wait_for(lambda: any(stamp_ns(m) == last for _, m in snapshot(tn, states[ns])),
                     10.0, f'the last joint state of {ns}')
        codes = [left.stop(), right.stop()]
    for code, process in zip(sim_codes + codes, (left_sim, right_sim, left, right)):
        assert_clean_exit(code, process)

    assert gains == {'/left_hip': [100.0], '/right_hip': [200.0]}
    for ns in sides:
        assert f'{ns}/sea_control_node/set_parameters' in services
    assert '/sea_control_node/set_parameters' not in services
    for (ns, (reference, _)), sim in zip(sides.items(), (left_sim, right_sim)):
        # Each simulator took all its steps, each once and in order.
        assert f'{duration:g} s simulated in {steps} steps' in sim.output()
        messages = [m for _, m in snapshot(tn, states[ns])]
        repeats = [stamp_ns(m) for m in messages].count(0)   # step 0 until it was answered
        time_s = np.array([stamp_ns(m) * 1e-9 for m in messages[repeats - 1:]])
        position = np.array([m.position[0] for m in messages[repeats - 1:]])
        assert np.all(np.diff(time_s) > 0) and len(time_s) > 0.9 * steps
        # ...and the output settled on this side's own reference.
        settled = position[time_s >= duration - 0.1]
        assert settled.size > 0.09 / PERIOD
        assert np.max(np.abs(settled - reference)) < 0.02 * abs(reference), (ns, settled[-3:])


# -- 4. realtime mode ----------------------------------------------------------------------------

def test_realtime_mode_tracks_and_ctrl_c_ends_with_zero_current(tmp_path):
    rate = 1000.0
    # sensor_timeout 5 s: no watchdog zero during the test, so a last zero can only be stop()'s.
    # The external torque starts at 1.5 s (the simulator steps from its start, with or without
    # a controller): it holds the command away from zero while the controller holds the output.
    with client_node() as tn, controller_process(
            tmp_path, 'controller', '-p', f'control_rate_hz:={rate}', '-p', 'sensor_timeout:=5.0',
            '-p', 'diagnostics_period:=0.25') as controller:
        states, states_sub = subscribe(tn, JointState, io.JOINT_STATES,
                                       QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE))
        diagnostics = record(tn, DiagnosticArray, io.DIAGNOSTICS)
        publish_reference(tn, io.IMPEDANCE_REFERENCE, REFERENCE)
        with sim_process(tmp_path, 'sim', '-p', 'time_mode:=realtime', '-p', f'rate_hz:={rate}',
                         '-p', 'diagnostics_period:=0.25', *EXTERNAL,
                         '-p', 'environment.torque_start:=1.5') as sim:
            def sim_reports(after=0.0):
                return [values for rx, _, _, values in
                        statuses(tn, diagnostics, '/sea_plant_sim_node') if rx > after]

            def settled():
                reports = sim_reports()
                recent = [m.position[0] for _, m in snapshot(tn, states)[-20:]]
                return (reports and float(reports[-1]['sim_time']) > 2.5 and len(recent) == 20
                        and max(abs(p - EQUILIBRIUM) for p in recent) < 0.02 * REFERENCE)
            wait_for(settled, 60.0, 'the output to settle at the equilibrium')
            # The rate, measured without the test node taking 1 kHz of joint states itself.
            tn.node.destroy_subscription(states_sub)
            quiet = time.monotonic() + 0.3           # a report's window starts before it
            wait_for(lambda: len(sim_reports(quiet)) >= 4, 10.0, 'four reports of the simulator')
            reports = sim_reports(quiet)
            controller_rates = [float(values['loop_rate_hz']) for rx, _, _, values in
                                statuses(tn, diagnostics, '/sea_control_node') if rx > quiet]
            reactions = [[float(values[f'reaction_time_{p}_us']) for p in
                          ('p50', 'p99', 'p999', 'max')] for rx, _, _, values in
                         statuses(tn, diagnostics, '/sea_control_node') if rx > quiet]
            # The commands, from a subscription that has got some (so the controller has
            # matched it), then Ctrl-C in the terminal that runs both: SIGINT to each at once.
            commands = record(tn, MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND)
            wait_for(lambda: len(snapshot(tn, commands)) >= 50, 10.0, '50 commands')
            for process in (sim, controller):
                process.process.send_signal(signal.SIGINT)
            sim_code, code = sim.wait(15.0), controller.wait(15.0)
            wait_for(lambda: snapshot(tn, commands)[-1][1].current[0] == 0.0, 5.0,
                     'the last command to be zero current')
    assert_clean_exit(sim_code, sim)
    assert_clean_exit(code, controller)

    cmds = [m.current[0] for _, m in snapshot(tn, commands)]
    assert cmds[-1] == 0.0
    assert all(c != 0.0 for c in cmds[-50:-1])     # so the zero is stop()'s
    assert all(math.isfinite(c) and abs(c) <= CURRENT_LIMIT for c in cmds)
    # The simulator counts late commands and steps at its rate: the median of four reports
    # (1 s) between 60 % and 105 % of 1 kHz. It cannot step faster than its timer; slower, it
    # can: rcl skips a timer period that is missed altogether, and the simulator and the
    # controller each need about half a core at 1 kHz here. Measured on the 2-core machine:
    # medians of 810-960 steps/s at a load average of about 3 (this test's own processes),
    # down to 600-700 while two other test runs shared the machine (load 5-9).
    assert all(int(r['late_commands']) >= 0 and r['time_mode'] == 'realtime' for r in reports)
    late = [int(r['late_commands']) for r in reports]
    assert late == sorted(late)
    rates = [float(r['steps_per_second']) for r in reports]
    assert 0.6 * rate < float(np.median(rates)) < 1.05 * rate, rates
    # The controller ticks once per step it gets: it kept up (the EventsExecutor once starved
    # its subscriptions here until it stopped ticking altogether).
    assert controller_rates and float(np.median(controller_rates)) > 0.5 * rate, controller_rates
    # ...and reports its reaction time (sample taken -> command published) per report.
    assert all(0.0 < r[0] <= r[1] <= r[2] <= r[3] for r in reactions), reactions


# -- 5. a dead controller in lockstep ------------------------------------------------------------

def _dead_controller_run(tmp_path, attempt, command_timeout, duration, kill_at):
    """One lockstep run whose controller is killed once step ``kill_at`` is seen."""
    with client_node() as tn, controller_process(tmp_path, f'controller_{attempt}') as controller:
        killed = threading.Event()
        states = []

        def on_state(msg):
            now = time.monotonic()
            with tn.lock:
                states.append((now, msg))
            if stamp_ns(msg) >= kill_at * round(PERIOD * 1e9) and not killed.is_set():
                # Here, not in the test's thread: at once, before many more steps are taken.
                os.kill(controller.process.pid, signal.SIGKILL)
                killed.time = now
                killed.set()
        tn.node.create_subscription(JointState, io.JOINT_STATES, on_state, KEEP_ALL)
        diagnostics = record(tn, DiagnosticArray, io.DIAGNOSTICS)
        with sim_process(tmp_path, f'sim_{attempt}', '-p', f'command_timeout:={command_timeout}',
                         '-p', f'duration:={duration}', '-p', 'wait_for_subscribers:=2',
                         '-p', 'diagnostics_period:=0.25') as sim:
            assert killed.wait(60.0), 'the controller never answered'
            controller.kill()
            sim_code = sim.wait(timeout=60.0)
        ended = time.monotonic()
    return tn, controller, sim, sim_code, states, diagnostics, killed, ended


def test_lockstep_simulator_outlives_a_dead_controller(tmp_path):
    command_timeout = 0.05
    steps = 120
    duration = steps * PERIOD
    kill_at = 3                       # the controller dies once it has answered steps 0..2
    # The kill comes from this test's subscription: when that lags behind the simulator by
    # the whole run (120 steps take about 80 ms), the controller answers every step before
    # it dies and there is nothing to test. Such a run is tried again (at most three times).
    for attempt in range(3):
        tn, controller, sim, sim_code, states, diagnostics, killed, ended = \
            _dead_controller_run(tmp_path, attempt, command_timeout, duration, kill_at)
        late = [rx for rx, _ in snapshot(tn, states) if rx > killed.time + 2.0 * command_timeout]
        if len(late) > 30:
            break
    assert_clean_exit(sim_code, sim)

    received = snapshot(tn, states)
    stamps = [stamp_ns(m) for _, m in received]
    repeats = stamps.count(0)         # step 0 is re-sent until the controller answers it
    assert stamps[repeats - 1:] == [round(k * PERIOD * 1e9) for k in range(steps)]
    # Well after the kill only the timeout steps it: 1/command_timeout steps a second. The
    # median interval says so even when the machine stalls a process now and then (after a
    # stall the simulator catches up at twice the rate, so the mean drops by less).
    dead = [rx for rx, _ in received if rx > killed.time + 2.0 * command_timeout][5:]
    assert len(dead) > 30, f'the controller answered {steps - len(dead)} steps'
    intervals = np.diff(dead)
    assert 0.9 * command_timeout < np.median(intervals) < 1.1 * command_timeout, intervals
    rate = (len(dead) - 1) / (dead[-1] - dead[0])
    assert 0.5 / command_timeout < rate < 1.05 / command_timeout, (rate, intervals)
    assert ended - dead[-1] < 5.0                          # it ended by itself, right after
    # /diagnostics: steps and late commands grow, and every step after the kill was late
    # (one state received before a report may have been published after it: other topic).
    reports = [(rx, values) for rx, _, _, values in statuses(tn, diagnostics,
                                                             '/sea_plant_sim_node')
               if rx > killed.time + 2.0 * command_timeout]
    assert len(reports) >= 3
    steps_reported = [int(r['steps']) for _, r in reports]
    late = [int(r['late_commands']) for _, r in reports]
    assert steps_reported == sorted(steps_reported) and steps_reported[-1] > steps_reported[0]
    assert late == sorted(late) and late[-1] > late[0]
    for rx, r in reports:
        assert int(r['late_commands']) >= sum(t < rx for t in dead) - 1


# -- 6. bad startup parameters -------------------------------------------------------------------

@pytest.mark.parametrize('override, message', [
    ('time_mode:=fast', "time_mode = 'fast' must be one of 'lockstep', 'realtime'"),
    ('plant.k:=-1.0', 'plant.k = -1.0 is out of range [10, 1e+06] N*m/rad'),
], ids=['time_mode', 'plant.k'])
def test_simulator_refuses_bad_startup_parameters(tmp_path, override, message):
    with sim_process(tmp_path, 'sim', '-p', override) as bad:
        code = bad.wait(timeout=60.0)
    assert code == 2
    with open(bad.stderr_path, encoding='utf-8') as stderr:
        lines = [line for line in stderr.read().splitlines() if line.strip()]
    assert lines == [f'sea_plant_sim_node: error: {message}']
