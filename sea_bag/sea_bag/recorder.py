"""sea_record: the ``sea_recorder`` node, recording the SEA stack's topics into a rosbag2 bag.

``ros2 run sea_bag sea_record --ros-args -p output:=bags/run1 [-p use_sim_time:=true]``
writes ``bags/run1/run1_0.mcap`` and, when stopped with Ctrl-C or SIGTERM,
``bags/run1/metadata.yaml``: a bag laid out as rosbag2 on Jazzy writes one, for
``ros2 bag info|play``, Foxglove and PlotJuggler (see :mod:`sea_bagfile.writer`).
It records serialized messages as they come, with the stamps, QoS and parameters a later
analysis needs, so that the bag alone says how its run went and was configured.
"""

from __future__ import annotations

import datetime
import importlib
import time
from dataclasses import dataclass
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSSubscriptionEventType, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from sea_core.params import ParameterSpec, SeaParameterError, TextSpec
from sea_ros_common import interfaces as io
from sea_ros_common.parameters import ParameterBinding, StartupParameterError, table_specs
from sea_ros_common.runner import EXECUTOR_SPEC, run_node
from sea_bagfile.bagformat import qos_dict
from sea_bagfile.definitions import message_definition, split_type, type_hash
from sea_bagfile.layout import stamp_offset
from sea_bagfile.stamps import stamp_ns
from sea_bagfile.writer import DEFAULT_CHUNK_SIZE, BagFolderError, BagWriter

__all__ = ['SeaRecorder', 'NODE_TABLE', 'DEFAULT_TOPICS', 'main']

PROGRAM = 'sea_record'
SIMULATOR_NODE = 'sea_plant_sim_node'
CLOCK = io.CLOCK
#: The stack's topics, in the order they are subscribed when found together (joint_states,
#: of any list, last: see SeaRecorder._on_discovery). Relative names resolve in the
#: recorder's namespace.
DEFAULT_TOPICS = (
    CLOCK, '/parameter_events', '/rosout', io.DIAGNOSTICS,
    io.IMPEDANCE_REFERENCE, io.MOTOR_CURRENT_COMMAND, io.CONTROLLER_STATE,
    io.SPRING_TORQUE, io.EXTERNAL_TORQUE,
    f'{SIMULATOR_NODE}/{io.GROUND_TRUTH[2:]}',     # the simulator's ~/ground_truth
    io.JOINT_STATES,
)
#: Messages held while waiting for the first /clock (sim time); further ones are not written.
PENDING_LIMIT = 100_000
_QUIET = 0.1        # [s] without a message that ends the drain
PARAMETER_LOOK_PERIOD = 0.2  # [s] between looks for nodes whose parameters are not written


class _OutputSpec(TextSpec):
    """The bag folder: any string; empty picks rosbag2's default name."""

    def range_text(self) -> str:
        return 'a folder that does not exist yet, in an existing folder'

    def validate(self, value):
        if not isinstance(value, str):
            raise SeaParameterError(f'{self.name} = {value!r} must be a string')
        return value


#: Parameters of the recorder (all read-only: they shape the bag).
NODE_TABLE = (
    _OutputSpec('output', str, default='', unit='-', read_only=True,
                description='bag folder to create (it must not exist, its parent must); empty: '
                'rosbag2_YYYY_MM_DD-HH_MM_SS in the working folder, as ros2 bag record names it'),
    ParameterSpec('chunk_size', int, default=DEFAULT_CHUNK_SIZE, unit='B', low=1024, high=2 ** 30,
                  read_only=True, description='MCAP chunk size: a chunk is written out once it '
                  'holds this much; a kill -9 loses at most the chunk being filled'),
    ParameterSpec('chunk_max_age', float, default=0.5, unit='s', low=0.01, high=3600.0,
                  read_only=True, description='a chunk that has held data this long is written '
                  'out even if not full'),
    ParameterSpec('discovery_period', float, default=0.05, unit='s', low=0.005, high=10.0,
                  read_only=True, description='period of the look at the ROS graph for topics '
                  'not recorded yet'),
    ParameterSpec('drain_timeout', float, default=3.0, unit='s', low=0.0, high=60.0,
                  read_only=True, description='on SIGINT/SIGTERM keep taking the messages '
                  'already delivered, until none came for 0.1 s, for at most this long (the '
                  'whole time if the stack still publishes); then close the bag'),
    EXECUTOR_SPEC,
)

