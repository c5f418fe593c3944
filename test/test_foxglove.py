"""The live bridge to Foxglove (sea_bringup.foxglove_bridge, ``sea_foxglove``).

Without a process: the channels' schemas and metadata, the parameter names and values both
ways, a JSON reference to a message, the command line. As processes: the bridge beside the
two nodes, driven by an independent client (Python ``websockets`` with subprotocol
``foxglove.sdk.v1``; the binary frames as the SDK's protocol defines them, foxglove/foxglove-sdk
``rust/foxglove/src/protocol``; messages decoded by mcap-ros2-support's CDR decoder over the
advertised schema): subscribe and decode, get and set parameters (one accepted, one refused
with the node's reason), a change made elsewhere, a reference from the client that the
controller takes; then bad clients, and the command line's errors.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import struct
import subprocess
import threading
import time

import pytest

from sea_bringup import foxglove_bridge as fb
from sea_bringup.processes import executable

SUBPROTOCOL = 'foxglove.sdk.v1'


# -- without a process ---------------------------------------------------------------------------

def test_every_stack_topic_has_the_bags_schema_and_says_what_it_drops():
    from sea_bagfile.definitions import message_definition
    topics = {spec.topic for spec in fb.STACK_TOPICS}
    assert {'joint_states', 'spring_torque', 'motor_current_command', 'controller_state',
            'external_torque', 'sea_plant_sim_node/ground_truth', '/clock', '/diagnostics',
            '/parameter_events', 'impedance_reference'} <= topics
    for spec in fb.STACK_TOPICS:
        schema = fb.channel_schema(spec.type_name)
        definition = message_definition(spec.type_name)
        assert (schema.name, schema.encoding) == (spec.type_name, 'ros2msg'), spec
        assert bytes(schema.data) == definition.text.encode(), spec
    state = fb.channel_schema('sea_msgs/msg/ControllerState')
    assert b'MSG: std_msgs/Header' in bytes(state.data)
    assert b'MSG: builtin_interfaces/Time' in bytes(state.data)
    loop = fb.channel_metadata(fb.TopicSpec('joint_states', 'sensor_msgs/msg/JointState'), 50.0)
    assert loop['sampling_rate_hz'] == '50' and loop['every_message'] == 'false'
    assert '1 in 100' in loop['sampling'] and 'not relayed' in loop['sampling']
    events = fb.channel_metadata(fb.TopicSpec('/diagnostics', 'x/msg/Y', every=True), 100.0)
    assert events['every_message'] == 'true' and f'{fb.EVENT_DEPTH}' in events['sampling']
    with pytest.raises(LookupError, match='no message definition'):
        fb.channel_schema('sea_msgs/msg/NoSuchType')


def test_build_channels_gives_cdr_channels_with_metadata():
    import foxglove
    context = foxglove.Context()
    channels = fb.build_channels(
        [fb.TopicSpec('/a_topic', 'sea_msgs/msg/JointTorque'),
         ('/b_topic', 'sensor_msgs/msg/JointState')], rate_hz=25.0, context=context)
    assert set(channels) == {'/a_topic', '/b_topic'}
    a, b = channels['/a_topic'], channels['/b_topic']
    assert a.message_encoding == b.message_encoding == 'cdr'
    assert a.schema_name() == 'sea_msgs/msg/JointTorque'
    assert a.metadata()['sampling_rate_hz'] == '25'
    assert b.metadata() == {'ros_type': 'sensor_msgs/msg/JointState'}


@pytest.mark.parametrize('full, node, name', [
    ('/sea_control_node.Kpi', '/sea_control_node', 'Kpi'),
    ('/sea_control_node.nominal.Jm', '/sea_control_node', 'nominal.Jm'),
    ('/left/sea_control_node.hip.Kpi', '/left/sea_control_node', 'hip.Kpi'),
])
def test_parameter_names_as_foxglove_bridge_spells_them(full, node, name):
    assert fb.split_parameter_name(full) == (node, name)
    assert fb.parameter_name(node, name) == full


@pytest.mark.parametrize('bad', ['Kpi', 'sea_control_node.Kpi', '/sea_control_node.', '/.Kpi',
                                 ''])
def test_a_parameter_name_without_its_node_is_refused_with_the_name(bad):
    with pytest.raises(fb.ParameterValueError, match='is not named /<node>.<parameter>'):
        fb.split_parameter_name(bad)


def test_parameter_values_both_ways_keep_their_types():
    import foxglove
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.msg import ParameterValue
    cases = [
        (ParameterValue(type=T.PARAMETER_DOUBLE, double_value=100.0), 100.0,
         foxglove.ParameterType.Float64),
        (ParameterValue(type=T.PARAMETER_BOOL, bool_value=True), True, None),
        (ParameterValue(type=T.PARAMETER_INTEGER, integer_value=3), 3, None),
        (ParameterValue(type=T.PARAMETER_STRING, string_value='hip'), 'hip', None),
        (ParameterValue(type=T.PARAMETER_STRING_ARRAY, string_array_value=['hip', 'knee']),
         ['hip', 'knee'], None),
        (ParameterValue(type=T.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0, 2.5]),
         [1.0, 2.5], foxglove.ParameterType.Float64Array),
    ]
    for ros, native, hint in cases:
        parameter = fb.to_foxglove_parameter('/n.p', ros)
        assert parameter.name == '/n.p' and parameter.get_value() == native, ros
        assert parameter.type == hint, ros
        back = fb.to_ros_value('/n.p', native, ros.type)
        assert back == ros, (back, ros)
    assert fb.to_foxglove_parameter('/n.p', ParameterValue()) is None     # not set
    # The app's JSON does not tell 150 from 150.0: a whole number for a double is the double.
    assert fb.to_ros_value('/n.Kpi', 150, T.PARAMETER_DOUBLE).double_value == 150.0


@pytest.mark.parametrize('value, kind, what', [
    ('abc', 3, "/n.p = 'abc': a str for a parameter of type double"),
    (True, 3, '/n.p = True: a bool for a parameter of type double'),
    (1.5, 2, '/n.p = 1.5: a float for a parameter of type integer'),
    (1, 1, '/n.p = 1: a int for a parameter of type bool'),
    ([1.0, 'x'], 8, "a list for a parameter of type double array"),
    (2 ** 70, 2, 'a int for a parameter of type integer'),
    (None, 3, 'a NoneType for a parameter of type double'),
])
def test_a_value_of_the_wrong_type_is_refused_naming_both(value, kind, what):
    with pytest.raises(fb.ParameterValueError, match='not set'):
        fb.to_ros_value('/n.p', value, kind)
    try:
        fb.to_ros_value('/n.p', value, kind)
    except fb.ParameterValueError as error:
        assert what in str(error)


def test_a_json_reference_becomes_the_message_and_bad_ones_name_the_field():
    from sea_msgs.msg import ImpedanceReference
    msg = fb.message_from_json(ImpedanceReference,
                               b'{"position": [0.05], "header": {"stamp": {"sec": 2}}}')
    assert list(msg.position) == [0.05] and msg.header.stamp.sec == 2 and list(msg.name) == []
    msg = fb.message_from_json(ImpedanceReference, {'name': ['hip'], 'position': [1]})
    assert list(msg.name) == ['hip'] and list(msg.position) == [1.0]
    for data, what in [(b'{"position": 0.05}', 'position: 0.05 is not a list'),
                       (b'{"position": ["a"]}', "position[0]: 'a' is not a number"),
                       (b'{"postion": [0.05]}', 'postion: no such field of ImpedanceReference'),
                       (b'{"header": {"stamp": {"sec": 1.5}}}',
                        'header.stamp.sec: 1.5 is not an integer'),
                       (b'{"header": {"stamp": {"sec": 4294967296}}}', 'header.stamp.sec'),
                       (b'[1, 2]', 'is not an object'),
                       (b'\xff{', 'not JSON'), (b'{"position": [0.05]', 'not JSON')]:
        with pytest.raises(fb.MessageJsonError, match='.') as caught:
            fb.message_from_json(ImpedanceReference, data)
        assert what in str(caught.value), (data, str(caught.value))


def test_command_line_defaults_and_one_line_errors():
    options = fb.parse_args([])
    assert (options.host, options.port, options.rate_hz) == ('127.0.0.1', 8765, 100.0)
    assert options.nice == 10 and fb.parse_args(['--nice', '0']).nice == 0
    options = fb.parse_args(['--host', '0.0.0.0', '--port', '0', '--rate-hz', '30'])
    assert (options.host, options.port, options.rate_hz) == ('0.0.0.0', 0, 30.0)
    for argv, what in [(['--rate-hz', '0'], '--rate-hz: 0 must be > 0'),
                       (['--rate-hz', 'nan'], 'must be > 0'),
                       (['--rate-hz', 'fast'], "invalid _rate value: 'fast'"),
                       (['--port', '70000'], '70000 must be in 0..65535'),
                       (['--nice', '-5'], '-5 must be in 0..19'),
                       (['--bogus'], 'unrecognized arguments: --bogus')]:
        with pytest.raises(ValueError) as caught:
            fb.parse_args(argv)
        assert what in str(caught.value) and '\n' not in str(caught.value), argv
    assert fb.is_loopback('127.0.0.1') and fb.is_loopback('localhost') and fb.is_loopback('::1')
    assert not fb.is_loopback('0.0.0.0') and not fb.is_loopback('192.168.1.4')


def test_the_bench_alternates_its_runs_abba():
    from sea_bringup.bench.foxglove import _pairs
    assert list(_pairs(2)) == [(0, False), (0, True), (1, True), (1, False)]
    assert list(_pairs(1)) == [(0, False), (0, True)]
    assert [kind for _, kind in _pairs(2, 'abc')] == list('abccba')


# -- an independent client -----------------------------------------------------------------------

class Client:
    """A Foxglove WebSocket client written from the protocol, not the SDK: JSON ops as text
    frames, message data as binary frames (opcode 1: u32 subscription id, u64 log time
    [ns], payload; opcode 2: u64 server time [ns]; client opcode 1: u32 channel id, payload;
    all little-endian)."""

    def __init__(self, port: int, reading: bool = True, **kwargs):
        from websockets.sync.client import connect
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(
            f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL], open_timeout=20,
            max_size=None, **kwargs))
        self.ops = []
        self.messages = {}       # subscription id -> [(log time, payload)]
        self.times = []
        self.lock = threading.Lock()
        self.closed = None
        self.thread = None
        if reading:
            self.thread = threading.Thread(target=self._read, daemon=True)
            self.thread.start()

    def _read(self):
        try:
            for frame in self.ws:
                with self.lock:
                    if isinstance(frame, str):
                        self.ops.append(json.loads(frame))
                    elif frame[0] == 1:
                        sub, log_time = struct.unpack_from('<IQ', frame, 1)
                        self.messages.setdefault(sub, []).append((log_time, frame[13:]))
                    elif frame[0] == 2:
                        self.times.append(struct.unpack_from('<Q', frame, 1)[0])
        except Exception as error:   # noqa: BLE001 - the test looks at it
            self.closed = error

    def send(self, **op):
        self.ws.send(json.dumps(op))

    def send_binary(self, data: bytes):
        self.ws.send(data)

    def wait_op(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                for op in self.ops:
                    if predicate(op):
                        return op
            time.sleep(0.02)
        with self.lock:
            seen = [op.get('message', op.get('op')) for op in self.ops]
        raise AssertionError(f'no {what} within {timeout} s (ops seen: {seen})')

    def channels(self) -> dict:
        """topic -> advertised channel."""
        with self.lock:
            return {c['topic']: c for op in self.ops if op.get('op') == 'advertise'
                    for c in op['channels']}

    def count(self, sub: int) -> int:
        with self.lock:
            return len(self.messages.get(sub, []))

    def latest(self, sub: int):
        with self.lock:
            entries = self.messages.get(sub, [])
            return entries[-1] if entries else None

    def close(self):
        self._stack.close()
        if self.thread is not None:
            self.thread.join(5.0)


def decoder(channel: dict):
    """mcap-ros2-support's decoder of the advertised ros2msg schema."""
    from mcap_ros2._dynamic import generate_dynamic
    assert channel['encoding'] == 'cdr' and channel['schemaEncoding'] == 'ros2msg', channel
    return generate_dynamic(channel['schemaName'], channel['schema'])[channel['schemaName']]


