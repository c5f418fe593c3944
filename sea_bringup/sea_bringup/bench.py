"""sea_bench: the stack's speed on this machine, as numbers (a benchmark, not a test).

- the controller's compute time per tick (sea_core, median and p99) and the simulated
  actuator's per step;
- closed-loop steps per second in lockstep at 5 kHz between the two processes, with each
  executor the nodes can spin on;
- the share of late commands in realtime mode at 1 kHz and at 5 kHz over 30 s;
- the analyser's speed: messages per second of ``sea_analysis.analyze.analyse`` (the reading
  part alone, and the whole analysis) over a bag of 60 s of sim time at 5 kHz. The bag is
  synthesized offline, not recorded (a recorded run that long takes some 15 min in lockstep):
  the ROS-free closed loop (``SimulatedActuator`` + ``DobImpedanceController``, a few
  reference steps) fills the messages as the two nodes fill them, ``rclpy`` serializes them
  and the recorder's own writer (``sea_bag.writer.BagWriter``) writes the bag, with the
  schemas, the channels' QoS metadata and the times ``sea_record`` gives them;
- the recorder's lost messages (goal: none), ``sea_record`` beside the nodes: in lockstep at
  5 kHz over 10 s of sim time, the distinct per-step stamps of each topic in the bag against
  the steps the simulator took; in realtime at 1 kHz over 30 s, the stamps in the bag against
  the simulator's own step counts (window by window between its ``/diagnostics`` reports)
  and the controller's tick count; with the recorder's own received / written / lost in
  transport counts from its final report.

- no input stops the loop (``fuzz``): >= 10,000 parameter sets through the parameter
  services of both nodes and >= 100,000 odd messages at them (sea_bringup.fuzz, the
  campaigns of test_fuzz.py at length), with the violations counted;
- faults (``faults``): kill -9 of the controller and of the simulator at random moments of
  a realtime run at 1 kHz, the time to zero current, and whether control resumes after a
  restart.

``--sections`` picks some of them; the durations and counts are options; ``--json`` writes
the numbers (realtime late fractions, the controller's reaction time at 1 kHz, fuzz, faults).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import signal
import struct
import sys
import tempfile
import time

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Header

from sea_core.actuator import (EnvironmentConfig, NonIdealities, SimulatedActuator,
                               environment_from_mapping, nonidealities_from_mapping)
from sea_core.controller import DobImpedanceController
from sea_core.params import (CONTROLLER_TABLE, ControllerConfig, PlantParameters,
                             controller_from_mapping, load_parameter_file, plant_from_mapping)
from sea_msgs.msg import ControllerState, ImpedanceReference, MotorCurrentCommand
from sea_ros_common import interfaces as io

from sea_plant_sim_node.node import NODE_TABLE as SIM_NODE_TABLE, step_messages

from .client import wait_for
from .processes import NodeProcess
from .session import LockstepSession, wait_recorder_subscribed

__all__ = ['main']

#: [s] The simulator's amplifier watchdog, its default.
COMMAND_WATCHDOG = next(s.default for s in SIM_NODE_TABLE if s.name == 'command_watchdog')


def _percentiles(samples_ns) -> str:
    samples = np.asarray(samples_ns) / 1000.0
    return f'median {np.median(samples):6.2f} us, p99 {np.percentile(samples, 99):6.2f} us'


def compute_times(ticks: int = 50000) -> list[str]:
    """Per-call times of the controller tick and the actuator step, in-process."""
    ctrl = DobImpedanceController(ControllerConfig())
    times = np.empty(ticks, dtype=np.int64)
    clock = time.perf_counter_ns
    for n in range(ticks):
        theta = 0.05 * np.sin(n * 1e-3)
        start = clock()
        ctrl.step(theta, 1.0 + theta, 0.05)
        times[n] = clock() - start
    lines = [f'controller tick (sea_core, DOB on):        {_percentiles(times)}']
    for name, nonideal, env in [
            ('ideal', NonIdealities(), EnvironmentConfig()),
            ('friction, noise, hand', NonIdealities(motor_coulomb=0.01, output_coulomb=1.0,
                                                    torque_noise_std=0.05),
             EnvironmentConfig(hand_enabled=True))]:
        actuator = SimulatedActuator(PlantParameters(), 2e-4, 10, nonideal=nonideal,
                                     environment=env)
        for n in range(ticks // 5):
            start = clock()
            actuator.step(0.1)
            actuator.measurement()
            times[n] = clock() - start
        lines.append(f'actuator step, 10 sub-steps ({name}):'.ljust(43)
                     + _percentiles(times[:ticks // 5]))
    return lines


def lockstep_rate(params_file: str, log_dir: str, executor: str, duration: float) -> str:
    """Steps per second of a lockstep run, as a third subscriber of joint_states sees it."""
    with LockstepSession(params_file, duration, log_dir, tag=f'lockstep_{executor}',
                         controller_args=['-p', f'executor:={executor}'],
                         sim_args=['-p', f'executor:={executor}']) as run:
        run.publish_reference(0.1, 0.05)
        run.start_simulator()
        run.wait_until(0.0, timeout=120.0)
        first = time.monotonic()
        codes = run.wait_done()
        last = time.monotonic()
        count = len(run.states)
    if codes != {'sim': 0, 'controller': 0}:
        raise RuntimeError(f'exit codes {codes}')
    return (f'lockstep 5 kHz, {executor:15s} {count / (last - first):7.0f} steps/s '
            f'({count} steps in {last - first:.1f} s)')


def realtime_late(params_file: str, log_dir: str, rate_hz: float,
                  duration: float) -> tuple[str, dict]:
    """Share of late commands of a realtime run, from the simulator's final diagnostics, and
    the controller's reaction times (its last report before the end)."""
    from .client import client_node
    final, last_report = {}, {}
    with client_node() as client:
        def on_diagnostics(msg):
            for status in msg.status:
                if 'sea_plant_sim_node' in status.name:
                    final.update({kv.key: kv.value for kv in status.values})
                elif 'sea_control_node' in status.name:
                    values = {kv.key: kv.value for kv in status.values}
                    if values.get('reaction_time_p50_us', '-') != '-':
                        last_report.update(values)
        client.node.create_subscription(DiagnosticArray, io.DIAGNOSTICS, on_diagnostics, 50)
        args = ['--params-file', params_file]
        with NodeProcess('sea_control_node', 'sea_control_node', args, log_dir,
                         tag=f'realtime_{rate_hz:g}_controller') as controller, \
                NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                            args + ['-p', 'time_mode:=realtime', '-p', f'rate_hz:={rate_hz}',
                                    '-p', f'duration:={duration}'], log_dir,
                            tag=f'realtime_{rate_hz:g}_sim') as sim:
            sim.wait(timeout=duration + 120.0)
            wait_for(lambda: final.get('steps') == str(int(round(duration * rate_hz))), 10.0,
                     'the simulator\'s final diagnostics')
            controller.stop()
    steps = int(final['steps'])
    late = int(final['late_commands'])
    reaction = {name: float(last_report[f'reaction_time_{name}_us'])
                for name in ('p50', 'p99', 'p999', 'max')} if last_report else None
    text = ('' if reaction is None else '; controller reaction (last report) ' +
            ', '.join(f'{name} {value:.0f} us' for name, value in reaction.items()))
    return (f'realtime {rate_hz:5.0f} Hz, {duration:g} s: {late:6d} late of {steps} steps '
            f'({100.0 * late / steps:.2f} %){text}',
            {'late_fraction': late / steps, 'reaction_time_us': reaction})