def _plural(count: int, noun: str) -> str:
    return f'{count} {noun}' + ('' if count == 1 else 's')


def _message_class(type_name: str):
    package, namespace, name = split_type(type_name)
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)


def _request_qos(publishers) -> QoSProfile:
    """What rosbag2 asks for given the offers (plus keep-all: the reader never drops)."""
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                  for p in publishers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class _Histogram:
    """Durations in 1 us bins up to 10 ms (the last bin holds everything longer)."""

    def __init__(self):
        self.bins = [0] * 10_001
        self.count = 0
        self.total = 0
        self.max = 0

    def add(self, nanoseconds: int) -> None:
        self.bins[min(nanoseconds // 1000, 10_000)] += 1
        self.count += 1
        self.total += nanoseconds
        if nanoseconds > self.max:
            self.max = nanoseconds

    def percentile(self, share: float) -> int:
        """Upper edge [us] of the bin holding the ``share`` quantile."""
        target = share * self.count
        seen = 0
        for index, count in enumerate(self.bins):
            seen += count
            if seen >= target and count:
                return index + 1
        return len(self.bins)

    def text(self) -> str:
        if not self.count:
            return 'no samples'
        return (f'mean {self.total / self.count / 1000.0:.1f} us, median <= '
                f'{self.percentile(0.5)} us, p99 <= {self.percentile(0.99)} us, '
                f'max {self.max / 1000.0:.0f} us over {self.count} messages')


class _Topic:
    """One subscribed topic and its counts."""

    __slots__ = ('name', 'type_name', 'record', 'stamp_offset', 'subscription', 'lost_event',
                 'received', 'written', 'failed', 'lost')

    def __init__(self, name: str, type_name: str, record: bool):
        self.name = name
        self.type_name = type_name
        self.record = record
        self.stamp_offset = stamp_offset(type_name)
        self.subscription = None
        self.lost_event = None  # the message-lost EventHandler, taken once at stop
        self.received = 0
        self.written = 0
        self.failed = 0
        self.lost = 0           # reported lost by DDS before they reached the recorder


@dataclass
class _Snapshot:
    """The two service clients asking one node for its parameters, and whether they asked."""

    lister: Any
    getter: Any
    asked: bool = False


class SeaRecorder(Node):
    """The recorder node: topics from the ROS graph, written inline into a rosbag2 bag.

    Topics: the parameter ``topics`` (empty: the stack's, relative names resolved in the
    recorder's namespace: joint_states, spring_torque, motor_current_command,
    controller_state, impedance_reference, external_torque, the simulator's
    ``sea_plant_sim_node/ground_truth``, and ``/clock``, ``/parameter_events``, ``/rosout``,
    ``/diagnostics``); see :meth:`_on_discovery` for when each is subscribed.

    Writing is inline in the callback: about 5 us of CPU a message on an idle core, 10 to
    20 us in a busy lockstep run, against some 50 us that rclpy and DDS spend delivering it
    (the last log lines give the run's write cost and callback durations). Messages that
    cannot be written (disk full) are counted and reported, and the exit code stays 0.
    Times and sequence numbers: :meth:`_write`; losses before the recorder:
    :meth:`_take_lost`; parameters: :meth:`_on_parameter_look`; stop: :meth:`stop`.
    """

    def __init__(self, **kwargs):
        super().__init__('sea_recorder', **kwargs)
        self._params = ParameterBinding(self, table_specs(NODE_TABLE))
        values = self._params.values()
        self.declare_parameter(
            'topics', Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(name='topics', type=ParameterType.PARAMETER_STRING_ARRAY,
                                read_only=True,
                                description='topics to record (relative names resolve in '
                                'the recorder\'s namespace); empty: the stack\'s'))
        try:
            chosen = list(self.get_parameter('topics').value or [])
        except ParameterUninitializedException:
            chosen = []
        try:
            self._wanted = list(dict.fromkeys(
                self.resolve_topic_name(name) for name in (chosen or DEFAULT_TOPICS)))
        except Exception as error:      # rclpy raises several types for an invalid name
            raise StartupParameterError(f'topics = {chosen!r}: {error}') from None
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._clock_topic = self.resolve_topic_name(CLOCK)
        self._joint_states = self.resolve_topic_name(io.JOINT_STATES)
        # With sim time /clock is needed for the time even when it is not recorded.
        self._discover = list(self._wanted)
        if self._sim_time and self._clock_topic not in self._discover:
            self._discover.insert(0, self._clock_topic)
        self.drain_timeout = values['drain_timeout']
        self._chunk_max_age = values['chunk_max_age']

        output = values['output'] or datetime.datetime.now().strftime(
            'rosbag2_%Y_%m_%d-%H_%M_%S')
        try:
            self._bag = BagWriter(output, chunk_size=values['chunk_size'])
        except BagFolderError as error:
            raise StartupParameterError(f'output = {output!r}: {error}') from None
        except OSError as error:
            raise StartupParameterError(f'output = {output!r}: {error.strerror}') from None

        self._topics: dict[str, _Topic] = {}
        self._unrecordable: set[str] = set()
        self._last_ready: frozenset = frozenset()
        self._clock_ns: int | None = None      # newest /clock [ns] (sim time)
        self._pending: list[tuple[_Topic, bytes, int]] = []
        self._received = 0
        self._warned: set[str] = set()
        self._callback_cost = _Histogram()
        self._write_cost = _Histogram()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(values['discovery_period'],
                                                  self._on_discovery, clock=steady)
        self.create_timer(max(self._chunk_max_age / 4.0, 0.005), self._on_chunk_timer,
                          clock=steady)
        self._snapshots: dict[str, _Snapshot] = {}   # every node seen, by full name
        self.create_timer(PARAMETER_LOOK_PERIOD, self._on_parameter_look, clock=steady)
        self.get_logger().info(
            f'recording to {self._bag.path} ({_plural(len(self._wanted), "topic")}'
            f'{", sim time" if self._sim_time else ""}, chunks of {values["chunk_size"]} B)')

    # -- discovery ----------------------------------------------------------------------------

    @property
    def wanted_topics(self) -> list[str]:
        """The topics to record, resolved (absolute), in subscription order."""
        return list(self._wanted)

    @property
    def received_total(self) -> int:
        """Messages received on all topics so far."""
        return self._received

    def _on_discovery(self) -> None:
        """Timer: subscribe to the wanted topics that have a publisher in the graph by now.

        The timer looks at the ROS graph until each topic has a publisher, takes its type
        from there and subscribes; a topic that appears late is recorded from then on. New
        topics are subscribed once the graph has stopped changing for one look, all of them
        at once, so that a run's topics are in the bag from the same step on. That the
        simulator's first step is among them is the simulator's part: it waits until each
        topic it publishes has its readers matched (``wait_for_recorders``,
        :func:`sea_core.simulator.start_readers`), in lockstep and, when asked, in realtime.
        """
        missing = [name for name in self._discover
                   if name not in self._topics and name not in self._unrecordable]
        if not missing:
            self._discovery_timer.cancel()
            return
        types = dict(self.get_topic_names_and_types())
        ready = {}
        for name in missing:
            if name in types:
                publishers = self.get_publishers_info_by_topic(name)
                if publishers:
                    ready[name] = (types[name], publishers)
        key = frozenset(ready)
        if not ready or key != self._last_ready:
            self._last_ready = key      # subscribe once a look finds nothing new
            return
        self._last_ready = frozenset()
        # joint_states last of a batch: readers are announced in the order they are made, so
        # a simulator that counts joint_states readers alone (wait_for_subscribers without
        # wait_for_recorders) most likely has the others matched too when it starts; only
        # wait_for_recorders makes sure.
        batch = sorted((name for name in missing if name in ready),
                       key=lambda name: name == self._joint_states)
        for name in batch:
            self._subscribe(name, *ready[name])

    # -- parameter snapshots ------------------------------------------------------------------

    def _on_parameter_look(self) -> None:
        """Timer: ask every node seen in the graph, once, for all its parameters.

        Parameters a node was started with are in no message (``/parameter_events`` carries
        only changes, and its declarations came before the recorder). So the recorder calls
        the services ``ros2 param dump`` calls and writes the values as an MCAP Metadata
        record ``sea_parameters`` (node, time, JSON values;
        :meth:`sea_bagfile.writer.BagWriter.add_parameter_snapshot`): with them the bag alone
        says how its run was configured.
        """
        me = self.get_fully_qualified_name()
        for name, namespace in self.get_node_names_and_namespaces():
            node = namespace.rstrip('/') + '/' + name
            if node != me and node not in self._snapshots and not name.startswith('_'):
                self._snapshots[node] = _Snapshot(
                    self.create_client(ListParameters, f'{node}/list_parameters'),
                    self.create_client(GetParameters, f'{node}/get_parameters'))
        for node, snapshot in self._snapshots.items():
            if snapshot.asked or not (snapshot.lister.service_is_ready()
                                      and snapshot.getter.service_is_ready()):
                continue
            snapshot.asked = True
            snapshot.lister.call_async(ListParameters.Request()).add_done_callback(
                lambda future, node=node: self._on_listed(node, future))

    def _on_listed(self, node: str, future) -> None:
        snapshot = self._snapshots[node]
        if future.cancelled() or future.result() is None:
            return
        names = list(future.result().result.names)
        snapshot.getter.call_async(GetParameters.Request(names=names)).add_done_callback(
            lambda got: self._on_values(node, names, got))

    def _on_values(self, node: str, names: list, future) -> None:
        snapshot = self._snapshots[node]
        if future.cancelled() or future.result() is None:
            return
        values = {name: parameter_value_to_python(value)
                  for name, value in zip(names, future.result().values)}
        now = self._clock_ns if self._sim_time else self.get_clock().now().nanoseconds
        try:
            self._bag.add_parameter_snapshot(node, now or 0, values)
        except OSError as error:
            self._warn_once(f'snapshot {node}', f'parameters of {node} not written: {error}')
        else:
            self.get_logger().info(f'parameters of {node}: {len(values)} written to the bag')
        self.destroy_client(snapshot.lister)
        self.destroy_client(snapshot.getter)

    def _subscribe(self, name: str, types: list, publishers: list) -> None:
        """Subscribe to ``name`` for the serialized message and add its channel to the bag.

        Subscriptions take the serialized message (``raw=True``, no decoding) and ask for what
        the publishers offer, as rosbag2 does: reliable (resp. transient-local) when every
        publisher is, else best-effort (volatile); keep-all, so the reader itself never
        drops. The channel metadata keeps the publishers' offered profiles and the type hash.
        """
        type_name = types[0]
        if len(types) > 1:
            self.get_logger().warning(f'{name} has types {types}: recording {type_name}')
        try:
            msg_class = _message_class(type_name)
        except (ImportError, AttributeError, ValueError) as error:
            self._unrecordable.add(name)
            self.get_logger().error(f'{name}: type {type_name} not available here ({error}); '
                                    'not recorded')
            return
        record = name in self._wanted
        topic = _Topic(name, type_name, record)
        if record:
            definition = message_definition(type_name)
            if definition.encoding != 'ros2msg':
                self.get_logger().warning(f'{name}: no .msg definition of {type_name}, schema '
                                          f'encoding {definition.encoding}')
            self._bag.add_topic(name, definition,
                                [qos_dict(p.qos_profile) for p in publishers],
                                type_hash(type_name))
        callback = (self._clock_callback(topic) if self._sim_time and name == self._clock_topic
                    else self._message_callback(topic))
        # A message-lost handler whose callback never runs: the executor does not take it, the
        # count is taken once, at stop (_take_lost).
        events = SubscriptionEventCallbacks(message_lost=lambda info: None)
        topic.subscription = self.create_subscription(msg_class, name, callback,
                                                      _request_qos(publishers), raw=True,
                                                      event_callbacks=events)
        for handler in topic.subscription.event_handlers:
            if handler.event_type == QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST:
                self.remove_waitable(handler)
                topic.lost_event = handler
        self._topics[name] = topic
        self.get_logger().info(f'recording {name} [{type_name}]' if record else
                               f'reading {name} [{type_name}] for the sim time')

    # -- messages -----------------------------------------------------------------------------

    def _message_callback(self, topic: _Topic):
        perf = time.perf_counter_ns
        wall = time.time_ns
        cost = self._callback_cost

        def on_message(data: bytes) -> None:
            start = perf()
            topic.received += 1
            self._received += 1
            if self._sim_time:
                if self._clock_ns is None:
                    self._hold(topic, data)
                    return
                self._write(topic, self._clock_ns, data, topic.received)
            else:
                self._write(topic, wall(), data, topic.received)
            cost.add(perf() - start)
        return on_message

    def _clock_callback(self, topic: _Topic):
        perf = time.perf_counter_ns
        cost = self._callback_cost

        def on_clock(data: bytes) -> None:
            start = perf()
            topic.received += 1
            self._received += 1
            now = stamp_ns(data, 4)
            if now is None:
                self._warn_once('clock', f'{topic.name}: a message without a valid time')
                now = self._clock_ns or 0
            first = self._clock_ns is None
            self._clock_ns = now
            if first:
                self._flush_pending(now)
            if topic.record:
                self._write(topic, now, data, topic.received)
            cost.add(perf() - start)
        return on_clock

    def _take_lost(self, topic: _Topic) -> None:
        """Read, once, how many messages DDS reports lost before they reached the recorder.

        A reliable publisher keeps only its history depth for a reader that lags; the
        subscription's message-lost status counts what it dropped (``total_count``). It is
        taken here, at stop, and not by the executor whenever DDS reports a loss: with
        rmw_fastrtps 8.4 (Jazzy) ``rmw_take_event`` holds the event mutex while it asks the
        DataReader for its status, and a DDS thread holds the DataReader's mutex while it
        reports a loss into that event: taken during a burst of losses, the two deadlocked
        (the recorder hung for good; ros2/rmw_fastrtps#890).
        """
        handler, topic.lost_event = topic.lost_event, None
        if handler is None:
            return
        # rclpy has no public take outside a wait set: take_data() reads once is_ready() set this.
        handler._ready_to_take_data = True
        try:
            info = handler.take_data()
        except Exception as error:      # noqa: BLE001 - a context already shut down
            info = None
            self._warn_once(f'lost {topic.name}', f'{topic.name}: message-lost count not '
                            f'read ({error})')
        self.add_waitable(handler)      # back, for destroy_subscription to remove it
        if info is not None:
            topic.lost = info.total_count

    def _write(self, topic: _Topic, log_time: int, data: bytes, sequence: int) -> None:
        """Write one serialized message with its times [ns] and sequence number.

        log_time is the recorder's ROS time at receive: the system clock, or, with
        ``use_sim_time``, the newest ``/clock`` received. The recorder reads that from its
        own ``/clock`` subscription (the value rclpy's time source sets the node clock to)
        because only there "no /clock yet" differs from "sim time 0"; messages that come
        before the first ``/clock`` are held and written with the first clock's time
        (Jazzy's rosbag2 waits for ``/clock`` before it subscribes; in lockstep that would
        stall the start). publish_time is the message's leading stamp (``header.stamp``,
        ``Clock.clock``, ``Log.stamp``), read from 8 bytes of the CDR, when the type starts
        with one, else log_time. ``sequence`` counts the messages received on the topic from
        1, so a gap would show a message not written.
        """
        publish_time = log_time
        if topic.stamp_offset is not None:
            stamp = stamp_ns(data, topic.stamp_offset)
            if stamp is not None:
                publish_time = stamp
        start = time.thread_time_ns()
        try:
            self._bag.write(topic.name, log_time, publish_time, data, sequence)
        except Exception as error:      # noqa: BLE001 - disk full, closed file, ...: count it
            topic.failed += 1
            self._warn_once(f'write {type(error).__name__}',
                            f'{topic.name}: a message could not be written ({error})')
            return
        self._write_cost.add(time.thread_time_ns() - start)
        topic.written += 1

    def _hold(self, topic: _Topic, data: bytes) -> None:
        if len(self._pending) >= PENDING_LIMIT:
            topic.failed += 1
            self._warn_once('pending', f'no /clock yet and {PENDING_LIMIT} messages held: '
                                       'dropping further ones until it comes')
            return
        self._pending.append((topic, data, topic.received))

    def _flush_pending(self, log_time: int) -> None:
        pending, self._pending = self._pending, []
        for topic, data, sequence in pending:
            self._write(topic, log_time, data, sequence)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text + ' (reported once; counted)')

    def _on_chunk_timer(self) -> None:
        if not self._bag.closed:
            self._bag.close_chunk_if_older(self._chunk_max_age)

    # -- stop ---------------------------------------------------------------------------------

    @property
    def counts(self) -> dict[str, tuple[int, int, int, int]]:
        """``{topic: (received, written, not written, lost in transport)}``, recorded topics."""
        return {name: (t.received, t.written, t.failed, t.lost)
                for name, t in self._topics.items() if t.record}

    def destroy_node(self) -> None:
        """Close the bag first: also after an external shutdown, when run_node skips stop()."""
        self.stop()
        super().destroy_node()

    def stop(self) -> None:
        """Close the bag (summary, metadata.yaml) and log what was recorded.

        Before it the recorder takes what is already delivered (``drain_timeout``, in
        :func:`_drain`); after it, it logs the counts of every topic.
        """
        if self._bag.closed:
            return
        log = self.get_logger()
        if self._pending:
            log.warning(f'no /clock came: {len(self._pending)} messages written with log '
                        'time 0')
            self._flush_pending(0)
        try:
            self._bag.close()
        except OSError as error:
            log.error(f'closing {self._bag.path} failed: {error}')
        failed = lost = 0
        for name in self._wanted:
            topic = self._topics.get(name)
            if topic is None:
                log.info(f'  {name}: never published, not recorded')
                continue
            self._take_lost(topic)
            failed += topic.failed
            lost += topic.lost
            log.info(f'  {name} [{topic.type_name}]: {topic.received} received, '
                     f'{topic.written} written' +
                     (f', {topic.failed} not written' if topic.failed else '') +
                     (f', {topic.lost} lost in transport' if topic.lost else ''))
        log.info(f'bag {self._bag.folder}: {_plural(self._bag.message_count, "message")} on '
                 f'{_plural(len(self.counts), "topic")}, {self._bag.bytes_written} bytes')
        log.info(f'write cost per message (CPU time): {self._write_cost.text()}')
        log.info(f'callback duration (wall time): {self._callback_cost.text()}')
        if failed:
            log.warning(f'{failed} messages received could not be written (see above)')
        if lost:
            log.warning(f'{lost} messages were lost in transport, reported by DDS (counts above)')


def _drain(executor, node: SeaRecorder, signals) -> None:
    """Spin on while delivered messages keep coming (a second signal ends it at once)."""
    deadline = time.monotonic() + node.drain_timeout
    count, quiet_since = node.received_total, time.monotonic()
    while rclpy.ok() and signals() < 2:
        now = time.monotonic()
        if now >= deadline or now - quiet_since >= _QUIET:
            return
        executor.spin_once(timeout_sec=0.02)
        if node.received_total != count:
            count, quiet_since = node.received_total, time.monotonic()


def main(args=None) -> int:
    """Entry point of ``ros2 run sea_bag sea_record``.

    :func:`sea_ros_common.runner.run_node` (own SIGINT/SIGTERM handlers, exit 0 after a clean
    stop, 2 with a one-line error for bad startup parameters), with the drain of the delivered
    messages before the bag is closed.
    """
    return run_node(SeaRecorder, PROGRAM, args, drain=_drain)


if __name__ == '__main__':
    raise SystemExit(main())
