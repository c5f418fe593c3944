"""sea_foxglove: the stack live in the Foxglove app, over the SDK's WebSocket server.

``ros2 run sea_bringup sea_foxglove [--host HOST] [--port PORT] [--rate-hz HZ] [--nice N]``
serves (``--bag BAG`` serves a recorded bag instead: :mod:`sea_bringup.foxglove_playback`)

- **the stack's topics** (:data:`STACK_TOPICS`) as Foxglove channels with message encoding
  ``cdr`` and the ``ros2msg`` schema a rosbag2 MCAP bag stores for the type (every nested
  definition: :func:`sea_bagfile.definitions.message_definition`), relayed as the serialized
  bytes. The loop's topics run at up to 5 kHz, more than a browser draws and more than a Python
  process should take one message at a time: while a client subscribes to its channel, each
  is read by a keep-last depth-1, best-effort subscription that is never spun (no callback
  per message); a timer takes the newest sample of each at ``--rate-hz`` (default 100 Hz),
  and the samples in between are not relayed. The event topics (/parameter_events,
  /diagnostics, /rosout, impedance_reference) keep every message up to :data:`EVENT_DEPTH`
  between two takes. Each channel's metadata says which
  (``sampling``). With /clock running the server time (the Time capability) is the latest sim
  time, and the relayed messages carry it as their log time; without it, the wall clock.
- **every node's parameters** (the Parameters capability), named as foxglove_bridge names them:
  the node's full name, ``.``, the parameter (``/sea_control_node.Kpi``). A set goes through
  the node's ``set_parameters`` service as ``ros2 param set`` does; a refusal leaves the value
  and the node's reason goes to the app as a status message; a change made elsewhere reaches
  the app through /parameter_events.
- **references from the app** (the ClientPublish capability): a client channel on
  ``impedance_reference`` of type ``sea_msgs/msg/ImpedanceReference``, ``cdr`` (the bytes
  published as they are once they deserialize) or ``json`` (converted to the message).

It binds to 127.0.0.1; ``--host`` exposes it to a network, and the protocol has no
authentication. The app: Open connection, Foxglove WebSocket, ``ws://127.0.0.1:8765``. A DDS
reader wakes for every sample of its topic whatever the display rate, so the bridge runs at
nice 10 (``--nice``): the loop's processes go first.

The parts that need no ROS graph (channel schemas, parameter conversion, JSON to message, the
command line) are plain functions, tested without a node; :class:`SeaFoxgloveBridge` wires them to rclpy and the
SDK. :func:`build_channels` is also what a bag's playback uses for its channels.
"""

from __future__ import annotations

import argparse
import base64
import ipaddress
import json
import math
import os
import queue
import sys
import threading
import time
from dataclasses import dataclass

__all__ = ['TopicSpec', 'STACK_TOPICS', 'CLIENT_TOPICS', 'EVENT_DEPTH', 'DEFAULT_PORT',
           'DEFAULT_RATE_HZ', 'PROTOCOL_WARNING', 'channel_schema', 'channel_metadata',
           'build_channel', 'build_channels', 'split_parameter_name', 'parameter_name',
           'to_foxglove_parameter', 'to_ros_value', 'ParameterValueError',
           'message_from_json', 'MessageJsonError', 'parse_args', 'is_loopback',
           'SeaFoxgloveBridge', 'main']

PROGRAM = 'sea_foxglove'
NODE_NAME = 'sea_foxglove'
DEFAULT_PORT = 8765
DEFAULT_HOST = '127.0.0.1'
DEFAULT_RATE_HZ = 100.0
#: The bridge's niceness: its DDS readers wake for every sample of the topics watched (a
#: subscription cannot be told to deliver fewer), and at nice 0 those wake-ups compete with
#: the loop's processes on equal terms.
DEFAULT_NICE = 10
MAX_RATE_HZ = 1000.0
#: Messages an event topic keeps between two takes (at 100 Hz: 0.5 s of a 200/s burst).
EVENT_DEPTH = 100
#: [s] a parameter service call may take before the app is told it timed out.
SERVICE_TIMEOUT = 3.0
PROTOCOL_WARNING = ('the Foxglove WebSocket protocol has no authentication: whoever reaches '
                    '{host}:{port} reads every topic, sets parameters and sends references')


@dataclass(frozen=True)
class TopicSpec:
    """A topic the bridge relays.

    Attributes
    ----------
    topic : str
        As the stack names it (relative names resolve in the bridge's namespace).
    type_name : str
        ``pkg/msg/Type``.
    every : bool
        False: the newest sample at the display rate (the loop's streams); True: every
        message, up to :data:`EVENT_DEPTH` between two takes (events).
    """

    topic: str
    type_name: str
    every: bool = False


