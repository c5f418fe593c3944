"""sea_record (package sea_bag) checked with independent readers: mcap, mcap-ros2-support, PyYAML.

The recorder runs as its own process, found as ``ros2 run sea_bag sea_record`` finds it,
beside the controller and a lockstep simulator (sea_bringup.session.LockstepSession). The
simulator must wait for the recorder's readers of every topic it publishes before step 0:
``LockstepSession(recorders=1)`` sets ``wait_for_subscribers:=3`` (controller, the session's
client, the recorder) and ``wait_for_recorders:=1``. A run recording some topics only counts
the recorder on joint_states alone (``-p wait_for_subscribers:=3``, after the session's own:
rcl takes the last ``-p`` of a name). A realtime run with ``wait_for_recorders:=1`` has every
topic from its first step on.

The bag is read back with ``mcap.reader.make_reader`` and ``mcap_ros2.decoder.DecoderFactory``
(every message against the schema stored in the file), the schema texts against the installed
.msg files, metadata.yaml with ``yaml.safe_load`` against rosbag2's Jazzy layout (ros2/rosbag2,
branch jazzy, ``rosbag2_storage``). A file cut short (``kill -9``) is read with
mcap's ``StreamReader`` record by record, chunk CRCs checked, since ``make_reader`` needs
the footer.

What DDS itself drops never reaches the recorder: a reliable publisher keeps 1000 samples
(sea_ros_common.interfaces) for a reader that lags. The recorder counts those from the
message-lost status; one test stalls it on purpose and checks the count, and the recorded
lockstep run is repeated (at most three runs) when a busy machine made DDS drop some.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import re
import signal
import struct
import time
from dataclasses import dataclass, field

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from ros_harness import CONFIG
from sea_bringup.client import client_node, wait_for
from sea_bringup.processes import NodeProcess
from sea_bringup.session import LockstepSession, wait_subscribed

PERIOD_NS = 200_000                  # 5 kHz
DURATION = 0.6                       # [s] sim time of the recorded lockstep run
STEPS = 3000
# The simulator waits for controller + the session's client + the recorder on joint_states
# (a recorder of some topics only; one of them all: LockstepSession(recorders=1)).
WAIT_FOR_THREE = ['-p', 'wait_for_subscribers:=3']

# Published once a step, with a history of 100 (sea_ros_common.interfaces.LOOP_QOS).
STEP_TOPICS = ['/joint_states', '/spring_torque', '/external_torque',
               '/sea_plant_sim_node/ground_truth', '/controller_state']
STACK_TOPICS = sorted(STEP_TOPICS + ['/clock', '/motor_current_command', '/impedance_reference',
                                     '/parameter_events', '/rosout', '/diagnostics'])
# The simulator's: one message each step, whatever the controller does.
SIM_TOPICS = ['/clock', '/joint_states', '/spring_torque', '/external_torque',
              '/sea_plant_sim_node/ground_truth']
# What the recorder must read before the simulator starts (the controller's and the client's).
EARLY_TOPICS = ['/motor_current_command', '/controller_state', '/impedance_reference',
                '/parameter_events', '/rosout', '/diagnostics']

QOS_KEYS = ['history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions']
POLICIES = {
    'history': {'keep_last', 'keep_all', 'system_default', 'unknown'},
    'reliability': {'reliable', 'best_effort', 'system_default', 'unknown', 'best_available'},
    'durability': {'volatile', 'transient_local', 'system_default', 'unknown',
                   'best_available'},
    'liveliness': {'automatic', 'manual_by_topic', 'system_default', 'unknown',
                   'best_available'},
}
INFINITE = {'sec': 9223372036, 'nsec': 854775807}
METADATA_KEYS = ['version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
                 'topics_with_message_count', 'compression_format', 'compression_mode',
                 'relative_file_paths', 'files', 'custom_data', 'ros_distro']
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
COUNT_LINE = re.compile(r'\]:\s+(/\S+) \[(\S+)\]: (\d+) received, (\d+) written'
                        r'(?:, (\d+) not written)?(?:, (\d+) lost in transport)?$')


# A participant with UDPv4 alone, found as ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST finds peers
# (rmw_fastrtps_shared_cpp participant.cpp, Jazzy): unicast discovery from 127.0.0.1, no
# multicast; only without the shared-memory transport that LOCALHOST adds. (Fast DDS 2.14 XML.)
UDP_ONLY_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_only</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="udp_only" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>udp_only</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList><locator><udpv4/></locator></metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


# -- helpers ------------------------------------------------------------------------------------

@contextlib.contextmanager
def _udp_only(folder):
    """Environment of the processes started inside: DDS over UDP on this machine, no shared memory.

    With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps sets the transports itself
    (shared memory and UDP; a profile or ``FASTDDS_BUILTIN_TRANSPORTS`` is not read), so the
    range is ``SYSTEM_DEFAULT`` here and :data:`UDP_ONLY_PROFILE` keeps discovery as LOCALHOST
    has it. Only the environment of processes started inside changes, not this process's.
    """
    profile = os.path.join(folder, 'udp_only_profile.xml')
    with open(profile, 'w', encoding='utf-8') as handle:
        handle.write(UDP_ONLY_PROFILE)
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', profile)
        patch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SYSTEM_DEFAULT')
        yield


def _recorder(log_dir, bag, *ros_args, tag='sea_record') -> NodeProcess:
    return NodeProcess('sea_bag', 'sea_record', ['-p', f'output:={bag}', *ros_args],
                       str(log_dir), tag=tag)


def _wait_subscribed(node, topics, timeout=60.0):
    """Until the recorder reads each of ``topics`` (seen in the ROS graph)."""
    def subscribed():
        return all(any(info.node_name == 'sea_recorder'
                       for info in node.get_subscriptions_info_by_topic(topic))
                   for topic in topics)
    wait_for(subscribed, timeout, f'sea_recorder to subscribe to {topics}')


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _leading_stamp(decoded):
    for name in ('header', 'clock', 'stamp'):
        value = getattr(decoded, name, None)
        if value is not None:
            return _stamp_ns(value.stamp if name == 'header' else value)
    return None


def _every_step(stamps, count=None) -> bool:
    """``stamps`` [ns] are steps 0, 1, ... (``count`` of them), none missing.

    The simulator re-sends step 0 until the controller answers it, so step 0 may come more
    than once; any other repeat or gap fails.
    """
    resent = stamps.count(0)
    expected = [k * PERIOD_NS for k in range(1, count if count is not None
                                             else len(stamps) - resent + 1)]
    return resent >= 1 and set(stamps[:resent]) == {0} and stamps[resent:] == expected


def _recorder_counts(output: str) -> dict:
    counts = {}
    for line in output.splitlines():
        match = COUNT_LINE.search(line)
        if match:
            topic, type_name, received, written, failed, lost = match.groups()
            counts[topic] = (type_name, int(received), int(written), int(failed or 0),
                             int(lost or 0))
    return counts


@dataclass
class Bag:
    folder: str
    header: object = None
    summary: object = None
    messages: list = field(default_factory=list)    # (topic, schema, message, decoded)
    metadata_records: list = field(default_factory=list)
    metadata: dict | None = None
    metadata_text: str = ''

    def by_topic(self, topic):
        return [(m, d) for t, _, m, d in self.messages if t == topic]


def _read_bag(folder) -> Bag:
    folder = str(folder)
    bag = Bag(folder)
    with open(os.path.join(folder, os.path.basename(folder) + '_0.mcap'), 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        bag.header = reader.get_header()
        bag.summary = reader.get_summary()
        bag.messages = [(channel.topic, schema, message, decoded) for schema, channel, message,
                        decoded in reader.iter_decoded_messages(log_time_order=False)]
        bag.metadata_records = list(reader.iter_metadata())
    path = os.path.join(folder, 'metadata.yaml')
    if os.path.exists(path):
        with open(path, encoding='utf-8') as handle:
            bag.metadata_text = handle.read()
        bag.metadata = yaml.safe_load(bag.metadata_text)
    return bag


def _read_complete_chunks(path) -> list:
    """(schema, channel, message) of every chunk that is whole, with mcap's StreamReader.

    ``validate_crcs`` makes a cut chunk fail its CRC before any of its records come out; any
    other cut record ends the reading with an exception too.
    """
    schemas, channels, out = {}, {}, []
    with open(path, 'rb') as handle:
        records = StreamReader(handle, validate_crcs=True).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except (McapError, ValueError, struct.error):
                break
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels[record.channel_id]
                out.append((schemas[channel.schema_id], channel, record))
    return out


def _installed_msg(type_name: str) -> str:
    package, *_, name = type_name.split('/')
    path = os.path.join(get_package_share_directory(package), 'msg', name + '.msg')
    with open(path, encoding='utf-8') as handle:
        return handle.read()


def _field_types(text: str, package: str) -> set:
    """Non-primitive field types of a .msg text, as ``pkg/Type``."""
    found = set()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        kind = re.split(r'[\[<]', line.split()[0])[0]
        if kind not in PRIMITIVES:
            found.add(kind if '/' in kind else f'{package}/{kind}')
    return found


def _schema_sections(schema: Schema) -> list:
    """``[(type, text)]`` of a ros2msg schema: the root first, then each ``MSG:`` section."""
    text = schema.data.decode()
    parts = text.split('\n' + '=' * 80 + '\n')
    sections = [(schema.name, parts[0])]
    for part in parts[1:]:
        head, _, body = part.partition('\n')
        assert head.startswith('MSG: '), head
        sections.append((head[5:], body))
    return sections


# -- the recorded lockstep run ------------------------------------------------------------------

@dataclass
class Recorded:
    bag: Bag
    output: str
    codes: dict
    recorder_code: int
    graph_hashes: dict
    earlier: list = field(default_factory=list)     # runs DDS lost messages of (see below)


def _transport_losses(output: str) -> dict:
    """``{topic: count}`` of the messages the recorder reports DDS lost."""
    return {topic: c[4] for topic, c in _recorder_counts(output).items() if c[4]}


@pytest.fixture(scope='module')
def lockstep(tmp_path_factory) -> Recorded:
    """A lockstep run of 0.6 s sim time (3000 steps), recorded with use_sim_time, the
    recorder ended with SIGTERM once the run is over (SIGINT: the mid-run test).

    DDS keeps 100 samples per publisher (1 of /clock) for a reader that lags: when the machine
    is so busy that the recorder's DDS threads fall further behind (seen with other test runs
    beside this one: ~0.7 s without a sample), the samples are gone before the recorder gets
    them. The recorder reports them (lost in transport); such a run is checked for that and
    the recording repeated, at most three runs.
    """
    earlier = []
    for _ in range(3):
        recorded = _record_lockstep(tmp_path_factory.mktemp('recorder_lockstep'))
        if not _transport_losses(recorded.output):
            break
        earlier.append(recorded)
    recorded.earlier = earlier
    return recorded


def _yield_to_others(process: NodeProcess, niceness: int = 10) -> None:
    """Lower the CPU priority of a node process (each of its threads, by id; threads it
    starts later inherit it)."""
    pid = process.process.pid
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            os.setpriority(os.PRIO_PROCESS, int(tid), niceness)
        except ProcessLookupError:
            pass            # a thread that just ended


def _record_lockstep(tmp) -> Recorded:
    """One recorded run. The controller and the simulator run at a lower CPU priority than
    the recorder: with other work on the machine (other test runs), they would otherwise get
    ahead of the recorder by more than DDS keeps for it (100 samples), and the run be lost to
    the test. The recorder is what is tested; it runs as a user starts it."""
    folder = tmp / 'lockstep'
    hashes = {}
    with LockstepSession(CONFIG, DURATION, str(tmp), tag='lockstep', recorders=1) as run, \
            _recorder(tmp, folder, '-p', 'use_sim_time:=true') as recorder:
        _yield_to_others(run.controller)
        _wait_subscribed(run.client.node, EARLY_TOPICS)
        run.publish_reference(0.1, 0.05)
        run.start_simulator()
        _yield_to_others(run.sim)
        run.wait_until(0.0, timeout=120.0)
        graph = run.client.node
        wait_for(lambda: all(graph.get_publishers_info_by_topic(t) for t in STACK_TOPICS),
                 30.0, 'every publisher in the graph')
        for topic in STACK_TOPICS:      # while every publisher is there
            hashes[topic] = {str(info.topic_type_hash)
                             for info in graph.get_publishers_info_by_topic(topic)}
        # Not LockstepSession.wait_done: that waits for the session's client to have every
        # joint state (which a busy machine can make it miss; the recorder is what is tested
        # here) and estimates the rate from the first two (a re-sent step 0: 1 / 0).
        codes = {'sim': run.sim.wait(600.0)}
        codes['controller'] = run.controller.stop()
        recorder_code = recorder.stop(signal.SIGTERM)
    return Recorded(_read_bag(folder), recorder.output(), codes, recorder_code, hashes)


@pytest.mark.process
def test_lockstep_run_and_recorder_end_cleanly(lockstep):
    assert lockstep.codes == {'sim': 0, 'controller': 0}
    assert lockstep.recorder_code == 0, lockstep.output
    assert 'Traceback' not in lockstep.output
    name = os.path.basename(lockstep.bag.folder)
    assert sorted(os.listdir(lockstep.bag.folder)) == sorted([f'{name}_0.mcap', 'metadata.yaml'])


@pytest.mark.process
def test_start_parameters_of_each_node_are_in_the_bag(lockstep):
    # What no topic carries (the values given at start), read back with the mcap reader.
    name = os.path.basename(lockstep.bag.folder)
    with open(os.path.join(lockstep.bag.folder, f'{name}_0.mcap'), 'rb') as handle:
        records = [m for m in make_reader(handle).iter_metadata() if m.name == 'sea_parameters']
    snapshots = {m.metadata['node']: (int(m.metadata['time_ns']),
                                      json.loads(m.metadata['parameters'])) for m in records}
    assert {'/sea_control_node', '/sea_plant_sim_node'} <= set(snapshots), sorted(snapshots)
    controller = snapshots['/sea_control_node'][1]
    assert controller['Kpi'] == 100.0 and controller['dob_enabled'] is True
    assert controller['nominal.N'] == 120.0 and controller['use_sim_time'] is False
    simulator = snapshots['/sea_plant_sim_node'][1]
    assert simulator['plant.k'] == 3700.0 and simulator['time_mode'] == 'lockstep'
    assert all(time_ns >= 0 for time_ns, _ in snapshots.values())
    assert 'parameters of /sea_control_node: ' in lockstep.output


@pytest.mark.process
def test_bag_has_ros2_profile_one_schema_per_type_and_a_summary(lockstep):
    bag = lockstep.bag
    assert bag.header.profile == 'ros2'
    assert bag.summary is not None and bag.summary.statistics is not None
    assert bag.summary.statistics.message_count == len(bag.messages)
    channels = list(bag.summary.channels.values())
    assert sorted(c.topic for c in channels) == STACK_TOPICS
    schemas = list(bag.summary.schemas.values())
    assert len({s.name for s in schemas}) == len(schemas)       # one per type
    for schema in schemas:
        assert re.fullmatch(r'\w+/msg/\w+', schema.name), schema.name
        assert schema.encoding == 'ros2msg'
    types = {t['topic_metadata']['name']: t['topic_metadata']['type']
             for t in bag.metadata['rosbag2_bagfile_information']['topics_with_message_count']}
    for channel in channels:
        assert channel.message_encoding == 'cdr'
        assert bag.summary.schemas[channel.schema_id].name == types[channel.topic]
    assert types['/joint_states'] == 'sensor_msgs/msg/JointState'
    assert types['/sea_plant_sim_node/ground_truth'] == 'sea_msgs/msg/PlantGroundTruth'


@pytest.mark.process
def test_schemas_hold_every_nested_definition_as_rosbag2_appends_them(lockstep):
    for schema in lockstep.bag.summary.schemas.values():
        sections = _schema_sections(schema)
        names = [name for name, _ in sections]
        assert len(set(names)) == len(names), f'{schema.name}: a definition twice: {names}'
        defined = set(names[1:]) | {'/'.join(schema.name.split('/')[::2])}
        for name, text in sections:
            # Verbatim copies of the installed files; a blank line before each separator.
            assert text == _installed_msg(name), f'{schema.name}: section {name} differs'
            assert text.endswith('\n')
            used = _field_types(text, name.split('/')[0])
            assert used <= defined, f'{schema.name}: {used - defined} used, not defined'
        assert 'MSG: builtin_interfaces/Time' in schema.data.decode(), schema.name
    # Depth-first, each dependency list sorted (rosbag2's LocalMessageDefinitionSource).
    order = {s.name: [n for n, _ in _schema_sections(s)][1:]
             for s in lockstep.bag.summary.schemas.values()}
    assert order['sensor_msgs/msg/JointState'] == ['std_msgs/Header', 'builtin_interfaces/Time']
    assert order['sea_msgs/msg/JointTorque'] == ['std_msgs/Header', 'builtin_interfaces/Time']
    assert order['rcl_interfaces/msg/ParameterEvent'] == [
        'builtin_interfaces/Time', 'rcl_interfaces/Parameter', 'rcl_interfaces/ParameterValue']


@pytest.mark.process
def test_every_message_decodes_with_the_stored_schema(lockstep):
    bag = lockstep.bag
    assert len(bag.messages) > 6 * STEPS
    for topic, schema, message, decoded in bag.messages:
        assert decoded is not None, topic
    state = bag.by_topic('/joint_states')[0][1]
    assert list(state.name) == ['sea_joint'] and state.header.frame_id == ''
    assert len(state.position) == len(state.velocity) == len(state.effort) == 1
    truth = bag.by_topic('/sea_plant_sim_node/ground_truth')[-1][1]
    assert _stamp_ns(truth.header.stamp) == (STEPS - 1) * PERIOD_NS
    # The joint arrays: every sea_msgs message names its joints.
    external = bag.by_topic('/external_torque')[0][1]
    assert list(external.name) == ['sea_joint'] and list(external.torque) == [0.0]
    assert external.header.frame_id == ''
    spring = bag.by_topic('/spring_torque')[0][1]
    assert list(spring.name) == ['sea_joint'] and len(spring.torque) == 1
    control = bag.by_topic('/controller_state')[-1][1]
    assert list(control.name) == ['sea_joint'] and len(control.kpi) == len(control.saturated) == 1
    reference = bag.by_topic('/impedance_reference')
    assert [(_stamp_ns(d.header.stamp), list(d.name), list(d.position)) for _, d in reference] \
        == [(100_000_000, [], [0.05])]
    logs = [d.msg for _, d in bag.by_topic('/rosout')]
    assert any('simulating joint' in text for text in logs), logs
    statuses = [s for _, d in bag.by_topic('/diagnostics') for s in d.status]
    assert any(kv.key == 'steps' for s in statuses for kv in s.values)


def _missing_steps(bag, topic) -> int:
    return STEPS - len({_leading_stamp(d) for _, d in bag.by_topic(topic)})


@pytest.mark.process
def test_no_message_of_the_lockstep_run_is_missing(lockstep):
    # A run repeated because DDS lost messages: exactly those the recorder reported lost.
    for run in lockstep.earlier:
        losses = _transport_losses(run.output)
        assert {t: _missing_steps(run.bag, t) for t in SIM_TOPICS} == \
            {t: losses.get(t, 0) for t in SIM_TOPICS}
    bag = lockstep.bag
    counts = _recorder_counts(lockstep.output)
    assert not _transport_losses(lockstep.output), \
        f'DDS lost messages in {1 + len(lockstep.earlier)} runs in a row: machine overloaded?'
    for topic in STEP_TOPICS:
        stamps = [_leading_stamp(d) for _, d in bag.by_topic(topic)]
        assert _every_step(stamps, STEPS), \
            f'{topic}: {len(stamps)} messages, DDS reported {counts[topic][4]} lost'
    # The controller answers every step (and sends zero current when it stops).
    steps = {k * PERIOD_NS for k in range(STEPS)}
    commands = {_stamp_ns(d.header.stamp) for _, d in bag.by_topic('/motor_current_command')}
    assert steps <= commands
    # /clock has a history of 1 (CLOCK_QOS): a recorder that falls two samples behind loses
    # one, and a busy machine sees that now and then. Whatever is there is in order, and a
    # gap is one DDS reported lost.
    clock = [_stamp_ns(d.clock) for _, d in bag.by_topic('/clock')]
    assert clock == sorted(set(clock)) and set(clock) <= steps
    assert len(clock) >= 0.9 * STEPS
    assert len(clock) == STEPS or counts['/clock'][4] > 0


@pytest.mark.process
def test_counts_match_the_recorder_statistics_and_metadata(lockstep):
    bag = lockstep.bag
    counts = _recorder_counts(lockstep.output)
    assert sorted(counts) == STACK_TOPICS, lockstep.output
    info = bag.metadata['rosbag2_bagfile_information']
    in_yaml = {t['topic_metadata']['name']: t['message_count']
               for t in info['topics_with_message_count']}
    statistics = bag.summary.statistics.channel_message_counts
    for channel in bag.summary.channels.values():
        type_name, received, written, failed, lost = counts[channel.topic]
        in_file = sum(1 for t, *_ in bag.messages if t == channel.topic)
        assert received == written and failed == 0, (channel.topic, counts[channel.topic])
        assert in_file == written == in_yaml[channel.topic] == \
            statistics.get(channel.id, 0), channel.topic
    assert info['message_count'] == len(bag.messages) == sum(in_yaml.values())
    assert counts['/joint_states'][2] >= STEPS      # (step 0 may come again: _every_step)


@pytest.mark.process
def test_channel_metadata_has_offered_qos_and_type_hash(lockstep):
    bag = lockstep.bag
    topics = {t['topic_metadata']['name']: t['topic_metadata'] for t in
              bag.metadata['rosbag2_bagfile_information']['topics_with_message_count']}
    qos = {}
    for channel in bag.summary.channels.values():
        assert sorted(channel.metadata) == ['offered_qos_profiles', 'topic_type_hash']
        text = channel.metadata['offered_qos_profiles']
        assert isinstance(text, str)
        profiles = yaml.safe_load(text)
        assert isinstance(profiles, list) and profiles, channel.topic
        for profile in profiles:
            assert list(profile) == QOS_KEYS, channel.topic
            for key, allowed in POLICIES.items():
                assert profile[key] in allowed, (channel.topic, key, profile[key])
            for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
                assert list(profile[key]) == ['sec', 'nsec'], (channel.topic, key)
            assert isinstance(profile['depth'], int)
            assert profile['avoid_ros_namespace_conventions'] is False
        assert topics[channel.topic]['offered_qos_profiles'] == profiles
        qos[channel.topic] = profiles
        # The hash of the type as rosidl generated it, as the ROS graph reports it too.
        type_hash = channel.metadata['topic_type_hash']
        assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', type_hash), channel.topic
        assert topics[channel.topic]['type_description_hash'] == type_hash
        if channel.topic not in ('/parameter_events', '/rosout', '/diagnostics'):
            assert lockstep.graph_hashes[channel.topic] == {type_hash}, channel.topic
    # The stack's QoS (sea_ros_common.interfaces) as offered by the one publisher.
    (states,) = qos['/joint_states']
    assert (states['reliability'], states['durability']) == ('reliable', 'volatile')
    assert states['deadline'] == INFINITE and states['lifespan'] == INFINITE
    (reference,) = qos['/impedance_reference']
    assert reference['durability'] == 'transient_local'
    assert all(p['durability'] == 'transient_local' and p['lifespan'] == {'sec': 10, 'nsec': 0}
               for p in qos['/rosout'])


@pytest.mark.process
def test_log_times_are_sim_time(lockstep):
    bag = lockstep.bag
    clock = {_stamp_ns(d.clock) for _, d in bag.by_topic('/clock')}
    log_times = [m.log_time for _, _, m, _ in bag.messages]
    assert log_times == sorted(log_times)              # written as received, on one clock
    assert set(log_times) <= clock                     # each a /clock value (0 included)
    states = bag.by_topic('/joint_states')
    on_time = sum(m.log_time == _stamp_ns(d.header.stamp) for m, d in states)
    assert on_time >= 0.95 * len(states), f'{on_time} of {len(states)} at their step time'
    for topic, _, message, decoded in bag.messages:
        stamp = _leading_stamp(decoded)
        assert message.publish_time == (stamp if stamp is not None else message.log_time)
    # The reference came (transient-local) before the first /clock: held, then time 0.
    (reference, _), = bag.by_topic('/impedance_reference')
    assert reference.log_time == 0
    assert bag.summary.statistics.message_end_time == (STEPS - 1) * PERIOD_NS


@pytest.mark.process
def test_metadata_yaml_is_rosbag2_jazzy_version_9(lockstep):
    bag = lockstep.bag
    assert list(bag.metadata) == ['rosbag2_bagfile_information']
    info = bag.metadata['rosbag2_bagfile_information']
    assert list(info) == METADATA_KEYS
    name = os.path.basename(bag.folder) + '_0.mcap'
    log_times = [m.log_time for _, _, m, _ in bag.messages]
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['duration'] == {'nanoseconds': max(log_times) - min(log_times)}
    assert info['starting_time'] == {'nanoseconds_since_epoch': min(log_times)}
    assert info['message_count'] == len(log_times)
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['relative_file_paths'] == [name]
    assert info['files'] == [{'path': name, 'starting_time': info['starting_time'],
                              'duration': info['duration'],
                              'message_count': info['message_count']}]
    assert [list(f) for f in info['files']] == [['path', 'starting_time', 'duration',
                                                 'message_count']]
    assert info['custom_data'] is None
    assert info['ros_distro'] == 'jazzy'
    assert sorted(t['topic_metadata']['name'] for t in info['topics_with_message_count']) == \
        STACK_TOPICS
    for topic in info['topics_with_message_count']:
        assert list(topic) == ['topic_metadata', 'message_count']
        assert list(topic['topic_metadata']) == ['name', 'type', 'serialization_format',
                                                 'offered_qos_profiles',
                                                 'type_description_hash']
        assert topic['topic_metadata']['serialization_format'] == 'cdr'
        assert isinstance(topic['topic_metadata']['offered_qos_profiles'], list)
    # The same fields in the MCAP's rosbag2 Metadata records: written at open and at close.
    records = [r for r in bag.metadata_records if r.name == 'rosbag2']
    assert len(records) == 2
    assert [list(r.metadata) for r in records] == [['serialized_metadata']] * 2
    opened, closed = (yaml.safe_load(r.metadata['serialized_metadata']) for r in records)
    assert closed == info
    assert list(opened) == METADATA_KEYS and opened['message_count'] == 0


# -- a recorded realtime run --------------------------------------------------------------------

REALTIME_RATE = 1000.0               # [Hz]
REALTIME_SECONDS = 2.0               # [s]


@pytest.mark.process
def test_a_recorded_realtime_run_has_every_topic_from_its_first_step(tmp_path):
    """Realtime at 1 kHz for 2 s with the recorder beside the nodes (wall time) and the
    simulator waiting for its readers (``wait_for_recorders:=1``): each of the simulator's
    topics and each of the controller's starts in the bag at the same stamp, the run's first
    step, and has every step after it. (The recorder used to subscribe to joint_states 0.25
    to 2 s after its other topics, for lockstep's start; in a recorded 1 kHz run 1,138 of
    19,340 joint states were missing while every other topic was complete.)"""
    folder = tmp_path / 'realtime'
    steps = int(round(REALTIME_RATE * REALTIME_SECONDS))
    args = ['--params-file', CONFIG]
    controller = NodeProcess('sea_control_node', 'sea_control_node', args, str(tmp_path),
                             tag='realtime_controller')
    sim = NodeProcess('sea_plant_sim_node', 'sea_plant_sim_node', args + [
        '-p', 'time_mode:=realtime', '-p', f'rate_hz:={REALTIME_RATE}',
        '-p', f'duration:={REALTIME_SECONDS}', '-p', 'wait_for_subscribers:=2',
        '-p', 'wait_for_recorders:=1'], str(tmp_path), tag='realtime_sim')
    with client_node() as client, controller, _recorder(tmp_path, folder) as recorder:
        wait_subscribed(client.node, ['/joint_states', '/spring_torque'], 'sea_control_node')
        _wait_subscribed(client.node, ['/motor_current_command', '/controller_state'])
        with sim:
            assert sim.wait(timeout=120.0) == 0, sim.output()
        assert controller.stop() == 0, controller.output()
        code = recorder.stop(signal.SIGTERM)
    assert code == 0, recorder.output()
    assert 'Traceback' not in recorder.output() + sim.output()
    bag = _read_bag(folder)
    counts = _recorder_counts(recorder.output())
    topics = [topic for topic in SIM_TOPICS if topic != '/clock'] + [
        '/motor_current_command', '/controller_state']
    stamps = {topic: [_leading_stamp(d) for _, d in bag.by_topic(topic)] for topic in topics}
    first = {topic: values[0] if values else None for topic, values in stamps.items()}
    assert len(set(first.values())) == 1, f'first stamps [ns] per topic: {first}'
    # The simulator's topics: one message a step, every step (but what DDS reported lost).
    for topic in SIM_TOPICS[1:]:
        values = stamps[topic]
        assert values == sorted(set(values)), topic
        assert len(values) == steps or counts[topic][4] > 0, \
            f'{topic}: {len(values)} of {steps} steps, DDS reported {counts[topic][4]} lost'
    # The controller answers the steps it gets (it may miss one under load: not the recorder).
    for topic in ('/motor_current_command', '/controller_state'):
        assert len(set(stamps[topic])) >= 0.95 * steps, (topic, len(stamps[topic]))


# -- stopping: SIGINT, kill -9 ----------------------------------------------------------------

@pytest.mark.process
def test_sigint_mid_run_gives_a_complete_bag_of_the_chosen_topics(tmp_path):
    folder = tmp_path / 'sigint'
    chosen = ['/clock', '/joint_states', '/motor_current_command']
    with LockstepSession(CONFIG, 60.0, str(tmp_path), tag='sigint',
                         sim_args=WAIT_FOR_THREE) as run, \
            _recorder(tmp_path, folder, '-p', 'use_sim_time:=true', '-p', 'drain_timeout:=0.5',
                      '-p', 'topics:=[/clock, joint_states, motor_current_command]') as recorder:
        _wait_subscribed(run.client.node, ['/motor_current_command'])
        run.start_simulator()
        run.wait_until(0.3, timeout=120.0)
        code = recorder.stop(signal.SIGINT)
        assert run.sim.process.poll() is None       # stopped mid-run
    assert code == 0, recorder.output()
    assert 'Traceback' not in recorder.output()
    bag = _read_bag(folder)
    assert bag.summary is not None and bag.summary.statistics is not None
    assert sorted(c.topic for c in bag.summary.channels.values()) == chosen
    assert bag.metadata is not None
    info = bag.metadata['rosbag2_bagfile_information']
    assert info['message_count'] == len(bag.messages) == bag.summary.statistics.message_count
    counts = _recorder_counts(recorder.output())
    assert sorted(counts) == chosen
    for topic in info['topics_with_message_count']:
        name = topic['topic_metadata']['name']
        assert topic['message_count'] == counts[name][2] == len(bag.by_topic(name))
    # Every step up to the stop, none missing (but for what DDS lost and the recorder says).
    stamps = [_stamp_ns(d.header.stamp) for _, d in bag.by_topic('/joint_states')]
    assert len(stamps) >= 0.3 * 5000
    assert _every_step(stamps) or counts['/joint_states'][4] > 0
    commands = {_stamp_ns(d.header.stamp) for _, d in bag.by_topic('/motor_current_command')}
    assert set(stamps[:-10]) <= commands


@pytest.mark.process
def test_a_stalled_recorder_reports_exactly_what_dds_lost(tmp_path):
    """The recorder stopped (SIGSTOP) for 2500 steps: DDS keeps 1000 per publisher (the
    history depth of sea_ros_common.interfaces) and drops the rest; the recorder, continued,
    says how many on each topic.

    The recorder's DDS runs over UDP alone (:func:`_udp_only`). Over Fast DDS's shared memory
    (2.14) a reader process stopped for longer than the ports' health check (1 s; the 2500
    steps took 4 to 11 s of wall time) has its port declared dead, and the writers' processes
    and the continued reader each rebuild it (``SharedMemGlobal.hpp``, ``regenerate_port``);
    a writer can be left sending into a port nobody reads. In 2 of 10 runs on a loaded
    machine the recorder then got nothing more from the simulator's process (once from any
    process) and no loss either: Fast DDS's recovery from a frozen process, not the recorder.
    """
    folder = tmp_path / 'stalled'
    steps = 5000
    with LockstepSession(CONFIG, steps * PERIOD_NS * 1e-9, str(tmp_path), tag='stall',
                         recorders=1) as run, contextlib.ExitStack() as stack:
        with _udp_only(tmp_path):
            recorder = stack.enter_context(
                _recorder(tmp_path, folder, '-p', 'use_sim_time:=true'))
        _wait_subscribed(run.client.node, EARLY_TOPICS)
        run.start_simulator()
        run.wait_until(0.1, timeout=120.0)
        recorder.process.send_signal(signal.SIGSTOP)
        try:
            run.wait_until(run.sim_time() + 2500 * PERIOD_NS * 1e-9, timeout=120.0)
        finally:
            recorder.process.send_signal(signal.SIGCONT)
        assert run.sim.wait(600.0) == 0
        # It has up to 1000 samples per topic to catch up on (seen once in a full suite: not
        # stopped within 15 s of SIGINT), and a clean stop is what is tested: 60 s.
        code = recorder.stop(timeout=60.0)
    assert code == 0, recorder.output()
    counts = _recorder_counts(recorder.output())
    bag = _read_bag(folder)
    # The simulator's topics. (The stall also slows the loop itself, and the controller may
    # miss a sample for a while, so its topics are not counted here.)
    for topic in SIM_TOPICS:
        stamps = {_leading_stamp(d) for _, d in bag.by_topic(topic)}
        _, received, written, failed, lost = counts[topic]
        assert received == written == len(bag.by_topic(topic)) and failed == 0, topic
        assert 500 <= steps - len(stamps) == lost, (topic, steps - len(stamps), lost)
    assert 'messages were lost in transport, reported by DDS' in recorder.output()
    info = bag.metadata['rosbag2_bagfile_information']
    assert info['message_count'] == len(bag.messages)


@pytest.mark.process
def test_kill_9_leaves_every_complete_chunk_readable(tmp_path):
    folder = tmp_path / 'killed'
    with LockstepSession(CONFIG, 60.0, str(tmp_path), tag='kill', recorders=1) as run, \
            _recorder(tmp_path, folder, '-p', 'use_sim_time:=true') as recorder:
        _wait_subscribed(run.client.node, EARLY_TOPICS)
        run.start_simulator()
        run.wait_until(0.5, timeout=120.0)
        steps_at_kill = round(run.sim_time() * 1e9 / PERIOD_NS) + 1
        recorder.kill()
    assert recorder.process.returncode == -signal.SIGKILL
    assert os.listdir(folder) == ['killed_0.mcap']          # no metadata.yaml
    path = str(folder / 'killed_0.mcap')
    with open(path, 'rb') as handle, pytest.raises(McapError):
        list(make_reader(handle).iter_messages())            # no footer, no summary
    readable = _read_complete_chunks(path)
    decoders = DecoderFactory()
    decoded = [(channel.topic, decoders.decoder_for(channel.message_encoding, schema)(
        message.data)) for schema, channel, message in readable]
    stamps = [_stamp_ns(d.header.stamp) for topic, d in decoded if topic == '/joint_states']
    assert stamps[0] == 0 and stamps == sorted(stamps)
    assert all(stamp % PERIOD_NS == 0 for stamp in stamps)
    # Lost: the chunk being filled (64 KiB, ~75 steps of all the topics) and what was in
    # flight; the run is there from step 0 to close to the kill. How much of it depends on the
    # machine's load: with three test runs on 2 cores the recorder lagged by more than the
    # writers' 100-sample history and DDS dropped samples for it (85 % readable, seen once);
    # so this asserts the readable span, not a load-dependent share.
    last = stamps[-1] // PERIOD_NS
    assert len(stamps) >= 0.5 * steps_at_kill and steps_at_kill - last < 300, \
        f'{len(stamps)} of {steps_at_kill} steps readable, the last {last}'
    # sea_bagfile's own reader of a cut file agrees.
    from sea_bagfile.reader import read_messages
    assert [m.log_time for _, _, m in read_messages(path)] == \
        [m.log_time for _, _, m in readable]


# -- the writer alone: what a cut file keeps ---------------------------------------------------

def _synthetic_bag(folder, count, chunk_size):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from sea_bagfile.definitions import message_definition
    from sea_bagfile.writer import BagWriter
    writer = BagWriter(str(folder), chunk_size=chunk_size)
    writer.add_topic('/joint_states', message_definition('sensor_msgs/msg/JointState'), [], '')
    for k in range(count):
        msg = JointState(name=['sea_joint'], position=[float(k)])
        msg.header.stamp.nanosec = k * PERIOD_NS
        writer.write('/joint_states', k * PERIOD_NS, k * PERIOD_NS, serialize_message(msg), k + 1)
    return writer


@pytest.mark.parametrize('cut', [0.05, 0.3, 0.5, 0.77, 0.99, 'chunk end', 'chunk end - 1'])
def test_a_cut_file_keeps_exactly_its_complete_chunks(tmp_path, cut):
    from sea_bagfile.reader import read_messages
    writer = _synthetic_bag(tmp_path / 'whole', 2000, chunk_size=8192)
    writer.close()
    with open(writer.path, 'rb') as handle:
        data = handle.read()
        handle.seek(0)
        chunks = make_reader(handle).get_summary().chunk_indexes
    assert len(chunks) > 10
    ends = [c.chunk_start_offset + c.chunk_length for c in chunks]
    if isinstance(cut, float):
        size = int(cut * len(data))
    else:
        size = ends[3] - (1 if cut.endswith('- 1') else 0)
    whole = [c for c, end in zip(chunks, ends) if end <= size]
    expected = [k * PERIOD_NS for k in range(2000)
                if whole and k * PERIOD_NS <= whole[-1].message_end_time]
    path = tmp_path / 'cut.mcap'
    path.write_bytes(data[:size])
    assert [m.log_time for _, _, m in _read_complete_chunks(path)] == expected
    assert [m.log_time for _, _, m in read_messages(str(path))] == expected


def test_a_chunk_holding_data_too_long_is_written_out(tmp_path):
    writer = _synthetic_bag(tmp_path / 'slow', 3, chunk_size=1 << 20)
    size = os.path.getsize(writer.path)
    assert not writer.close_chunk_if_older(60.0) and os.path.getsize(writer.path) == size
    assert _read_complete_chunks(writer.path) == []         # still in the open chunk
    assert writer.close_chunk_if_older(0.0)
    assert os.path.getsize(writer.path) > size
    # Readable although the file is not finished (as after a kill -9).
    assert [m.sequence for _, _, m in _read_complete_chunks(writer.path)] == [1, 2, 3]
    writer.close()


# -- the node in this process: topic names, messages it cannot write --------------------------

@pytest.fixture
def ros_context():
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []
    yield context, nodes
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown(context=context)



def _spin_until(executor, condition, timeout=30.0):
    """Spin ``executor`` until ``condition()`` holds; fail after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, 'timed out'
        executor.spin_once(timeout_sec=0.01)

