"""The analysis section: the analyser's speed over a synthesized bag (and its peers')."""

from __future__ import annotations

import os
import time

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Header

from sea_core.closed_loop import Event, run_closed_loop, tick_at
from sea_core.controller import DobImpedanceController
from sea_core.params import controller_from_mapping, load_parameter_file
from sea_core.simulator import SIMULATOR_DEFAULTS, actuator_bank_from_mapping
from sea_control_node.messages import controller_state as node_controller_state
from sea_msgs.msg import ControllerState, ImpedanceReference, MotorCurrentCommand
from sea_ros_common import interfaces as io

from sea_plant_sim_node.messages import step_messages


__all__ = ['GROUND_TRUTH_TOPIC', 'STEP_TOPICS', 'SIM_TOPICS', 'analysis_references',
           'synthesize_bag', 'analysis_speed', 'controller_state', 'current_command']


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
    the default liveliness ``automatic``), see ``sea_bagfile.bagformat.qos_dict``."""
    from sea_bagfile.bagformat import qos_dict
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


def current_command(header: Header, joint: str, out) -> MotorCurrentCommand:
    """The controller's command of one tick, as ``sea_control_node`` fills it.

    ``out`` is the tick's :meth:`sea_core.controller.DobImpedanceController.step` output
    (``current`` [A]).
    """
    return MotorCurrentCommand(header=header, name=[joint], current=[float(out.current)])


def controller_state(header: Header, joint: str, config, reference, sample,
                     out) -> ControllerState:
    """The controller's state message of one tick: ``sea_control_node``'s own filler
    (:func:`sea_control_node.messages.controller_state`) with one joint's values.

    Parameters
    ----------
    config : sea_core.params.ControllerConfig
        The active configuration (``period`` [s], ``Kpi`` [N*m/rad], ``Kdi`` [N*m*s/rad]).
    reference : tuple of float
        ``(position [rad], velocity [rad/s], feed-forward torque [N*m])`` of the tick.
    sample, out
        The tick's measurement (``position``, ``velocity``, ``spring_torque``) and the
        controller's output (:meth:`sea_core.controller.DobImpedanceController.step`).
    """
    theta_ref, omega_ref, _ = reference
    inputs = (theta_ref, omega_ref, sample.position, sample.velocity, sample.spring_torque)
    return node_controller_state(header, (joint,), config.period, inputs, out, config.Kpi,
                                 config.Kdi)


def synthesize_bag(folder: str, params_file: str, duration: float) -> dict:
    """Write the bag of a lockstep run of ``duration`` s as sea_record would have recorded it.

    The closed loop is :func:`sea_core.closed_loop.run_closed_loop` (``SimulatedActuator``
    from the params file's ``sea_plant_sim_node`` section, ``DobImpedanceController`` primed
    as the node primes it, references applied from their stamps); its per-tick hook writes
    the step's messages. Every message is filled field by field as ``sea_plant_sim_node`` and ``sea_control_node``
    fill theirs and serialized by ``rclpy.serialization.serialize_message``; the recorder's
    ``BagWriter`` writes them with the recorder's times (log time: the newest /clock, i.e. the
    step's time; publish time: the header stamp; sequence: per-topic count from 1), the
    schemas and type hashes of ``sea_bagfile.definitions`` and the offered QoS the graph reports.
    The references, published before the simulator starts, come first with log time 0 (the
    recorder holds what comes before the first /clock). Not in it: /rosout, /parameter_events,
    /diagnostics (a few messages per wall-clock second in a recorded run, well under 0.1 %).

    Returns ``{'messages', 'steps', 'seconds', 'bytes'}``.
    """
    from rclpy.serialization import serialize_message

    from sea_bagfile.definitions import message_definition, type_hash
    from sea_bagfile.writer import BagWriter

    started = time.perf_counter()
    sim_values = load_parameter_file(params_file, 'sea_plant_sim_node')
    config = controller_from_mapping(load_parameter_file(params_file, 'sea_control_node'),
                                     others='ignore')
    # The simulator's own factory and defaults for what the file leaves out; one joint.
    joints = list(sim_values.get('joints', SIMULATOR_DEFAULTS['joints']))
    if len(joints) != 1:
        raise ValueError(f'{params_file}: the synthesized bag is of one joint, the file names '
                         f'{len(joints)}')
    actuator, joint = actuator_bank_from_mapping(sim_values).single, str(joints[0])
    period = actuator.period
    controller = DobImpedanceController(config)
    steps = int(round(duration / period))

    topics = [  # in the order sea_record subscribes (the controller's first: they exist first)
        ('/impedance_reference', 'sea_msgs/msg/ImpedanceReference', io.REFERENCE_QOS),
        ('/motor_current_command', 'sea_msgs/msg/MotorCurrentCommand', io.LOOP_QOS),
        ('/controller_state', 'sea_msgs/msg/ControllerState', io.LOOP_QOS),
        ('/clock', 'rosgraph_msgs/msg/Clock', io.CLOCK_QOS),
        ('/spring_torque', 'sea_msgs/msg/JointTorque', io.LOOP_QOS),
        ('/external_torque', 'sea_msgs/msg/JointTorque', io.LOOP_QOS),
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

    events = []
    for at, position in analysis_references(duration):
        ns = int(round(at * 1e9))
        msg = ImpedanceReference(position=[float(position)])
        msg.header.stamp = _time_msg(ns)
        write('/impedance_reference', 0, ns, msg)
        # Applied from its stamp on: the first tick at or after it.
        events.append(Event(tick_at(at, period), reference=(float(position), 0.0, 0.0)))

    def write_tick(k, sample, out, reference):
        # sea_plant_sim_node._publish_step (the actuator is not stepped yet), then
        # sea_control_node._tick's messages.
        ns = round(k * period * 1e9)
        stamp = _time_msg(ns)
        write('/clock', ns, ns, ClockMsg(clock=stamp))
        header = Header(stamp=stamp)
        joint_state, spring, external, truth = step_messages(actuator, header, joint)
        write('/joint_states', ns, ns, joint_state)
        write('/spring_torque', ns, ns, spring)
        write('/external_torque', ns, ns, external)
        write(GROUND_TRUTH_TOPIC, ns, ns, truth)
        write('/motor_current_command', ns, ns, current_command(header, joint, out))
        write('/controller_state', ns, ns,
              controller_state(header, joint, config, reference, sample, out))

    try:
        run_closed_loop(controller, actuator, steps, events, hook=write_tick)
    finally:
        writer.close()
    size = sum(os.path.getsize(os.path.join(folder, name)) for name in os.listdir(folder))
    return {'messages': writer.message_count, 'steps': steps,
            'seconds': time.perf_counter() - started, 'bytes': size}


def _peer_rates(bag_path: str, topics: set[str]) -> tuple[list[str], dict]:
    """Messages per second of the independent readers over the same bag: mcap-ros2-support
    (``make_reader(..., decoder_factories=[DecoderFactory()]).iter_decoded_messages``, file
    order) over every message and over the analysis' topics; ``rosbags`` when installed."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from sea_bagfile.reader import locate_bag
    files = locate_bag(bag_path).files
    lines, rates = [], {}
    for label, wanted in (('every message', None), ('the analysis\' topics', sorted(topics))):
        count, started = 0, time.perf_counter()
        for path in files:
            with open(path, 'rb') as handle:
                reader = make_reader(handle, decoder_factories=[DecoderFactory()])
                for _ in reader.iter_decoded_messages(topics=wanted, log_time_order=False):
                    count += 1
        seconds = time.perf_counter() - started
        key = 'mcap_ros2_all' if wanted is None else 'mcap_ros2_analysis_topics'
        rates[key] = count / seconds
        lines.append(f'  peer mcap-ros2-support, {label}: {count} messages decoded in '
                     f'{seconds:6.2f} s, {count / seconds:8.0f} messages/s')
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        lines.append('  peer rosbags: not installed in the venv (not measured)')
        return lines, rates
    import pathlib
    count, started = 0, time.perf_counter()
    with AnyReader([pathlib.Path(bag_path)]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
    seconds = time.perf_counter() - started
    rates['rosbags_all'] = count / seconds
    lines.append(f'  peer rosbags, every message: {count} messages deserialized in '
                 f'{seconds:6.2f} s, {count / seconds:8.0f} messages/s')
    return lines, rates


def analysis_speed(params_file: str, work_dir: str, duration: float,
                   bag_path: str | None = None) -> tuple[list[str], dict]:
    """Messages per second of sea_analysis over a synthesized bag of ``duration`` s at 5 kHz
    (or over ``bag_path``), and of the independent readers over the same bag.

    Returns the lines and the numbers: ``analysis_messages_per_s`` (messages in the bag over
    the reading's seconds, the median of 3 reads), ``analysis_decoded_per_s``,
    ``analysis_whole_messages_per_s`` (the whole ``analyse``), ``analysis_messages``,
    ``analysis_peer_messages_per_s`` ({reader: messages/s}).
    """
    from sea_analysis.recorded_run import TOPIC_TYPES, locate_bag, read_run
    if bag_path is None:
        # Laid out as sea_experiment lays out a run: <name>_<date>_<time>/bag.
        folder = os.path.join(work_dir, 'bench_20000101_000000', 'bag')
        os.makedirs(os.path.dirname(folder))
        bag = synthesize_bag(folder, params_file, duration)
        head = (f'analysis of a {duration:g} s, 5 kHz bag SYNTHESIZED OFFLINE with the '
                f'recorder\'s writer (sea_bagfile.writer.BagWriter; sea_core closed loop, '
                f'rclpy-serialized messages, {len(STEP_TOPICS) + 1} topics; not recorded): '
                f'{{count}} messages, {bag["bytes"] / 1e6:.1f} MB (written in '
                f'{bag["seconds"]:.1f} s)')
    else:
        folder = bag_path
        size = sum(os.path.getsize(path) for path in locate_bag(folder).files)
        head = f'analysis of the bag {folder}: {{count}} messages, {size / 1e6:.1f} MB'
    # (python-control, scipy and matplotlib, which analyse() imports after the reading, are
    # loaded already: sea_core imports them.)
    from sea_analysis.analyze import analyse
    reads = [read_run(locate_bag(folder)) for _ in range(3)]
    seconds_read = sorted(run.seconds for run in reads)
    run = reads[0]
    count, decoded = run.messages_read, run.messages_decoded
    started = time.perf_counter()
    summary = analyse(folder)
    seconds = time.perf_counter() - started
    segments = summary['segments']
    rises = ', '.join(f'{s["rise_time_s"] * 1e3:.1f}' if s.get('rise_time_s') else '-'
                      for s in segments)
    median = seconds_read[1]
    lines = [
        head.format(count=count),
        f'  reading (sea_analysis.recorded_run.read_run, sea_bagfile columnar; median of 3: '
        f'{", ".join(f"{s:.3f}" for s in seconds_read)} s): {median:6.3f} s, '
        f'{count / median:8.0f} messages/s ({decoded} decoded: {decoded / median:.0f}/s)',
        f'  whole analyse(<bag folder>):  {seconds:6.2f} s, {count / seconds:8.0f} messages/s '
        f'({len(segments)} segments, rise times {rises} ms)',
    ]
    topics = {name if name.startswith('/') else '/' + name for name in TOPIC_TYPES}
    peer_lines, peers = _peer_rates(folder, topics)
    numbers = {'analysis_messages': count, 'analysis_messages_per_s': count / median,
               'analysis_decoded_per_s': decoded / median,
               'analysis_whole_messages_per_s': count / seconds,
               'analysis_peer_messages_per_s': peers}
    return lines + peer_lines, numbers