def _stack_topics() -> tuple[TopicSpec, ...]:
    from sea_ros_common import interfaces as io
    return (
        TopicSpec(io.JOINT_STATES, 'sensor_msgs/msg/JointState'),
        TopicSpec(io.SPRING_TORQUE, 'sea_msgs/msg/JointTorque'),
        TopicSpec(io.MOTOR_CURRENT_COMMAND, 'sea_msgs/msg/MotorCurrentCommand'),
        TopicSpec(io.CONTROLLER_STATE, 'sea_msgs/msg/ControllerState'),
        TopicSpec(io.EXTERNAL_TORQUE, 'sea_msgs/msg/JointTorque'),
        TopicSpec(f'sea_plant_sim_node/{io.GROUND_TRUTH[2:]}', 'sea_msgs/msg/PlantGroundTruth'),
        TopicSpec(io.CLOCK, 'rosgraph_msgs/msg/Clock'),
        TopicSpec(io.IMPEDANCE_REFERENCE, 'sea_msgs/msg/ImpedanceReference', every=True),
        TopicSpec(io.DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', every=True),
        TopicSpec('/parameter_events', 'rcl_interfaces/msg/ParameterEvent', every=True),
        TopicSpec('/rosout', 'rcl_interfaces/msg/Log', every=True),
    )


#: The stack's topics (sea_ros_common.interfaces), the simulator's ground truth, /clock,
#: /diagnostics, /parameter_events and /rosout.
STACK_TOPICS = _stack_topics()
#: Topics a client may publish on, with their type: the references only (a client that
#: commanded currents would fight the controller).
CLIENT_TOPICS = {'impedance_reference': 'sea_msgs/msg/ImpedanceReference'}


# -- channels ------------------------------------------------------------------------------------

def channel_schema(type_name: str):
    """The ``foxglove.Schema`` of ``type_name``: the definition rosbag2 stores in a bag.

    Raises
    ------
    LookupError
        When no .msg/.idl definition of the type is installed.
    """
    import foxglove
    from sea_bagfile.definitions import message_definition
    definition = message_definition(type_name)
    if definition.encoding == 'unknown':
        raise LookupError(f'no message definition of {type_name!r} is installed')
    return foxglove.Schema(name=type_name, encoding=definition.encoding,
                           data=definition.text.encode('utf-8'))


def channel_metadata(spec: TopicSpec, rate_hz: float) -> dict[str, str]:
    """What a channel says about its sampling (Foxglove channel metadata: strings only)."""
    if spec.every:
        sampling = (f'every message, taken {rate_hz:g} times a second from a keep-last '
                    f'{EVENT_DEPTH} reliable reader: more than {EVENT_DEPTH} between two '
                    'takes drops the oldest')
    else:
        sampling = (f'the newest sample, {rate_hz:g} times a second at most (keep-last 1, '
                    'best effort): the samples in between are not relayed (a 5 kHz loop '
                    f'shows 1 in {5000.0 / rate_hz:g})')
    return {'ros_type': spec.type_name, 'sampling': sampling,
            'sampling_rate_hz': f'{rate_hz:g}', 'every_message': str(spec.every).lower()}


def build_channel(topic: str, type_name: str, *, schema=None, metadata=None, context=None):
    """A ``foxglove.Channel`` of ``topic`` with ``cdr`` messages and the type's schema.

    Parameters
    ----------
    topic : str
        The channel's topic (a fully qualified ROS name).
    type_name : str
        ``pkg/msg/Type``.
    schema : foxglove.Schema, optional
        The schema (a bag's own); default :func:`channel_schema` of ``type_name``.
    metadata : dict of str to str, optional
    context : foxglove.Context, optional
        The SDK context (default: the global one).
    """
    import foxglove
    return foxglove.Channel(topic, schema=schema or channel_schema(type_name),
                            message_encoding='cdr', metadata=metadata, context=context)


def build_channels(topics, *, rate_hz: float | None = None, context=None) -> dict:
    """Channels for ``topics``: ``{topic: foxglove.Channel}``.

    Parameters
    ----------
    topics : iterable of TopicSpec or of (topic, type_name)
        Fully qualified names. A :class:`TopicSpec` with ``rate_hz`` given gets the sampling
        metadata (:func:`channel_metadata`); a pair gets ``ros_type`` only.
    rate_hz : float, optional
        [Hz] the display rate the relay takes samples at.
    context : foxglove.Context, optional
    """
    channels = {}
    for entry in topics:
        if isinstance(entry, TopicSpec):
            topic, type_name = entry.topic, entry.type_name
            metadata = (channel_metadata(entry, rate_hz) if rate_hz is not None
                        else {'ros_type': type_name})
        else:
            topic, type_name = entry
            metadata = {'ros_type': type_name}
        channels[topic] = build_channel(topic, type_name, metadata=metadata, context=context)
    return channels


# -- parameters ----------------------------------------------------------------------------------

class ParameterValueError(ValueError):
    """A value from a client that the parameter's type cannot take."""


def parameter_name(node: str, name: str) -> str:
    """``/sea_control_node.Kpi``: the node's full name, ``.``, the parameter (foxglove_bridge's
    convention, ``ros/src/foxglove_bridge/src/parameter_interface.cpp`` of foxglove-sdk)."""
    return f'{node}.{name}'


def split_parameter_name(full: str) -> tuple[str, str]:
    """``('/sea_control_node', 'nominal.Jm')`` of ``/sea_control_node.nominal.Jm``: node names
    hold no ``.``, parameter names may.

    Raises
    ------
    ParameterValueError
        When ``full`` is not ``/<node>.<parameter>``.
    """
    node, dot, name = full.partition('.')
    if not dot or not name or not node.startswith('/') or len(node) < 2:
        raise ParameterValueError(f'parameter {full!r} is not named /<node>.<parameter> '
                                  '(e.g. /sea_control_node.Kpi)')
    return node, name


def to_foxglove_parameter(full_name: str, value):
    """A ``foxglove.Parameter`` of an ``rcl_interfaces/msg/ParameterValue`` (None when not set).

    Doubles carry the Float64 type hint, so that a whole-valued 100.0 stays a double in the
    app; byte arrays the ByteArray hint.
    """
    import foxglove
    from rcl_interfaces.msg import ParameterType as T
    kind = value.type
    hint = foxglove.ParameterType
    if kind == T.PARAMETER_NOT_SET:
        return None
    if kind == T.PARAMETER_BOOL:
        return foxglove.Parameter(full_name, value=bool(value.bool_value))
    if kind == T.PARAMETER_INTEGER:
        return foxglove.Parameter(full_name, value=int(value.integer_value))
    if kind == T.PARAMETER_DOUBLE:
        return foxglove.Parameter(full_name, value=float(value.double_value), type=hint.Float64)
    if kind == T.PARAMETER_STRING:
        return foxglove.Parameter(full_name, value=str(value.string_value))
    if kind == T.PARAMETER_BYTE_ARRAY:
        return foxglove.Parameter(full_name, value=bytes(b[0] if isinstance(b, bytes) else b
                                                         for b in value.byte_array_value))
    if kind == T.PARAMETER_BOOL_ARRAY:
        return foxglove.Parameter(full_name, value=[bool(v) for v in value.bool_array_value])
    if kind == T.PARAMETER_INTEGER_ARRAY:
        return foxglove.Parameter(full_name, value=[int(v) for v in value.integer_array_value])
    if kind == T.PARAMETER_DOUBLE_ARRAY:
        return foxglove.Parameter(full_name, value=[float(v) for v in value.double_array_value],
                                  type=hint.Float64Array)
    if kind == T.PARAMETER_STRING_ARRAY:
        return foxglove.Parameter(full_name, value=[str(v) for v in value.string_array_value])
    return None


_TYPE_NAMES = {0: 'not set', 1: 'bool', 2: 'integer', 3: 'double', 4: 'string',
               5: 'byte array', 6: 'bool array', 7: 'integer array', 8: 'double array',
               9: 'string array'}


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def to_ros_value(full_name: str, value, kind: int):
    """The ``rcl_interfaces/msg/ParameterValue`` of a client's ``value`` for a parameter of
    type ``kind`` (``ParameterType.PARAMETER_*``, the parameter's current type).

    A whole number for a double is taken as the double (the app's JSON does not tell 100
    from 100.0); any other mismatch is refused here, as the node would refuse it.

    Raises
    ------
    ParameterValueError
        Naming the parameter, the value and both types.
    """
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.msg import ParameterValue
    out = ParameterValue(type=kind)

    def refuse():
        return ParameterValueError(
            f'{full_name} = {value!r}: a {type(value).__name__} for a parameter of type '
            f'{_TYPE_NAMES.get(kind, kind)}: not set')

    if kind == T.PARAMETER_BOOL and isinstance(value, bool):
        out.bool_value = value
    elif kind == T.PARAMETER_INTEGER and isinstance(value, int) and not isinstance(value, bool):
        if not -2 ** 63 <= value < 2 ** 63:
            raise refuse()
        out.integer_value = value
    elif kind == T.PARAMETER_DOUBLE and _is_number(value):
        out.double_value = float(value)
    elif kind == T.PARAMETER_STRING and isinstance(value, str):
        out.string_value = value
    elif kind == T.PARAMETER_BYTE_ARRAY and isinstance(value, (bytes, str)):
        try:
            data = value if isinstance(value, bytes) else base64.b64decode(value, validate=True)
        except ValueError:
            raise refuse() from None
        out.byte_array_value = [bytes([b]) for b in data]
    elif kind == T.PARAMETER_BOOL_ARRAY and isinstance(value, list) and all(
            isinstance(v, bool) for v in value):
        out.bool_array_value = value
    elif kind == T.PARAMETER_INTEGER_ARRAY and isinstance(value, list) and all(
            isinstance(v, int) and not isinstance(v, bool) and -2 ** 63 <= v < 2 ** 63
            for v in value):
        out.integer_array_value = value
    elif kind == T.PARAMETER_DOUBLE_ARRAY and isinstance(value, list) and all(
            _is_number(v) for v in value):
        out.double_array_value = [float(v) for v in value]
    elif kind == T.PARAMETER_STRING_ARRAY and isinstance(value, list) and all(
            isinstance(v, str) for v in value):
        out.string_array_value = value
    else:
        raise refuse()
    return out


# -- client messages -----------------------------------------------------------------------------

class MessageJsonError(ValueError):
    """A JSON message that does not fit the message type."""


#: rosidl's integer types and their ranges (the message classes do not all check them).
_INTEGER_RANGES = {'byte': (0, 2 ** 8), 'octet': (0, 2 ** 8), 'char': (-2 ** 7, 2 ** 7),
                   'int8': (-2 ** 7, 2 ** 7), 'uint8': (0, 2 ** 8),
                   'int16': (-2 ** 15, 2 ** 15), 'uint16': (0, 2 ** 16),
                   'int32': (-2 ** 31, 2 ** 31), 'uint32': (0, 2 ** 32),
                   'int64': (-2 ** 63, 2 ** 63), 'uint64': (0, 2 ** 64)}


def _field_value(path: str, kind: str, value):
    """``value`` converted for a field of rosidl type ``kind`` (``double``,
    ``sequence<double>``, ``double[3]``, ``std_msgs/Header``, ...)."""
    if kind.startswith('sequence<'):
        inner = kind[len('sequence<'):-1].split(',')[0].strip()
    elif kind.endswith(']'):
        inner = kind[:kind.index('[')]
    else:
        inner = None
    if inner is not None:
        if not isinstance(value, list):
            raise MessageJsonError(f'{path}: {value!r} is not a list')
        return [_field_value(f'{path}[{i}]', inner, v) for i, v in enumerate(value)]
    if kind in ('double', 'float'):
        if not _is_number(value):
            raise MessageJsonError(f'{path}: {value!r} is not a number')
        return float(value)
    if kind in _INTEGER_RANGES:
        if not isinstance(value, int) or isinstance(value, bool):
            raise MessageJsonError(f'{path}: {value!r} is not an integer')
        low, high = _INTEGER_RANGES[kind]
        if not low <= value < high:
            raise MessageJsonError(f'{path}: {value} is outside the range of {kind} '
                                   f'[{low}, {high - 1}]')
        return value
    if kind == 'boolean':
        if not isinstance(value, bool):
            raise MessageJsonError(f'{path}: {value!r} is not true or false')
        return value
    if kind.startswith('string') or kind.startswith('wstring'):
        if not isinstance(value, str):
            raise MessageJsonError(f'{path}: {value!r} is not a string')
        return value
    # A nested message: pkg/Type.
    package, _, name = kind.partition('/')
    import importlib
    cls = getattr(importlib.import_module(f'{package}.msg'), name)
    return _fill(path, cls(), value)


def _fill(path: str, msg, data):
    if not isinstance(data, dict):
        raise MessageJsonError(f'{path or type(msg).__name__}: {data!r} is not an object')
    fields = msg.get_fields_and_field_types()
    for key, value in data.items():
        if key not in fields:
            raise MessageJsonError(f'{path + "." if path else ""}{key}: no such field of '
                                   f'{type(msg).__name__} (fields: {", ".join(fields)})')
        where = f'{path}.{key}' if path else key
        try:
            setattr(msg, key, _field_value(where, fields[key], value))
        except (AssertionError, ValueError, TypeError) as error:
            if isinstance(error, MessageJsonError):
                raise
            raise MessageJsonError(f'{where}: {value!r} does not fit {fields[key]}') from None
    return msg


def message_from_json(msg_class, data: bytes | str | dict):
    """A ``msg_class`` message filled from a JSON object (fields not given keep their
    defaults), as ``ros2 topic pub`` fills one from YAML.

    Raises
    ------
    MessageJsonError
        For text that is not JSON, a field the type does not have, or a value of the wrong
        kind, naming the field.
    """
    if isinstance(data, (bytes, str)):
        try:
            data = json.loads(data)
        except (ValueError, UnicodeDecodeError) as error:
            raise MessageJsonError(f'not JSON: {error}') from None
    return _fill('', msg_class(), data)


# -- the command line ----------------------------------------------------------------------------

class _ArgumentError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _ArgumentError(message)


def _rate(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and 0.0 < value <= MAX_RATE_HZ):
        raise argparse.ArgumentTypeError(f'{text} must be > 0 and <= {MAX_RATE_HZ:g} Hz')
    return value


def _port(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f'{text} must be in 0..65535 (0: any free port)')
    return value


def _niceness(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 19:
        raise argparse.ArgumentTypeError(f'{text} must be in 0..19')
    return value


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROGRAM, description=__doc__.splitlines()[0])
    parser.add_argument('--host', default=DEFAULT_HOST,
                        help='address to bind (default: %(default)s, this machine only; the '
                             'protocol has no authentication)')
    parser.add_argument('--port', type=_port, default=DEFAULT_PORT,
                        help='TCP port (default: %(default)s; 0: any free port)')
    parser.add_argument('--rate-hz', type=_rate, default=DEFAULT_RATE_HZ,
                        help='display rate: samples per second relayed per loop topic '
                             '(default: %(default)s Hz; the rest are not relayed)')
    parser.add_argument('--nice', type=_niceness, default=DEFAULT_NICE,
                        help='scheduling niceness of the bridge (default: %(default)s: the '
                             'loop\'s processes go first on a busy machine; 0 keeps the '
                             'caller\'s)')
    parser.add_argument('--bag', metavar='BAG',
                        help='serve this recorded bag (folder or .mcap) with playback control '
                             'instead of the live topics (sea_bringup.foxglove_playback)')
    return parser


def parse_args(argv):
    """The bridge's own options (``--ros-args ...`` removed first).

    Raises
    ------
    ValueError
        With the one-line reason, for an unknown option or a bad value.
    """
    try:
        return _parser().parse_args(argv)
    except _ArgumentError as error:
        raise ValueError(str(error)) from None


def is_loopback(host: str) -> bool:
    """True when ``host`` binds this machine only (``localhost``, 127.0.0.0/8, ::1)."""
    if host == 'localhost':
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


# -- the bridge ----------------------------------------------------------------------------------

def _import_type(type_name: str):
    import importlib
    from sea_bagfile.definitions import split_type
    package, namespace, name = split_type(type_name)
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)