def _recorder_node(ros_context, folder, namespace='/', **parameters):
    from rclpy.parameter import Parameter

    from sea_bag.recorder import SeaRecorder
    context, nodes = ros_context
    node = SeaRecorder(context=context, namespace=namespace, parameter_overrides=[
        Parameter(name, value=value) for name, value in {'output': str(folder),
                                                         **parameters}.items()])
    nodes.append(node)
    return node


@pytest.mark.process
def test_default_topics_resolve_in_the_recorder_namespace(tmp_path, ros_context):
    node = _recorder_node(ros_context, tmp_path / 'ns', namespace='/left_hip')
    assert node.wanted_topics == [
        '/clock', '/parameter_events', '/rosout', '/diagnostics',
        '/left_hip/impedance_reference', '/left_hip/motor_current_command',
        '/left_hip/controller_state', '/left_hip/spring_torque', '/left_hip/external_torque',
        '/left_hip/sea_plant_sim_node/ground_truth', '/left_hip/joint_states']
    chosen = _recorder_node(ros_context, tmp_path / 'chosen', namespace='/left_hip',
                            topics=['joint_states', '/clock', '~/own'])
    assert chosen.wanted_topics == ['/left_hip/joint_states', '/clock',
                                    '/left_hip/sea_recorder/own']