# -- the analyser's speed over a synthesized bag ---------------------------------------------

#: The recorder's topics that a lockstep step fills, as sea_record names them (no namespace).
GROUND_TRUTH_TOPIC = f'/sea_plant_sim_node/{io.GROUND_TRUTH[2:]}'
#: One message per step each (lockstep): the simulator's, then the controller's answer.
STEP_TOPICS = ('/clock', '/joint_states', '/spring_torque', '/external_torque',
               GROUND_TRUTH_TOPIC, '/motor_current_command', '/controller_state')
#: The simulator's own topics (one message per step in both time modes; no /clock in realtime).
SIM_TOPICS = ('/joint_states', '/spring_torque', '/external_torque', GROUND_TRUTH_TOPIC)
_INFINITE = 2 ** 63 - 1     # RMW_DURATION_INFINITE [ns]


def _offered(profile) -> dict:
    """A publisher's QoS as sea_record stores it: what the ROS graph reports for ``profile``
    (DDS does not announce history and depth: ``unknown`` and 0; unset durations infinite;
    the default liveliness ``automatic``), see ``sea_bag.bagformat.qos_dict``."""
    from sea_bag.bagformat import qos_dict
    offered = qos_dict(profile)
    offered.update(history='unknown', depth=0)
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        if offered[key] == {'sec': 0, 'nsec': 0}:
            offered[key] = {'sec': _INFINITE // 1_000_000_000, 'nsec': _INFINITE % 1_000_000_000}
    if offered['liveliness'] == 'system_default':
        offered['liveliness'] = 'automatic'
    return offered


def _time_msg(nanoseconds: int) -> Time:
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def analysis_references(duration: float) -> list[tuple[float, float]]:
    """``(at [s], position [rad])``: six 0.05 rad steps, one every duration/6 from 0.1 s."""
    positions = (0.05, 0.0, 0.05, 0.0, -0.05, 0.0)
    return [(round(0.1 + n * duration / 6.0, 4), p) for n, p in enumerate(positions)]


def synthesize_bag(folder: str, params_file: str, duration: float) -> dict:
    """Write the bag of a lockstep run of ``duration`` s as sea_record would have recorded it.

    The closed loop is the two nodes' without ROS: per step the simulator's measurement and
    ground truth (``SimulatedActuator``, the params file's ``sea_plant_sim_node`` section),
    the controller's tick on it (``DobImpedanceController``, primed at the first tick as the
    node primes it, references applied from their stamps), the current held over the step.
    Every message is filled field by field as ``sea_plant_sim_node`` and ``sea_control_node``
    fill theirs and serialized by ``rclpy.serialization.serialize_message``; the recorder's
    ``BagWriter`` writes them with the recorder's times (log time: the newest /clock, i.e. the
    step's time; publish time: the header stamp; sequence: per-topic count from 1), the
    schemas and type hashes of ``sea_bag.definitions`` and the offered QoS the graph reports.
    The references, published before the simulator starts, come first with log time 0 (the
    recorder holds what comes before the first /clock). Not in it: /rosout, /parameter_events,
    /diagnostics (a few messages per wall-clock second in a recorded run, well under 0.1 %).

    Returns ``{'messages', 'steps', 'seconds', 'bytes'}``.
    """
    from rclpy.serialization import serialize_message

    from sea_bag.definitions import message_definition, type_hash
    from sea_bag.writer import BagWriter

    started = time.perf_counter()
    sim_values = load_parameter_file(params_file, 'sea_plant_sim_node')
    controller_names = {spec.name for spec in CONTROLLER_TABLE}
    ctrl_values = {k: v for k, v in load_parameter_file(params_file, 'sea_control_node').items()
                   if k in controller_names or k.startswith('nominal.')}
    config = controller_from_mapping(ctrl_values)
    period = 1.0 / float(sim_values.get('rate_hz', 5000.0))
    joint = str(sim_values.get('joint_name', 'sea_joint'))
    actuator = SimulatedActuator(
        plant_from_mapping(sim_values), period, int(sim_values.get('substeps', 10)),
        nonideal=nonidealities_from_mapping(sim_values),
        environment=environment_from_mapping(sim_values), seed=int(sim_values.get('seed', 0)))
    controller = DobImpedanceController(config)
    steps = int(round(duration / period))

    topics = [  # in the order sea_record subscribes (the controller's first: they exist first)
        ('/impedance_reference', 'sea_msgs/msg/ImpedanceReference', io.REFERENCE_QOS),
        ('/motor_current_command', 'sea_msgs/msg/MotorCurrentCommand', io.LOOP_QOS),
        ('/controller_state', 'sea_msgs/msg/ControllerState', io.LOOP_QOS),
        ('/clock', 'rosgraph_msgs/msg/Clock', io.CLOCK_QOS),
        ('/spring_torque', 'sea_msgs/msg/SpringTorque', io.LOOP_QOS),
        ('/external_torque', 'geometry_msgs/msg/WrenchStamped', io.LOOP_QOS),
        (GROUND_TRUTH_TOPIC, 'sea_msgs/msg/PlantGroundTruth', io.LOOP_QOS),
        ('/joint_states', 'sensor_msgs/msg/JointState', io.LOOP_QOS),
    ]
    writer = BagWriter(folder)
    sequence = {}
    for name, type_name, qos in topics:
        writer.add_topic(name, message_definition(type_name), [_offered(qos)],
                         type_hash(type_name))
        sequence[name] = 0

    def write(topic, log_time, publish_time, msg):
        sequence[topic] += 1
        writer.write(topic, log_time, publish_time, serialize_message(msg), sequence[topic])

    references = []
    for at, position in analysis_references(duration):
        ns = int(round(at * 1e9))
        msg = ImpedanceReference(position=float(position), velocity=0.0, feedforward_torque=0.0)
        msg.header.stamp = _time_msg(ns)
        write('/impedance_reference', 0, ns, msg)
        references.append((ns, float(position), 0.0, 0.0))
    references.sort()
    reference = (0.0, 0.0, 0.0)
    primed = False
    try:
        for k in range(steps):
            # sea_plant_sim_node._publish_step
            ns = round(k * period * 1e9)
            stamp = _time_msg(ns)
            header = Header(stamp=stamp, frame_id=joint)
            write('/clock', ns, ns, ClockMsg(clock=stamp))
            joint_state, spring, external, truth = step_messages(actuator, header, joint)
            write('/joint_states', ns, ns, joint_state)
            write('/spring_torque', ns, ns, spring)
            write('/external_torque', ns, ns, external)
            write(GROUND_TRUTH_TOPIC, ns, ns, truth)
            sample = actuator.measurement()
            # sea_control_node._tick
            while references and references[0][0] <= ns:
                reference = references.pop(0)[1:]
            theta_ref, omega_ref, tau_ff = reference
            if not primed:
                controller.prime(sample.position, sample.spring_torque, theta_ref, tau_ff)
                primed = True
            out = controller.step(sample.position, sample.spring_torque, theta_ref, omega_ref,
                                  tau_ff)
            write('/motor_current_command', ns, ns, MotorCurrentCommand(
                header=Header(stamp=stamp, frame_id=joint), current=float(out.current)))
            write('/controller_state', ns, ns, ControllerState(
                header=Header(stamp=stamp, frame_id=joint), time_step=config.period,
                reference_position=theta_ref, reference_velocity=omega_ref,
                position=sample.position, velocity=sample.velocity,
                spring_torque=sample.spring_torque, position_error=out.position_error,
                impedance_torque=out.impedance_torque,
                disturbance_estimate=out.disturbance_estimate,
                torque_command=out.torque_command, current_command=out.current,
                current_unlimited=out.current_unlimited, saturated=out.saturated,
                dob_enabled=out.dob_enabled, kpi=config.Kpi, kdi=config.Kdi))
            # sea_plant_sim_node._advance: the command held over the step
            actuator.step(out.current)
    finally:
        writer.close()
    size = sum(os.path.getsize(os.path.join(folder, name)) for name in os.listdir(folder))
    return {'messages': writer.message_count, 'steps': steps,
            'seconds': time.perf_counter() - started, 'bytes': size}


def analysis_speed(params_file: str, work_dir: str, duration: float) -> list[str]:
    """Messages per second of sea_analysis over a synthesized bag of ``duration`` s at 5 kHz."""
    # Laid out as sea_experiment lays out a run: <name>_<date>_<time>/bag.
    folder = os.path.join(work_dir, 'bench_20000101_000000', 'bag')
    os.makedirs(os.path.dirname(folder))
    bag = synthesize_bag(folder, params_file, duration)
    # (python-control, scipy and matplotlib, which analyse() imports after the reading, are
    # loaded already: sea_core imports them.)
    from sea_analysis.analyze import analyse
    started = time.perf_counter()
    summary = analyse(folder)
    seconds = time.perf_counter() - started
    reading = summary['reading']
    count = reading['messages_in_bag']
    segments = summary['segments']
    rises = ', '.join(f'{s["rise_time_s"] * 1e3:.1f}' if s.get('rise_time_s') else '-'
                      for s in segments)
    return [
        f'analysis of a {duration:g} s, 5 kHz bag SYNTHESIZED OFFLINE with the recorder\'s '
        f'writer (sea_bag.writer.BagWriter; sea_core closed loop, rclpy-serialized messages, '
        f'{len(STEP_TOPICS) + 1} topics; not recorded): {count} messages, '
        f'{bag["bytes"] / 1e6:.1f} MB (written in {bag["seconds"]:.1f} s)',
        f'  reading (summary["reading"]): {reading["seconds"]:6.2f} s, '
        f'{reading["messages_per_second"]:8.0f} messages/s '
        f'({reading["messages_decoded"]} decoded: {reading["decoded_per_second"]:.0f}/s)',
        f'  whole analyse(<bag folder>):  {seconds:6.2f} s, {count / seconds:8.0f} messages/s '
        f'({len(segments)} segments, rise times {rises} ms)',
    ]


# -- the recorder's lost messages ------------------------------------------------------------

_COUNT_LINE = re.compile(r'\]:\s+(/\S+) \[(\S+)\]: (\d+) received, (\d+) written'
                         r'(?:, (\d+) not written)?(?:, (\d+) lost in transport)?\s*$')
_BAG_LINE = re.compile(r'bag (\S+): (\d+) messages? on (\d+) topics?, (\d+) bytes')
_LITTLE = struct.Struct('<iI')
_BIG = struct.Struct('>iI')


def _recorder_report(output: str) -> tuple[dict, str]:
    """``({topic: (received, written, not written, lost in transport)}, bag line)`` from the
    recorder's final log lines (sea_bag.recorder.SeaRecorder.stop)."""
    counts, bag_line = {}, ''
    for line in output.splitlines():
        match = _COUNT_LINE.search(line)
        if match:
            topic, _, received, written, failed, lost = match.groups()
            counts[topic] = (int(received), int(written), int(failed or 0), int(lost or 0))
        match = _BAG_LINE.search(line)
        if match:
            bag_line = f'{match.group(2)} messages, {int(match.group(4)) / 1e6:.1f} MB'
    return counts, bag_line


def _leading_stamp(data: bytes) -> int | None:
    """The leading builtin_interfaces/Time of a CDR message [ns] (Header.stamp, Clock.clock)."""
    if len(data) < 12:
        return None
    sec, nanosec = (_LITTLE if data[1] & 1 else _BIG).unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def _read_stamps(folder: str, topics) -> tuple[dict, list]:
    """``({topic: [stamp ns, ...]}, [(stamp ns, DiagnosticArray), ...])`` of a closed bag,
    read with the mcap reader (``mcap.reader.make_reader``), in file order."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    paths = [os.path.join(folder, n) for n in sorted(os.listdir(folder)) if n.endswith('.mcap')]
    if not paths:
        raise RuntimeError(f'no .mcap file in {folder}')
    stamps = {topic: [] for topic in topics}
    diagnostics = []
    for path in paths:
        with open(path, 'rb') as handle:
            reader = make_reader(handle)
            for _, channel, message in reader.iter_messages(log_time_order=False):
                if channel.topic in stamps:
                    stamps[channel.topic].append(_leading_stamp(message.data))
                elif channel.topic == io.DIAGNOSTICS:
                    msg = deserialize_message(message.data, DiagnosticArray)
                    diagnostics.append((_leading_stamp(message.data), msg))
    return stamps, diagnostics


def _recorder_columns(counts: dict, topic: str) -> str:
    if topic not in counts:
        return 'not in the report'
    received, written, failed, lost = counts[topic]
    return f'{received:8d} {written:8d} {failed:5d} {lost:5d}'


_RECORDER_HEADER = 'recorder: received  written  not-w  lost-in-transport'


def recorder_lockstep(params_file: str, log_dir: str, duration: float) -> list[str]:
    """Lost messages of sea_record beside a lockstep run (as sea_experiment starts it)."""
    rate = float(load_parameter_file(params_file, 'sea_plant_sim_node').get('rate_hz', 5000.0))
    period = 1.0 / rate
    steps = int(round(duration * rate))
    bag = os.path.join(log_dir, 'recorder_lockstep_bag')
    recorder = NodeProcess('sea_bag', 'sea_record',
                           ['-p', f'output:={bag}', '-p', 'use_sim_time:=true'], log_dir,
                           tag='recorder_lockstep_recorder')
    codes = {}
    # The recorder is a third joint_states reader that must see step 0 (sea_experiment's
    # setting; rcl takes the last -p of a name).
    with LockstepSession(params_file, duration, log_dir, tag='recorder_lockstep',
                         sim_args=['-p', 'wait_for_subscribers:=3']) as run:
        try:
            run.publish_reference(0.1, 0.05)
            recorder.start()
            wait_recorder_subscribed(run.client.node, [f'/{io.MOTOR_CURRENT_COMMAND}',
                                                   f'/{io.CONTROLLER_STATE}',
                                                   f'/{io.IMPEDANCE_REFERENCE}'])
            run.start_simulator()
            run.wait_until(0.0, timeout=120.0)
            first = time.monotonic()
            # Not run.wait_done(): that waits for the session's own client to have every
            # joint state; the recorder is what is measured here.
            codes['sim'] = run.sim.wait(timeout=steps / 50.0 + 300.0)
            wall = time.monotonic() - first
            codes['controller'] = run.controller.stop()
        finally:
            codes['recorder'] = recorder.stop(signal.SIGTERM)
    counts, bag_line = _recorder_report(recorder.output())
    stamps, _ = _read_stamps(bag, STEP_TOPICS)
    expected = {round(k * period * 1e9) for k in range(steps)}
    lines = [f'recorder, lockstep {rate:g} Hz, {duration:g} s ({steps} steps) with sea_record '
             f'beside the nodes: {wall:.1f} s wall, {steps / wall:.0f} steps/s; exit codes '
             f'{codes}; bag {bag_line or "?"}',
             '  expected per topic: one message with each step\'s stamp, steps 0..'
             f'{steps - 1}; lost = steps - distinct step stamps in the bag (read with '
             'mcap.reader.make_reader)',
             f'  {"topic":34s} {"in bag":>7s} {"steps":>7s} {"lost":>5s} {"repeats":>7s} '
             f'{"other":>5s}   {_RECORDER_HEADER}']
    total = 0
    for topic in STEP_TOPICS:
        found = stamps[topic]
        on_steps = [s for s in found if s in expected]
        distinct = len(set(on_steps))
        lost = steps - distinct
        total += lost
        lines.append(f'  {topic:34s} {len(found):7d} {distinct:7d} {lost:5d} '
                     f'{len(on_steps) - distinct:7d} {len(found) - len(on_steps):5d}   '
                     f'{_recorder_columns(counts, topic)}')
    lines.append(f'  lost in all: {total} (repeats: step 0 re-sent until the controller '
                 'answered, and its answers; other: the controller\'s zero-current commands '
                 'after the run, stamped with its own clock)')
    return lines


def recorder_realtime(params_file: str, log_dir: str, rate_hz: float,
                      duration: float) -> list[str]:
    """Lost messages of sea_record beside a realtime run (no sim time)."""
    from .client import client_node
    steps = int(round(duration * rate_hz))
    tag = f'recorder_realtime_{rate_hz:g}'
    bag = os.path.join(log_dir, f'{tag}_bag')
    sim_final, ctrl_reports = {}, []
    codes = {}
    with client_node() as client:
        def on_diagnostics(msg):
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if 'sea_plant_sim_node' in status.name:
                    sim_final.update(values)
                elif 'sea_control_node' in status.name:
                    with client.lock:
                        ctrl_reports.append(values)
        client.node.create_subscription(DiagnosticArray, io.DIAGNOSTICS, on_diagnostics, 50)
        args = ['--params-file', params_file]
        controller = NodeProcess('sea_control_node', 'sea_control_node', args, log_dir,
                                 tag=f'{tag}_controller')
        recorder = NodeProcess('sea_bag', 'sea_record', ['-p', f'output:={bag}'], log_dir,
                               tag=f'{tag}_recorder')
        sim = NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node',
                          args + ['-p', 'time_mode:=realtime', '-p', f'rate_hz:={rate_hz}',
                                  '-p', f'duration:={duration}'], log_dir, tag=f'{tag}_sim')
        try:
            controller.start()
            recorder.start()
            wait_recorder_subscribed(client.node, [f'/{io.MOTOR_CURRENT_COMMAND}',
                                               f'/{io.CONTROLLER_STATE}', io.DIAGNOSTICS])
            sim.start()
            codes['sim'] = sim.wait(timeout=duration + 120.0)
            wait_for(lambda: sim_final.get('steps') == str(steps), 10.0,
                     'the simulator\'s final diagnostics')
            # Two reports of the controller after the end: its tick count no longer moves.
            seen = len(ctrl_reports)
            wait_for(lambda: len(ctrl_reports) >= seen + 2, 10.0,
                     'two controller diagnostics after the run')
        finally:
            sim.stop()
            codes['controller'] = controller.stop()
            codes['recorder'] = recorder.stop(signal.SIGTERM)
        with client.lock:
            ticks = [int(r['ticks']) for r in ctrl_reports[-2:]]
    counts, bag_line = _recorder_report(recorder.output())
    topics = SIM_TOPICS + (f'/{io.CONTROLLER_STATE}', f'/{io.MOTOR_CURRENT_COMMAND}')
    stamps, diagnostics = _read_stamps(bag, topics)

    def published(reported: int) -> int:
        """joint_states published by the time the simulator reported ``reported`` steps:
        step 0, then one after each step but the last (sea_plant_sim_node._advance)."""
        return reported + 1 if reported < steps else steps

    reports = sorted((stamp, int(v.value)) for stamp, msg in diagnostics for status in msg.status
                     if 'sea_plant_sim_node' in status.name
                     for v in status.values if v.key == 'steps' and int(v.value) >= 1)
    lines = [f'recorder, realtime {rate_hz:g} Hz, {duration:g} s with sea_record beside the '
             f'nodes: the simulator took {steps} steps, one message a step on each of its '
             f'topics (its final /diagnostics: {sim_final.get("steps")} steps, '
             f'{sim_final.get("late_commands")} late commands); '
             f'exit codes {codes}; bag {bag_line or "?"}']
    if len(reports) < 2:
        lines.append(f'  only {len(reports)} simulator /diagnostics in the bag: no window to '
                     'compare over')
        return lines
    (t_first, x_first), (t_last, x_last) = reports[0], reports[-1]
    window = published(x_last) - published(x_first)
    lines += [
        '  simulator topics: the distinct stamps in the bag between the first and the last of '
        'the simulator\'s /diagnostics in the bag, against the steps it published between '
        f'them by its own counts (steps {x_first}..{x_last}, {len(reports)} reports: '
        f'{window} messages per topic); realtime does not wait for readers, and the recorder '
        'subscribes once it sees a publisher, so the first steps before its first report are '
        'shown apart (startup), not as lost',
        f'  {"topic":34s} {"compared":>8s} {"in bag":>7s} {"lost":>5s} {"startup":>15s}   '
        f'{_RECORDER_HEADER}']
    total = 0
    for topic in SIM_TOPICS:
        values = np.unique(np.asarray([s for s in stamps[topic] if s is not None],
                                      dtype=np.int64))
        before = int(np.searchsorted(values, t_first, side='right'))
        inside = int(np.searchsorted(values, t_last, side='right')) - before
        lost = window - inside
        total += lost
        lines.append(f'  {topic:34s} {window:8d} {inside:7d} {lost:5d} '
                     f'{f"{before} of {published(x_first)}":>15s}   '
                     f'{_recorder_columns(counts, topic)}')
    lines.append(f'  lost in all (simulator topics): {total}')
    # The controller's: one controller_state and one command per tick; the recorder reads them
    # before the simulator starts, so every tick counts.
    expected = ticks[-1]
    states = set(stamps[f'/{io.CONTROLLER_STATE}'])
    samples = states | set(stamps['/joint_states'])
    commands = stamps[f'/{io.MOTOR_CURRENT_COMMAND}']
    answers = len({s for s in commands if s in samples})
    lines += [f'  controller topics: against its tick count ({expected} ticks at its last '
              f'/diagnostics after the run{"" if ticks[0] == ticks[-1] else ", still moving"}'
              '); commands counted are the answers to a sample (stamped with a sample\'s '
              'stamp), not its zero-current commands after the run',
              f'  {"/" + io.CONTROLLER_STATE:34s} {expected:8d} {len(states):7d} '
              f'{expected - len(states):5d} {"":15s}   '
              f'{_recorder_columns(counts, "/" + io.CONTROLLER_STATE)}',
              f'  {"/" + io.MOTOR_CURRENT_COMMAND:34s} {expected:8d} {answers:7d} '
              f'{expected - answers:5d} {"":15s}   '
              f'{_recorder_columns(counts, "/" + io.MOTOR_CURRENT_COMMAND)}']
    return lines


# -- no input stops the loop: the long fuzz and fault campaigns --------------------------------

def fuzz_campaign(params_file: str, log_dir: str, parameter_sets: int,
                  messages: int) -> tuple[list[str], dict]:
    """The fuzz campaigns of test_fuzz.py at length (sea_bringup.fuzz), against both nodes.

    Returns the printed lines and the numbers (bench JSON key ``fuzz``).
    """
    import random

    from . import fuzz
    from .client import Parameters, client_node

    args = ['--params-file', params_file]
    lines, numbers = [], {'parameter_sets': 0, 'parameter_violations': 0, 'messages': 0,
                          'bad_commands': 0, 'node_deaths': 0}
    for node, share in (('sea_control_node', 0.9), ('sea_plant_sim_node', 0.1)):
        with client_node() as client, NodeProcess(node, node, args, log_dir,
                                                  tag=f'fuzz_{node}') as process:
            stats = fuzz.parameter_fuzz(Parameters(client, f'/{node}'), process.is_running,
                                        random.Random(1),
                                        sets_at_least=int(share * parameter_sets))
            died = not process.is_running()
        violations = stats['violations']
        numbers['parameter_sets'] += stats['sets']
        numbers['parameter_violations'] += len(violations)
        numbers['node_deaths'] += died
        lines.append(f'fuzz: {node:18s} {stats["sets"]:6d} parameter sets '
                     f'({stats["accepted"]} accepted) in {stats["seconds"]:.0f} s: '
                     f'{len(violations)} violations, {"died" if died else "alive"}')
        lines += [f'  violation: {v}' for v in violations[:5]]
    # Each odd pair costs 2 messages, a valid pair after every tenth 0.2 more, plus the
    # references (a fifth of the pairs): 2.4 messages a pair toward the controller; a tenth
    # of the total goes to the simulator as odd commands.
    pairs = int(0.9 * messages / 2.4) + 1
    with client_node() as client, NodeProcess('sea_control_node', 'sea_control_node', args,
                                              log_dir, tag='fuzz_messages') as process:
        stats = fuzz.controller_message_campaign(
            client, process.is_running, random.Random(3), pairs,
            pairs // 5, current_limit=controller_from_mapping(
                load_parameter_file(params_file, 'sea_control_node')).current_limit)
    bad = stats['nonfinite_commands'] + stats['commands_over_limit']
    numbers['messages'] += stats['messages']
    numbers['bad_commands'] += bad
    numbers['node_deaths'] += not stats['alive']
    lines.append(f'fuzz: sea_control_node   {stats["messages"]:6d} odd measurements and '
                 f'references: {stats["commands"]} commands, {bad} not finite or over the '
                 f'limit, {"alive" if stats["alive"] else "died"}, '
                 f'{"still answering" if stats["answered_after"] else "NOT answering"}')
    limit = 30.0
    with client_node() as client, NodeProcess(
            'sea_plant_sim_node', 'sea_plant_sim_node',
            args + ['-p', 'time_mode:=realtime', '-p', 'rate_hz:=1000.0',
                    '-p', f'nonideal.amplifier_current_limit:={limit}'],
            log_dir, tag='fuzz_commands') as process:
        stats = fuzz.simulator_command_campaign(
            client, process.is_running, random.Random(4),
            max(messages - numbers['messages'], 1000), limit, COMMAND_WATCHDOG)
    bad = stats['nonfinite_applied'] + stats['applied_over_limit']
    numbers['messages'] += stats['messages']
    numbers['bad_commands'] += bad
    numbers['node_deaths'] += not stats['alive']
    numbers['watchdog_zero_after_s'] = stats['zero_after_s']
    zero = ('never' if stats['zero_after_s'] is None
            else f'{1e3 * stats["zero_after_s"]:.0f} ms after the last')
    lines.append(f'fuzz: sea_plant_sim_node {stats["messages"]:6d} odd commands: '
                 f'{stats["steps"]} steps, {bad} applied currents not finite or over the '
                 f'limit, {"alive" if stats["alive"] else "died"}; zero current {zero} '
                 f'(command_watchdog {1e3 * COMMAND_WATCHDOG:.0f} ms)')
    return lines, numbers


def fault_campaign(params_file: str, log_dir: str, rounds: int) -> tuple[list[str], dict]:
    """kill -9 of either node at random moments in realtime at 1 kHz, then its restart
    (sea_bringup.fuzz.fault_campaign). Returns the lines and the numbers (JSON ``faults``:
    ``random`` and ``settled``, each per node)."""
    import random

    from . import fuzz
    from .client import client_node

    sensor_timeout, watchdog = 0.1, COMMAND_WATCHDOG
    args = ['--params-file', params_file]
    count = {'controller': 0, 'simulator': 0}

    def start(name, package, extra):
        def started():
            count[name] += 1
            return NodeProcess(package, package, args + extra, log_dir,
                               tag=f'faults_{name}_{count[name]}').start()
        return started
    lines, results = [], {}
    # At random moments (0-0.5 s after the loop runs again), then with 3 s more after each
    # restart: a simulator killed soon after the controller's restart can block the
    # controller in a synchronous Fast DDS publish (sea_bringup.fuzz.fault_campaign).
    for case, settle in (('random', 0.0), ('settled', 3.0)):
        with client_node() as client:
            result = fuzz.fault_campaign(
                client,
                start('controller', 'sea_control_node', [
                    '-p', 'control_rate_hz:=1000.0', '-p', f'sensor_timeout:={sensor_timeout}']),
                start('simulator', 'sea_plant_sim_node', [
                    '-p', 'time_mode:=realtime', '-p', 'rate_hz:=1000.0',
                    '-p', 'environment.torque_profile:=step',
                    '-p', 'environment.torque_amplitude:=1.0',
                    '-p', f'command_watchdog:={watchdog}']),
                random.Random(5), rounds, watchdog, sensor_timeout, settle=settle)
        for name, limit, what in (('controller', watchdog, 'applied current zero (ground truth)'),
                                  ('simulator', sensor_timeout, 'zero current commanded')):
            stats = result[name]
            delays = [d for d in stats['zero_delays_s'] if d is not None]
            stats['zero_within_limit'] = sum(d <= limit for d in delays)
            stats['zero_delay_max_s'] = max(delays) if delays else None
            worst = f'{1e3 * max(delays):.0f} ms' if delays else '-'
            lines.append(f'faults ({case}): kill -9 of the {name:10s} x {stats["kills"]:2d}: '
                         f'{what} after {len(delays)} (within {1e3 * limit:.0f} ms: '
                         f'{stats["zero_within_limit"]}, worst {worst}); control resumed '
                         f'after {stats["resumed"]} restarts')
        results[case] = result
    return lines, results


SECTIONS = ('compute', 'lockstep', 'realtime', 'analysis', 'recorder', 'fuzz', 'faults')


def main(argv=None) -> int:
    """Command line of ``sea_bench``."""
    parser = argparse.ArgumentParser(prog='sea_bench', description=__doc__.splitlines()[0])
    parser.add_argument('--params-file', required=True,
                        help='parameter file for both nodes (e.g. config/valkyrie_hip.yaml)')
    parser.add_argument('--realtime-seconds', type=float, default=30.0,
                        help='length of each realtime run (default: %(default)s s)')
    parser.add_argument('--lockstep-seconds', type=float, default=4.0,
                        help='simulated time of each lockstep run (default: %(default)s s)')
    parser.add_argument('--analysis-seconds', type=float, default=60.0,
                        help='simulated time of the synthesized bag the analyser reads '
                             '(default: %(default)s s)')
    parser.add_argument('--recorder-lockstep-seconds', type=float, default=10.0,
                        help='simulated time of the recorded lockstep run (default: '
                             '%(default)s s)')
    parser.add_argument('--recorder-realtime-seconds', type=float, default=30.0,
                        help='length of the recorded realtime run at 1 kHz (default: '
                             '%(default)s s)')
    parser.add_argument('--fuzz-parameter-sets', type=int, default=10000,
                        help='parameter sets of the fuzz campaign, both nodes (default: '
                             '%(default)s)')
    parser.add_argument('--fuzz-messages', type=int, default=100000,
                        help='odd messages of the fuzz campaign (default: %(default)s)')
    parser.add_argument('--fault-rounds', type=int, default=20,
                        help='kill -9 rounds of the fault campaign, alternating the nodes '
                             '(default: %(default)s)')
    parser.add_argument('--json', metavar='PATH',
                        help='also write the numbers as JSON (keys realtime_late_fraction, '
                             'reaction_time_us, fuzz, faults: those of the sections run)')
    parser.add_argument('--sections', default=','.join(SECTIONS),
                        help='comma-separated sections to run, of ' + ', '.join(SECTIONS) +
                             ' (default: all)')
    args = parser.parse_args(argv)
    if not os.path.isfile(args.params_file):
        print(f'sea_bench: error: parameter file {args.params_file!r} does not exist',
              file=sys.stderr)
        return 2
    sections = [name.strip() for name in args.sections.split(',') if name.strip()]
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown or not sections:
        print(f'sea_bench: error: --sections {args.sections!r}: unknown section(s) '
              f'{", ".join(unknown) or "none given"}; choose from {", ".join(SECTIONS)}',
              file=sys.stderr)
        return 2
    for name in ('realtime_seconds', 'lockstep_seconds', 'analysis_seconds',
                 'recorder_lockstep_seconds', 'recorder_realtime_seconds',
                 'fuzz_parameter_sets', 'fuzz_messages', 'fault_rounds'):
        if not getattr(args, name) > 0:
            print(f'sea_bench: error: --{name.replace("_", "-")} must be > 0', file=sys.stderr)
            return 2
    if args.json and not os.path.isdir(os.path.dirname(os.path.abspath(args.json))):
        print(f'sea_bench: error: --json {args.json!r}: its folder does not exist',
              file=sys.stderr)
        return 2
    numbers = {}
    started = time.monotonic()
    print(f'sea_bench on {platform.node()}: {os.cpu_count()} cores, '
          f'{platform.processor() or platform.machine()}, Python {platform.python_version()}; '
          'load average ' + ' '.join(f'{v:.2f}' for v in os.getloadavg()), flush=True)
    if 'compute' in sections:
        for line in compute_times():
            print(line, flush=True)
    with tempfile.TemporaryDirectory(prefix='sea_bench_') as log_dir:
        if 'lockstep' in sections:
            for executor in ('events', 'single_threaded'):
                print(lockstep_rate(args.params_file, log_dir, executor, args.lockstep_seconds),
                      flush=True)
        if 'realtime' in sections:
            numbers['realtime_late_fraction'] = {}
            for rate in (1000.0, 5000.0):
                line, run = realtime_late(args.params_file, log_dir, rate,
                                          args.realtime_seconds)
                print(line, flush=True)
                numbers['realtime_late_fraction'][f'{rate:g}'] = run['late_fraction']
                if rate == 1000.0:
                    numbers['reaction_time_us'] = run['reaction_time_us']
        if 'analysis' in sections:
            with tempfile.TemporaryDirectory(prefix='sea_bench_bag_') as bag_dir:
                for line in analysis_speed(args.params_file, bag_dir, args.analysis_seconds):
                    print(line, flush=True)
        if 'recorder' in sections:
            for line in recorder_lockstep(args.params_file, log_dir,
                                          args.recorder_lockstep_seconds):
                print(line, flush=True)
            for line in recorder_realtime(args.params_file, log_dir, 1000.0,
                                          args.recorder_realtime_seconds):
                print(line, flush=True)
        if 'fuzz' in sections:
            lines, numbers['fuzz'] = fuzz_campaign(args.params_file, log_dir,
                                                   args.fuzz_parameter_sets, args.fuzz_messages)
            print('\n'.join(lines), flush=True)
        if 'faults' in sections:
            lines, numbers['faults'] = fault_campaign(args.params_file, log_dir,
                                                      args.fault_rounds)
            print('\n'.join(lines), flush=True)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(numbers, stream, indent=2)
            stream.write('\n')
    print(f'sea_bench: {time.monotonic() - started:.0f} s in all; load average now '
          + ' '.join(f'{v:.2f}' for v in os.getloadavg()), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