def _normal_type_name(schema_name: str) -> str:
    parts = schema_name.split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return schema_name


class SeaFoxgloveBridge:
    """The bridge: readers of the stack's topics, the WebSocket server, the parameter and
    client-publish handlers (a ``foxglove.websocket.ServerListener``).

    Built on a ROS node that a ``run_node`` executor spins (service responses and the take
    timer); the readers live on a second node of the same context that is never spun, so no
    message is delivered to Python except by the timer's take. The SDK calls the listener's
    methods from its own threads: they wait for service responses on futures the executor
    completes, and never call back into the server (status messages wait in a queue for the
    timer).
    """

    def __init__(self, node, host: str, port: int, rate_hz: float, topics=STACK_TOPICS):
        import foxglove
        from foxglove.websocket import Capability
        from rclpy.node import Node
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
        from sea_ros_common import interfaces as io

        self.node = node
        self.rate_hz = rate_hz
        self._own_nodes = {node.get_fully_qualified_name()}
        self.reader_node = Node(f'{NODE_NAME}_readers', context=node.context,
                                namespace=node.get_namespace(),
                                start_parameter_services=False)
        self._own_nodes.add(self.reader_node.get_fully_qualified_name())
        self._statuses = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._types = {}           # (node, name) -> ParameterType of the last value seen
        self._param_clients = {}   # node -> {service: client}
        self._client_channels = {}  # (client id, channel id) -> (publisher, msg class, encoding)
        self._warned = set()
        self.relayed = 0
        self.clock_ns = None
        latest = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE)
        every = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=EVENT_DEPTH,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
        self._context = foxglove.Context()
        self._clock_topic = node.resolve_topic_name(io.CLOCK)
        self._events_topic = node.resolve_topic_name('/parameter_events')
        resolved = [TopicSpec(node.resolve_topic_name(spec.topic), spec.type_name, spec.every)
                    for spec in topics]
        self.channels = build_channels(resolved, rate_hz=rate_hz, context=self._context)
        # /clock (the server time) and /parameter_events (the parameter updates) are read
        # always; the others while a client subscribes to their channel.
        self._readers = [_Reader(spec, _import_type(spec.type_name),
                                 every if spec.every else latest, self.channels[spec.topic],
                                 always=spec.topic in (self._clock_topic, self._events_topic))
                         for spec in resolved]
        self._by_channel = {reader.channel.id(): reader for reader in self._readers}
        self._reader_lock = threading.Lock()
        for reader in self._readers:
            if reader.always:
                reader.open(self.reader_node)
        self._clock_class = _import_type('rosgraph_msgs/msg/Clock')
        self._event_class = _import_type('rcl_interfaces/msg/ParameterEvent')
        self._publishers = {}
        for topic, type_name in CLIENT_TOPICS.items():
            qos = io.REFERENCE_QOS if topic == io.IMPEDANCE_REFERENCE else 10
            full = node.resolve_topic_name(topic)
            self._publishers[full] = (node.create_publisher(_import_type(type_name), topic, qos),
                                      type_name)
        self.server = foxglove.start_server(
            name=PROGRAM, host=host, port=port, context=self._context,
            capabilities=[Capability.ClientPublish, Capability.Parameters, Capability.Time],
            supported_encodings=['cdr', 'json'], server_listener=self)
        self.port = self.server.port
        self.timer = node.create_timer(1.0 / rate_hz, self.take)

    # -- relaying ------------------------------------------------------------------------------

    def take(self) -> None:
        """Take what the readers hold and log it on the channels (the timer's callback)."""
        import foxglove
        now = time.time_ns()
        with self._reader_lock:
            # /clock first: the other topics' messages of this take carry its sim time,
            # never the wall clock's once /clock runs.
            for reader in sorted(self._readers,
                                 key=lambda r: r.spec.topic != self._clock_topic):
                if reader.sub is not None:
                    self._take(reader, now)
        if self.clock_ns is not None:
            self.server.broadcast_time(self.clock_ns)
        while True:
            try:
                message, level = self._statuses.get_nowait()
            except queue.Empty:
                break
            self.server.publish_status(message, getattr(foxglove.StatusLevel, level))

    def _take(self, reader: '_Reader', now: int) -> None:
        from rclpy.serialization import deserialize_message
        sub, channel = reader.sub, reader.channel
        topic = reader.spec.topic
        # An event topic: what its reader holds, at most its depth (a flood that keeps
        # arriving while this runs waits for the next take).
        for _ in range(EVENT_DEPTH if reader.spec.every else 1):
            try:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, True)
            except Exception as error:   # noqa: BLE001 - one bad take must not stop the relay
                self._warn_once(('take', topic), f'{topic}: {error}')
                return
            if taken is None:
                return
            data = taken[0]
            if topic == self._clock_topic:
                try:
                    stamp = deserialize_message(data, self._clock_class).clock
                    self.clock_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
                except Exception:   # noqa: BLE001 - an undecodable clock is skipped
                    pass
            elif topic == self._events_topic:
                self._parameter_event(data)
            channel.log(data, log_time=self.clock_ns if self.clock_ns is not None else now)
            self.relayed += 1

    def _warn_once(self, key, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.node.get_logger().warning(f'{text} (reported once)')

    def _status(self, message: str, level: str = 'Warning') -> None:
        self._statuses.put((message, level))

    def _parameter_event(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message
        try:
            event = deserialize_message(data, self._event_class)
        except Exception:   # noqa: BLE001 - not a ParameterEvent: nothing to show
            return
        if event.node in self._own_nodes:
            return
        values = []
        for parameter in (*event.new_parameters, *event.changed_parameters):
            with self._lock:
                self._types[(event.node, parameter.name)] = parameter.value.type
            converted = to_foxglove_parameter(parameter_name(event.node, parameter.name),
                                              parameter.value)
            if converted is not None:
                values.append(converted)
        if values:
            self.server.publish_parameter_values(values)

    # -- parameters ----------------------------------------------------------------------------

    def _nodes(self) -> list[str]:
        names = []
        for name, namespace in self.node.get_node_names_and_namespaces():
            full = (namespace.rstrip('/') + '/' + name)
            if name.startswith('_') or full in self._own_nodes:
                continue
            names.append(full)
        return sorted(set(names))

    def _client(self, node_name: str, service: str):
        from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
        kinds = {'get_parameters': GetParameters, 'list_parameters': ListParameters,
                 'set_parameters': SetParameters}
        with self._lock:
            clients = self._param_clients.setdefault(node_name, {})
            if service not in clients:
                clients[service] = self.node.create_client(kinds[service],
                                                           f'{node_name}/{service}')
            return clients[service]

    def _call(self, node_name: str, service: str, request):
        """The response of ``node_name``'s ``service`` (None after SERVICE_TIMEOUT or when no
        server is there)."""
        client = self._client(node_name, service)
        if not client.service_is_ready():
            if not client.wait_for_service(timeout_sec=SERVICE_TIMEOUT):
                return None
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        if not done.wait(SERVICE_TIMEOUT):
            future.cancel()
            client.remove_pending_request(future)
            return None
        return future.result()

    def _get(self, node_name: str, names: list[str] | None) -> list:
        """The foxglove parameters of ``node_name`` (``names``, or all when None)."""
        from rcl_interfaces.srv import GetParameters, ListParameters
        if names is None:
            listed = self._call(node_name, 'list_parameters', ListParameters.Request())
            if listed is None:
                return []
            names = sorted(listed.result.names)
        if not names:
            return []
        response = self._call(node_name, 'get_parameters', GetParameters.Request(names=names))
        if response is None:
            return []
        values = list(response.values)
        if len(values) != len(names):
            # rclpy answers no values at all when one name is not declared: one at a time.
            if len(names) == 1:
                return []
            return [p for name in names for p in self._get(node_name, [name])]
        out = []
        for name, value in zip(names, values):
            with self._lock:
                self._types[(node_name, name)] = value.type
            converted = to_foxglove_parameter(parameter_name(node_name, name), value)
            if converted is not None:
                out.append(converted)
        return out

    def _guarded(self, what: str, function, *args):
        try:
            return function(*args)
        except Exception as error:   # noqa: BLE001 - a client's request never stops the bridge
            self.node.get_logger().warning(f'{what}: {type(error).__name__}: {error}')
            self._status(f'{PROGRAM}: {what} failed: {error}', 'Error')
            return []

    def on_get_parameters(self, client, param_names, request_id=None):
        """All parameters of every node (no names), or those named (the SDK's callback)."""
        return self._guarded('getParameters', self._get_parameters, list(param_names))

    def _get_parameters(self, param_names: list[str]) -> list:
        if not param_names:
            return [p for node_name in self._nodes() for p in self._get(node_name, None)]
        by_node = {}
        for full in param_names:
            try:
                node_name, name = split_parameter_name(full)
            except ParameterValueError as error:
                self._status(str(error))
                continue
            by_node.setdefault(node_name, []).append(name)
        return [p for node_name, names in by_node.items() for p in self._get(node_name, names)]

    def on_set_parameters(self, client, parameters, request_id=None):
        """Each parameter through its node's ``set_parameters``; returns the values after."""
        return self._guarded('setParameters', self._set_parameters, list(parameters))

    def _set_parameters(self, parameters: list) -> list:
        from rcl_interfaces.msg import Parameter as RosParameter
        from rcl_interfaces.srv import SetParameters
        by_node = {}
        for parameter in parameters:
            try:
                node_name, name = split_parameter_name(parameter.name)
            except ParameterValueError as error:
                self._status(str(error))
                continue
            by_node.setdefault(node_name, []).append((name, parameter))
        out = []
        for node_name, entries in by_node.items():
            requests = []
            with self._lock:
                known = {name: self._types.get((node_name, name)) for name, _ in entries}
            if any(kind is None for kind in known.values()):
                self._get(node_name, [name for name, kind in known.items() if kind is None])
                with self._lock:
                    known = {name: self._types.get((node_name, name)) for name, _ in entries}
            for name, parameter in entries:
                full = parameter_name(node_name, name)
                kind = known[name]
                if kind is None:
                    self._status(f'{full}: no such parameter (or {node_name} does not answer)')
                    continue
                try:
                    value = to_ros_value(full, parameter.get_value(), kind)
                except ParameterValueError as error:
                    self._status(str(error))
                    continue
                requests.append((name, RosParameter(name=name, value=value)))
            if requests:
                response = self._call(node_name, 'set_parameters', SetParameters.Request(
                    parameters=[p for _, p in requests]))
                if response is None:
                    self._status(f'{node_name}/set_parameters did not answer within '
                                 f'{SERVICE_TIMEOUT:g} s: nothing set')
                else:
                    for (name, _), result in zip(requests, response.results):
                        if not result.successful:
                            self._status(f'{parameter_name(node_name, name)} refused: '
                                         f'{result.reason}')
            # What the node holds now, refused or not: the app shows the value in force.
            out.extend(self._get(node_name, [name for name, _ in entries]))
        return out

    # -- client publish -----------------------------------------------------------------------

    def on_client_advertise(self, client, channel) -> None:
        """Accept a client channel on a :data:`CLIENT_TOPICS` topic, ``cdr`` or ``json``."""
        try:
            topic = channel.topic if channel.topic.startswith('/') else '/' + channel.topic
            topic = self.node.resolve_topic_name(topic)
            entry = self._publishers.get(topic)
            type_name = _normal_type_name(channel.schema_name or '')
            if entry is None:
                self._status(f'client channel {channel.topic!r}: this bridge publishes on '
                             f'{", ".join(sorted(self._publishers))} only: ignored')
                return
            publisher, expected = entry
            if type_name != expected:
                self._status(f'client channel {channel.topic!r}: schema {channel.schema_name!r} '
                             f'is not {expected}: ignored')
                return
            if channel.encoding not in ('cdr', 'json'):
                self._status(f'client channel {channel.topic!r}: encoding '
                             f'{channel.encoding!r} is neither cdr nor json: ignored')
                return
            with self._lock:
                self._client_channels[(client.id, channel.id)] = (
                    publisher, publisher.msg_type, channel.encoding, channel.topic)
        except Exception as error:   # noqa: BLE001 - never stop the bridge for a client
            self._status(f'client channel: {error}', 'Error')

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        with self._lock:
            self._client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        """Publish a client's message: ``cdr`` bytes as they are once they deserialize, ``json``
        converted to the message."""
        from rclpy.serialization import deserialize_message
        with self._lock:
            entry = self._client_channels.get((client.id, client_channel_id))
        if entry is None:
            self._status(f'a message on client channel {client_channel_id}, which was not '
                         'accepted: dropped')
            return
        publisher, msg_class, encoding, topic = entry
        try:
            if encoding == 'cdr':
                deserialize_message(bytes(data), msg_class)   # the check; the bytes go as they are
                publisher.publish(bytes(data))
            else:
                publisher.publish(message_from_json(msg_class, bytes(data)))
        except Exception as error:   # noqa: BLE001 - a malformed message is dropped, not fatal
            self._status(f'{topic}: a {encoding} message of {len(data)} bytes that is not a '
                         f'{msg_class.__name__}: dropped ({error})')

    def on_subscribe(self, client, channel) -> None:
        """The first client on a channel opens its reader (no DDS reader while none looks)."""
        reader = self._by_channel.get(channel.id)
        if reader is None:
            return
        with self._reader_lock:
            reader.clients += 1
            if reader.sub is None:
                try:
                    reader.open(self.reader_node)
                except Exception as error:   # noqa: BLE001 - reported, the bridge goes on
                    self._status(f'{reader.spec.topic}: cannot subscribe: {error}', 'Error')

    def on_unsubscribe(self, client, channel) -> None:
        """The last client gone closes the reader (unless it is always read)."""
        reader = self._by_channel.get(channel.id)
        if reader is None:
            return
        with self._reader_lock:
            reader.clients = max(reader.clients - 1, 0)
            if reader.clients == 0 and not reader.always and reader.sub is not None:
                self.reader_node.destroy_subscription(reader.sub)
                reader.sub = None

    def stop(self) -> None:
        self.server.stop()
        with self._reader_lock:
            self.reader_node.destroy_node()
            for reader in self._readers:
                reader.sub = None


class _Reader:
    """A relayed topic: its spec, message class, reader QoS, channel, and the subscription
    (None while no client subscribes, unless ``always``)."""

    def __init__(self, spec: TopicSpec, msg_class, qos, channel, always: bool):
        self.spec, self.msg_class, self.qos, self.channel = spec, msg_class, qos, channel
        self.always = always
        self.sub = None
        self.clients = 0

    def open(self, node) -> None:
        # raw=True: the serialized bytes; the callback is never called (the node is never
        # spun): the bridge's timer takes the messages.
        self.sub = node.create_subscription(self.msg_class, self.spec.topic, lambda _: None,
                                            self.qos, raw=True)


class _BridgeNode:
    """Factory of the ROS node that carries the bridge (for run_node)."""

    def __init__(self, options):
        self.options = options
        self.bridge = None

    def __call__(self):
        from rclpy.node import Node
        node = Node(NODE_NAME)
        try:
            self.bridge = SeaFoxgloveBridge(node, self.options.host, self.options.port,
                                            self.options.rate_hz)
        except BaseException:
            node.destroy_node()
            raise
        node.stop = self.bridge.stop
        print(f'{PROGRAM}: serving ws://{self.options.host}:{self.bridge.port} '
              f'({len(self.bridge.channels)} channels, {self.options.rate_hz:g} Hz)',
              flush=True)
        return node


def main(args=None) -> int:
    """``sea_foxglove``: parse the options, start the bridge, spin until Ctrl-C."""
    from rclpy.utilities import remove_ros_args
    from sea_core.params import SeaParameterError
    from sea_ros_common.runner import run_node
    argv = list(sys.argv if args is None else args)
    try:
        options = parse_args(remove_ros_args(argv)[1:])
    except ValueError as error:
        print(f'{PROGRAM}: error: {error}', file=sys.stderr)
        return 2
    if not is_loopback(options.host):
        print(f'{PROGRAM}: warning: ' + PROTOCOL_WARNING.format(host=options.host,
                                                                port=options.port),
              file=sys.stderr, flush=True)
    if options.nice:
        # A display may lag; the loop may not. Every thread (DDS's, the SDK's) inherits it.
        os.nice(options.nice)
    if options.bag is not None:
        from .foxglove_playback import run as serve_recorded
        return serve_recorded(options, prog=PROGRAM)
    factory = _BridgeNode(options)

    def build():
        try:
            return factory()
        except RuntimeError as error:    # the server could not bind (port taken, bad host)
            raise SeaParameterError(f'cannot serve on {options.host}:{options.port}: '
                                    f'{error}') from None
    return run_node(build, PROGRAM, args=argv)


if __name__ == '__main__':
    sys.exit(main())