@pytest.mark.process
def test_messages_that_cannot_be_written_are_counted_and_reported(tmp_path, ros_context,
                                                                 capfd, monkeypatch):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from sea_ros_common import interfaces as io
    folder = tmp_path / 'full'
    recorder = _recorder_node(ros_context, folder, topics=['joint_states'])
    source = Node('source', context=ros_context[0])
    ros_context[1].append(source)
    publisher = source.create_publisher(JointState, io.JOINT_STATES, io.LOOP_QOS)
    executor = SingleThreadedExecutor(context=ros_context[0])
    executor.add_node(recorder)
    executor.add_node(source)
    spin_until = functools.partial(_spin_until, executor)
    spin_until(lambda: publisher.get_subscription_count() > 0)
    write = recorder._bag.write
    calls = []

    def disk_full(*args):
        calls.append(args)
        if len(calls) > 30:
            raise OSError(28, 'No space left on device')
        write(*args)
    monkeypatch.setattr(recorder._bag, 'write', disk_full)
    for k in range(50):
        publisher.publish(JointState(name=['sea_joint'], position=[float(k)]))
    spin_until(lambda: recorder.received_total == 50)
    recorder.stop()
    assert recorder.counts == {'/joint_states': (50, 30, 20, 0)}
    err = capfd.readouterr().err
    assert 'a message could not be written ([Errno 28] No space left on device)' in err
    assert '/joint_states [sensor_msgs/msg/JointState]: 50 received, 30 written, ' \
        '20 not written' in err
    assert '20 messages received could not be written' in err
    bag = _read_bag(folder)
    info = bag.metadata['rosbag2_bagfile_information']
    assert info['message_count'] == 30 == len(bag.messages)
    assert info['topics_with_message_count'][0]['message_count'] == 30
    # sequence numbers count what was received: the missing ones show.
    assert [m.sequence for _, _, m, _ in bag.messages] == list(range(1, 31))