def bridge_process(tmp_path, tag='bridge', *arguments):
    from sea_bringup.processes import NodeProcess
    return NodeProcess('sea_bringup', 'sea_foxglove', [], tmp_path, tag=tag,
                       arguments=['--port', '0', *arguments])


def served_port(process, timeout: float = 60.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with open(process.stdout_path, encoding='utf-8') as handle:
            for line in handle:
                if 'serving ws://' in line:
                    return int(line.split('ws://', 1)[1].split()[0].rsplit(':', 1)[1])
        assert process.is_running(), process.output()
        time.sleep(0.05)
    raise AssertionError(f'the bridge did not serve within {timeout} s: {process.output()}')


def wait(condition, timeout: float, what: str, period: float = 0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(period)
    raise AssertionError(f'{what}: not within {timeout} s')


def subscribe_all(client: Client) -> dict:
    """Subscribe to every advertised channel; topic -> subscription id (= channel id)."""
    channels = client.channels()
    client.send(op='subscribe', subscriptions=[{'id': c['id'], 'channelId': c['id']}
                                               for c in channels.values()])
    return {topic: c['id'] for topic, c in channels.items()}


def parameter_values(client: Client, request_id: str, timeout: float = 20.0) -> dict:
    op = client.wait_op(lambda o: o.get('op') == 'parameterValues' and o.get('id') == request_id,
                        timeout, f'parameterValues {request_id}')
    return {p['name']: p.get('value') for p in op['parameters']}


# The simulator paced at 0.2 x real time (1,000 steps/s at 5 kHz): sim time, /clock, and room
# on a 2-core machine for the bridge, the client and other tests.
PACED = ('-p', 'real_time_factor:=0.2', '-p', 'duration:=600.0')


@pytest.mark.process
def test_a_client_sees_the_loop_sets_gains_and_sends_a_reference(tmp_path):
    from rclpy.serialization import serialize_message
    from sea_msgs.msg import ImpedanceReference
    from ros_harness import controller_process, sim_process
    from sea_bringup.client import Parameters, client_node
    with controller_process(tmp_path, 'controller') as controller, \
            bridge_process(tmp_path) as bridge, \
            sim_process(tmp_path, 'sim', *PACED) as sim:
        port = served_port(bridge)
        client = Client(port)
        try:
            client.wait_op(lambda o: o.get('op') == 'serverInfo', 20.0, 'serverInfo')
            info = next(o for o in client.ops if o.get('op') == 'serverInfo')
            assert {'clientPublish', 'parameters', 'time'} <= set(info['capabilities'])
            wait(lambda: '/controller_state' in client.channels(), 20.0, 'advertise')
            channels = client.channels()
            assert {'/joint_states', '/spring_torque', '/motor_current_command',
                    '/controller_state', '/external_torque', '/sea_plant_sim_node/ground_truth',
                    '/clock', '/diagnostics', '/parameter_events',
                    '/impedance_reference'} <= set(channels)
            assert channels['/controller_state']['schemaName'] == 'sea_msgs/msg/ControllerState'
            assert 'not relayed' in channels['/joint_states']['metadata']['sampling']
            # No DDS reader of a loop topic while no client subscribes to its channel.
            with client_node() as tn:
                graph = tn.node
                assert graph.count_subscribers('/controller_state') == 0
                subs = subscribe_all(client)
                wait(lambda: graph.count_subscribers('/controller_state') == 1, 20.0,
                     'the bridge subscribing to controller_state')
                client.send(op='unsubscribe', subscriptionIds=[subs['/external_torque']])
                wait(lambda: graph.count_subscribers('/external_torque') == 0, 20.0,
                     'the bridge unsubscribing from external_torque')
            state_sub = subs['/controller_state']
            decode_state = decoder(channels['/controller_state'])

            # Every loop topic decodes with the advertised schema; /clock drives the time op.
            for topic in ('/joint_states', '/spring_torque', '/motor_current_command',
                          '/controller_state', '/clock', '/sea_plant_sim_node/ground_truth'):
                wait(lambda: client.count(subs[topic]) > 0, 60.0, f'a message on {topic}')
                decoder(channels[topic])(client.latest(subs[topic])[1])
            joints = decoder(channels['/joint_states'])(client.latest(subs['/joint_states'])[1])
            assert len(joints.position) == 1
            wait(lambda: len(client.times) > 0, 10.0, 'a time op')
            # Sim time (the run's 600 s at most), not the wall clock's 1.7e18 ns: the server
            # time and the messages' log times follow /clock.
            assert 0 <= client.times[-1] < 600 * 10 ** 9, client.times[-1]
            # (A message the bridge took before its first /clock has the wall clock's time.)
            wait(lambda: client.latest(subs['/controller_state'])[0] < 600 * 10 ** 9, 10.0,
                 'a controller_state at sim time')
            # At most the display rate: 100 per second of the loop's 5,000 (1,000 paced).
            before, start = client.count(subs['/joint_states']), time.monotonic()
            time.sleep(2.0)
            per_s = (client.count(subs['/joint_states']) - before) / (time.monotonic() - start)
            assert 1.0 < per_s <= 130.0, per_s

            # The parameters: every node's, named /node.parameter.
            client.send(op='getParameters', parameterNames=[], id='all')
            values = parameter_values(client, 'all')
            assert values['/sea_control_node.Kpi'] == 100.0
            assert '/sea_plant_sim_node.rate_hz' in values
            assert not any(name.startswith('/sea_foxglove') for name in values)
            client.send(op='subscribeParameterUpdates',
                        parameterNames=['/sea_control_node.Kpi', '/sea_control_node.Kdi'])

            # An accepted set, then a refused one: unstable, the value stays, the reason shown.
            client.send(op='setParameters', id='ok',
                        parameters=[{'name': '/sea_control_node.Kpi', 'value': 150.0,
                                     'type': 'float64'}])
            assert parameter_values(client, 'ok')['/sea_control_node.Kpi'] == 150.0
            client.send(op='setParameters', id='bad',
                        parameters=[{'name': '/sea_control_node.Kpi', 'value': 1.0e5,
                                     'type': 'float64'}])
            assert parameter_values(client, 'bad')['/sea_control_node.Kpi'] == 150.0
            status = client.wait_op(lambda o: o.get('op') == 'status'
                                    and 'Kpi' in o.get('message', ''), 20.0, 'a status')
            assert 'refused' in status['message'] and 'unstable' in status['message'], status
            wait(lambda: decode_state(client.latest(state_sub)[1]).kpi[0] == 150.0, 20.0,
                 'controller_state with Kpi 150')

            # A change made elsewhere (ros2 param set) reaches the subscribed client.
            with client_node() as tn:
                result = Parameters(tn, '/sea_control_node').set(Kdi=8.0)[0]
                assert result.successful, result.reason
            client.wait_op(lambda o: o.get('op') == 'parameterValues' and any(
                p['name'] == '/sea_control_node.Kdi' and p.get('value') == 8.0
                for p in o['parameters']), 20.0, 'the Kdi change pushed')

            # References: a json one, then a cdr one; controller_state takes each.
            client.send(op='advertise', channels=[
                {'id': 7, 'topic': '/impedance_reference', 'encoding': 'json',
                 'schemaName': 'sea_msgs/msg/ImpedanceReference'},
                {'id': 8, 'topic': '/impedance_reference', 'encoding': 'cdr',
                 'schemaName': 'sea_msgs/msg/ImpedanceReference', 'schemaEncoding': 'ros2msg',
                 'schema': channels['/impedance_reference']['schema']}])
            time.sleep(0.5)
            client.send_binary(b'\x01' + struct.pack('<I', 7) + b'{"position": [0.05]}')
            wait(lambda: decode_state(client.latest(state_sub)[1]).reference_position[0] == 0.05,
                 30.0, 'the controller taking the json reference')
            raw = serialize_message(ImpedanceReference(position=[-0.05]))
            client.send_binary(b'\x01' + struct.pack('<I', 8) + raw)
            wait(lambda: decode_state(client.latest(state_sub)[1]).reference_position[0]
                 == -0.05, 30.0, 'the controller taking the cdr reference')
            assert client.closed is None
        finally:
            client.close()
        assert bridge.is_running() and controller.is_running() and sim.is_running()
        assert bridge.stop() == 0, bridge.output()
    assert 'Traceback' not in bridge.output()


@pytest.mark.process
def test_bad_clients_stop_neither_the_bridge_nor_the_loop(tmp_path):
    from ros_harness import controller_process, sim_process
    with controller_process(tmp_path, 'controller') as controller, \
            bridge_process(tmp_path) as bridge, \
            sim_process(tmp_path, 'sim', *PACED) as sim:
        port = served_port(bridge)
        # A client that subscribes to everything and never reads: the server's queue for it
        # fills (websockets stops reading once its 1-frame buffer is full).
        stalled = Client(port, reading=False, max_queue=1)
        stalled_channels = {}
        for _ in range(100):
            try:
                frame = stalled.ws.recv(timeout=5.0)
            except TimeoutError:
                break
            op = json.loads(frame) if isinstance(frame, str) else {}
            if op.get('op') == 'advertise':
                stalled_channels.update({c['topic']: c for c in op['channels']})
                break
        stalled.send(op='subscribe', subscriptions=[{'id': c['id'], 'channelId': c['id']}
                                                    for c in stalled_channels.values()])
        client = Client(port)
        try:
            wait(lambda: '/controller_state' in client.channels(), 20.0, 'advertise')
            subs = subscribe_all(client)
            wait(lambda: client.count(subs['/controller_state']) > 0, 60.0, 'the loop running')
            for text in ('not json', '{"op": "noSuchOp"}', '{"op": "subscribe"}',
                         json.dumps({'op': 'subscribe',
                                     'subscriptions': [{'id': 900, 'channelId': 12345}]}),
                         json.dumps({'op': 'unsubscribe', 'subscriptionIds': [4242]}),
                         json.dumps({'op': 'getParameters', 'parameterNames': ['Kpi',
                                     '/no_such_node.x'], 'id': 'g'}),
                         json.dumps({'op': 'setParameters', 'id': 's1', 'parameters': [
                             {'name': '/sea_control_node.Kpi', 'value': 'abc'},
                             {'name': '/sea_control_node.dob_enabled', 'value': 3},
                             {'name': '/sea_control_node.no_such', 'value': 1.0},
                             {'name': 'nonode', 'value': 1.0}]}),
                         json.dumps({'op': 'advertise', 'channels': [
                             {'id': 1, 'topic': '/motor_current_command', 'encoding': 'json',
                              'schemaName': 'sea_msgs/msg/MotorCurrentCommand'},
                             {'id': 2, 'topic': '/impedance_reference', 'encoding': 'protobuf',
                              'schemaName': 'sea_msgs/msg/ImpedanceReference'},
                             {'id': 3, 'topic': '/impedance_reference', 'encoding': 'json',
                              'schemaName': 'std_msgs/msg/String'},
                             {'id': 4, 'topic': '/impedance_reference', 'encoding': 'cdr',
                              'schemaName': 'sea_msgs/msg/ImpedanceReference'},
                             {'id': 5, 'topic': '/impedance_reference', 'encoding': 'json',
                              'schemaName': 'sea_msgs/msg/ImpedanceReference'}]})):
                client.ws.send(text)
            time.sleep(0.5)
            for data in (b'\x01' + struct.pack('<I', 4) + b'\x00\x01\x00\x00\xff\xff\xff\x7f',
                         b'\x01' + struct.pack('<I', 4) + os.urandom(64),
                         b'\x01' + struct.pack('<I', 5) + b'{"position": "high"}',
                         b'\x01' + struct.pack('<I', 5) + b'\xff\xfe',
                         b'\x01' + struct.pack('<I', 1) + b'{"current": [100.0]}',
                         b'\x01' + struct.pack('<I', 99) + b'{}',
                         b'\x01\x02', b'', b'\xee' * 10):
                client.send_binary(data)
            status = client.wait_op(lambda o: o.get('op') == 'status'
                                    and "'abc'" in o.get('message', ''), 20.0, 'the type status')
            assert 'a str for a parameter of type double' in status['message'], status
            values = parameter_values(client, 's1')
            assert values.get('/sea_control_node.Kpi') == 100.0, values
            # A hundred connects and disconnects, half of them without a close handshake.
            from websockets.sync.client import connect
            for index in range(100):
                with connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                             open_timeout=20) as other:
                    if index % 2:
                        other.socket.close()
            # A raw TCP connection that never finishes the handshake, and one without the
            # subprotocol: the server refuses them and goes on.
            raw = socket.create_connection(('127.0.0.1', port))
            raw.sendall(b'GET / HTTP/1.1\r\n')
            with pytest.raises(Exception):
                with connect(f'ws://127.0.0.1:{port}', open_timeout=10) as other:
                    other.recv(timeout=5)
            raw.close()
            # The loop and the relay go on: new controller states and a fresh client's params.
            seen = client.count(subs['/controller_state'])
            wait(lambda: client.count(subs['/controller_state']) > seen + 10, 30.0,
                 'controller states after the bad clients')
            fresh = Client(port)
            try:
                fresh.send(op='getParameters', parameterNames=['/sea_control_node.Kpi'], id='f')
                assert parameter_values(fresh, 'f') == {'/sea_control_node.Kpi': 100.0}
            finally:
                fresh.close()
        finally:
            client.close()
            stalled.ws.socket.close()
            stalled.close()
        assert bridge.is_running() and controller.is_running() and sim.is_running()
        assert bridge.stop() == 0, bridge.output()
    assert 'Traceback' not in bridge.output()


@pytest.mark.process
def test_command_line_errors_are_one_line_and_exit_2(tmp_path):
    program = executable('sea_bringup', 'sea_foxglove')
    taken = socket.socket()
    taken.bind(('127.0.0.1', 0))
    taken.listen()
    port = taken.getsockname()[1]
    try:
        for arguments, what in [(['--rate-hz', '0'], '--rate-hz: 0 must be > 0'),
                                (['--port', '-1'], '-1 must be in 0..65535'),
                                (['--colour', 'red'], 'unrecognized arguments: --colour red'),
                                (['--port', str(port)], f'cannot serve on 127.0.0.1:{port}')]:
            done = subprocess.run([program, *arguments], capture_output=True, text=True,
                                  timeout=60, env=os.environ.copy())
            lines = done.stderr.strip().splitlines()
            assert done.returncode == 2, (arguments, done.stderr)
            assert len(lines) == 1 and lines[0].startswith('sea_foxglove: error: '), lines
            assert what in lines[0], (arguments, lines)
    finally:
        taken.close()
    # --host exposes it, with the warning.
    with bridge_process(tmp_path, 'exposed', '--host', '0.0.0.0') as exposed:
        served_port(exposed)
        assert exposed.stop(signal.SIGTERM) == 0
    assert 'has no authentication' in exposed.output()