@pytest.mark.process
def test_the_joint_arrays_of_several_joints_are_recorded_and_analysed(tmp_path, ros_context):
    """The recorder is type-agnostic: the sea_msgs arrays of three joints go into the bag as
    published (mcap-ros2-support decodes them back), and the analysis reads each joint."""
    import numpy as np
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from sea_analysis.recorded_run import locate_bag, read_run
    from sea_msgs.msg import ControllerState, JointTorque
    from sea_ros_common import interfaces as io
    joints = ['hip', 'knee', 'ankle']
    folder = tmp_path / 'joints'
    recorder = _recorder_node(ros_context, folder, topics=[
        'joint_states', 'controller_state', 'spring_torque'])
    source = Node('source', context=ros_context[0])
    ros_context[1].append(source)
    publishers = {topic: source.create_publisher(kind, topic, io.LOOP_QOS) for topic, kind in (
        (io.JOINT_STATES, JointState), (io.CONTROLLER_STATE, ControllerState),
        (io.SPRING_TORQUE, JointTorque))}
    executor = SingleThreadedExecutor(context=ros_context[0])
    executor.add_node(recorder)
    executor.add_node(source)
    spin_until = functools.partial(_spin_until, executor)
    spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers.values()))
    count = 40
    for k in range(count):
        values = [0.001 * k * (n + 1) for n in range(len(joints))]
        state = JointState(name=joints, position=values, velocity=[0.0] * 3, effort=values)
        control = ControllerState(
            name=joints[::-1], reference_position=values[::-1], current_command=values[::-1],
            kpi=[100.0, 200.0, 300.0], kdi=[1.0] * 3, disturbance_estimate=[0.0] * 3,
            saturated=[False, True, False], dob_enabled=[True, False, True])
        torque = JointTorque(name=joints, torque=values)
        for msg in (state, control, torque):
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1, k * PERIOD_NS
        publishers[io.JOINT_STATES].publish(state)
        publishers[io.CONTROLLER_STATE].publish(control)
        publishers[io.SPRING_TORQUE].publish(torque)
    spin_until(lambda: recorder.received_total == 3 * count)
    recorder.stop()
    bag = _read_bag(folder)
    assert [list(d.torque) for _, d in bag.by_topic('/spring_torque')][5] == \
        pytest.approx([0.005, 0.010, 0.015])
    types = {c.topic: bag.summary.schemas[c.schema_id].name
             for c in bag.summary.channels.values()}
    assert types == {'/joint_states': 'sensor_msgs/msg/JointState',
                     '/controller_state': 'sea_msgs/msg/ControllerState',
                     '/spring_torque': 'sea_msgs/msg/JointTorque'}
    run = read_run(locate_bag(str(folder)))
    assert run.joints == tuple(joints)
    knee = run.for_joint('knee')
    assert knee.joint_states['position'] == pytest.approx(0.002 * np.arange(count))
    assert knee.controller_state['current_command'] == pytest.approx(0.002 * np.arange(count))
    assert set(knee.controller_state['kpi']) == {200.0}
    assert not knee.controller_state['dob_enabled'].any()
    assert knee.controller_state['saturated'].all()


# -- bad input ----------------------------------------------------------------------------------

@pytest.mark.process
@pytest.mark.parametrize('case', ['exists', 'no parent', 'chunk_size'])
def test_bad_output_or_parameter_is_one_line_error_exit_2(tmp_path, case):
    folder = tmp_path / 'bag'
    args = []
    if case == 'exists':
        folder.mkdir()
        expected = (f"sea_record: error: output = '{folder}': '{folder}' already exists "
                    '(a bag folder must be new)')
    elif case == 'no parent':
        folder = tmp_path / 'missing' / 'bag'
        expected = (f"sea_record: error: output = '{folder}': the parent folder "
                    f"'{folder.parent}' of '{folder}' does not exist")
    else:
        args = ['-p', 'chunk_size:=10']
        expected = 'sea_record: error: chunk_size = 10 is out of range [1024, '
    with _recorder(tmp_path, folder, *args, tag=case.replace(' ', '_')) as recorder:
        code = recorder.wait(timeout=60.0)
    lines = [line for line in recorder.output().splitlines() if line.strip()]
    assert code == 2, recorder.output()
    assert len(lines) == 1 and lines[0].startswith(expected), lines
    if case == 'exists':
        assert os.listdir(folder) == []
    else:
        assert not folder.exists()
