"""sea_control_node: the impedance controller cascaded with DOB torque control (Fig. 4), N joints.

A thin adapter around :class:`sea_core.supervisor.ControlSupervisor` (which pairs the joint
states and the spring torques of one sample by their stamp, checks them, keeps the safety
state machine and ticks :class:`sea_core.controller_bank.ControllerBank`): it declares the
parameters, converts messages to numbers and stamps, and publishes what each tick gives, the
motor current commands of all the joints of its ``joints`` parameter in one message (stamped
with the sample's stamp, which is what lets the simulator's lockstep mode match command to
step) and the controller state. Per-joint parameters: :class:`SeaControlNode`.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState

from sea_core.checks import check_controller_values
from sea_core.params import (CONTROLLER_TABLE, PLANT_TABLE, SeaParameterError,
                             controller_from_mapping, joint_mappings, joint_prefixes)
from sea_core.supervisor import (COMMON_CONTROLLER, JOINT_CONTROLLER, JOINTS, LIMITS_TABLE,
                                 PER_JOINT_NAMES, SUPERVISOR_TABLE, ControlSupervisor,
                                 checked_values, pair_check_period, reaction_report)
from sea_msgs.msg import ControllerState, ImpedanceReference, JointTorque, MotorCurrentCommand
from sea_ros_common import diagnostics, interfaces as io
from sea_ros_common.cdr import FixedLayout, KnownLayouts
from sea_ros_common.hotpath import HotPath, HotPathOwner
from sea_ros_common.parameters import (ParameterBinding, declare_joints, joint_table_specs,
                                       table_specs)
from sea_ros_common.realtime import REALTIME_TABLE, configure_thread
from sea_ros_common.runner import run_node

from .messages import CommandMessage, StateMessage

__all__ = ['SeaControlNode', 'NODE_TABLE', 'LIMITS_TABLE', 'PER_JOINT_NAMES', 'main',
           'check_controller_values']

#: Parameters of the node's plumbing (the control law's are sea_core's CONTROLLER_TABLE):
#: node-wide, but for the per-joint limits (LIMITS_TABLE, its last rows).
NODE_TABLE = (JOINTS, *SUPERVISOR_TABLE, *REALTIME_TABLE, *LIMITS_TABLE)

#: JointState's float64[] fields, in the order of a FixedLayout's views.
_JOINT_FIELDS = ('position', 'velocity', 'effort')
_LEVELS = {'ok': diagnostics.OK, 'warn': diagnostics.WARN, 'error': diagnostics.ERROR}


def _stamp_key(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class SeaControlNode(HotPathOwner, Node):
    """The controller node: one tick of all its joints per stamped measurement pair.

    Joints: ``joints`` names them, in the order of every array it publishes. With one joint
    each parameter has its plain name (``Kpi``); with several, the control law's rows (but
    the common ``control_rate_hz``), ``nominal.*`` and the limits exist once per joint as
    ``<joint>.<name>`` (``knee.Kpi``); the rest is node-wide. The stability check runs on the
    set of each joint whose values change (all at startup); one refused joint refuses the
    whole batch, the reason naming the joint.

    Messages: the joint states and spring torques are mapped to the joints by name (once per
    distinct name list, cached; an empty list means the joints in order); names of no joint
    are ignored (counted, warned once: the node may serve a part of a simulator's joints,
    so they do not make the status WARN). References (ImpedanceReference) are whole
    messages: pending until their stamp (0: at once), then every entry they carry applies;
    the joints they do not name keep theirs.

    Safety, per joint, as :class:`sea_core.supervisor.ControlSupervisor`: an invalid
    measurement is never used (the last valid one is held, counted, warned once), a joint
    without a valid measurement for ``sensor_timeout`` gets zero current and resumes, primed,
    when valid samples return; the commands are always finite and within ``current_limit``;
    a parameter set is refused, never a crash, when the stability check cannot reach a
    verdict.
    """

    def __init__(self, **kwargs):
        super().__init__('sea_control_node', **kwargs)
        joints = self._joints = declare_joints(self, JOINTS)
        n = len(joints)
        plain = [spec for spec in NODE_TABLE if spec is not JOINTS and spec not in LIMITS_TABLE]
        specs = {**joint_table_specs(joints, JOINT_CONTROLLER),
                 **joint_table_specs(joints, PLANT_TABLE, 'nominal.'),
                 **joint_table_specs(joints, LIMITS_TABLE),
                 **table_specs(spec for spec in CONTROLLER_TABLE
                               if spec.name in COMMON_CONTROLLER),
                 **table_specs(plain)}
        # The nominal plant is a model the user may refine at runtime (system id).
        dynamic_nominal = {f'{prefix}nominal.{spec.name}': False
                           for prefix in joint_prefixes(joints) for spec in PLANT_TABLE}
        if n > 1:
            # A one-joint file given to several joints: its plain names declare nothing
            # (ROS ignores an override nothing declares), so say so rather than run defaults.
            # rclpy has no public view of the overrides before they are declared.
            plain_given = [name for name in PER_JOINT_NAMES if name in self._parameter_overrides]
            if plain_given:
                self.get_logger().warning(
                    f'{", ".join(plain_given)} given without a joint, but this node controls '
                    f'{n} joints: ignored; per joint they are <joint>.<name> '
                    f'({joints[0]}.{plain_given[0]})')
        self._accepted = None       # per joint: the values its last check accepted
        self._params = ParameterBinding(self, specs, check=self._check_values,
                                        apply=self._apply_parameters, read_only=dynamic_nominal)
        values = self._params.values()
        mappings = joint_mappings(values, joints, PER_JOINT_NAMES)
        self._accepted = [checked_values(mapping) for mapping in mappings]
        configs = [controller_from_mapping(mapping, others='ignore') for mapping in mappings]

        self._command_pub = self.create_publisher(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND,
                                                  io.LOOP_QOS)
        self._state_pub = self.create_publisher(ControllerState, io.CONTROLLER_STATE,
                                                io.LOOP_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, io.DIAGNOSTICS, 10)
        # Each message kept serialized with its names (FixedLayout): a tick writes the stamp
        # and the numbers into its bytes and publishes them.
        self._command = CommandMessage(joints)
        self._state = StateMessage(joints, configs[0].period)
        self.loop = ControlSupervisor(
            joints, configs, mappings, values['sensor_timeout'], values['pair_timeout'],
            values['state_decimation'], sink=self, log=self.get_logger())
        self._set_gain_fields()
        # The two measurements are taken by the control thread (a HotPath), not the executor;
        # the executor's callbacks share the controller's state with it under this lock.
        self._hot = HotPath(self)
        self._lock = self._hot.lock
        # Taken serialized: the simulator's messages are read in place (cdr.KnownLayouts).
        zeros = [0.0] * n
        self._joint_reader = KnownLayouts(FixedLayout(
            JointState(name=list(joints), **{field: zeros for field in _JOINT_FIELDS}),
            _JOINT_FIELDS))
        self._torque_reader = KnownLayouts(FixedLayout(
            JointTorque(name=list(joints), torque=zeros), ('torque',)))
        self._joint_sub = self._hot.subscribe(JointState, io.JOINT_STATES,
                                              self._on_joint_state_data, io.LOOP_QOS, raw=True)
        self._torque_sub = self._hot.subscribe(JointTorque, io.SPRING_TORQUE,
                                               self._on_spring_torque_data, io.LOOP_QOS,
                                               raw=True)
        self._reference_sub = self.create_subscription(
            ImpedanceReference, io.IMPEDANCE_REFERENCE, self._hot.locked(self._on_reference),
            io.REFERENCE_SUBSCRIPTION_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Health timers run on the steady clock: they must fire when sim time stands still.
        # The pair timeout is a periodic check of the pending half's age, never a one-shot
        # timer reset per sample: rclpy's EventsExecutor (Jazzy) dispatches every timer that is
        # due again each time any timer of the node is reset, so a reset per sample made the
        # watchdog and diagnostics timers fire in bursts under load, which starved the
        # subscriptions (in realtime mode at 1 kHz the controller stopped ticking). A half
        # waits between pair_timeout and pair_timeout + the check period.
        self._pair_timer = self.create_timer(pair_check_period(self.loop.pair_timeout),
                                             self._hot.locked(self.loop.pair_timeout_check),
                                             clock=steady)
        self._watchdog = self.create_timer(self.loop.sensor_timeout / 5.0,
                                           self._hot.locked(self.loop.watchdog), clock=steady)
        self._diagnostics_timer = self.create_timer(
            values['diagnostics_period'], self._publish_diagnostics, clock=steady)
        settings = (values['realtime_priority'], values['cpu_core'])
        self._hot.start(lambda: self._run_thread(settings), 'sea_control_loop')
        rate = self.loop.bank.control_rate_hz
        if n == 1:
            config = configs[0]
            self.get_logger().info(
                f'controlling joint {joints[0]!r} at {rate:g} Hz, '
                f'Kpi = {config.Kpi:g} N*m/rad, Kdi = {config.Kdi:g} N*m*s/rad, '
                f'DOB {"on" if config.dob_enabled else "off"}')
        else:
            gains = ', '.join(f'{joint} (Kpi {c.Kpi:g}, Kdi {c.Kdi:g}, DOB '
                              f'{"on" if c.dob_enabled else "off"})'
                              for joint, c in zip(joints, configs))
            self.get_logger().info(f'controlling {n} joints at {rate:g} Hz: {gains}')

    def _run_thread(self, settings: tuple[int, int]) -> None:
        for warning in configure_thread(*settings):
            self.get_logger().warning(warning)
        while not self._hot.stopping:
            self._hot.spin_once(100_000_000)    # handlers run under the lock

    # -- parameters ---------------------------------------------------------------------------

    def _check_values(self, values: dict) -> None:
        """check_controller_values for each joint whose set changes (every joint at startup);
        the first refusal refuses the whole set, naming the joint when there are several."""
        mappings = joint_mappings(values, self._joints, PER_JOINT_NAMES)
        loop = getattr(self, 'loop', None)      # None while the parameters are declared
        for j, mapping in enumerate(mappings):
            if self._accepted is not None and checked_values(mapping) == self._accepted[j]:
                continue
            try:
                # The running design: the filters a change does not enter are not rebuilt.
                check_controller_values(mapping, None if loop is None else loop.bank.designs[j])
            except SeaParameterError as error:
                if len(self._joints) == 1:
                    raise
                raise SeaParameterError(f'{self._joints[j]}: {error}') from None

    def _apply_parameters(self, values: dict) -> None:
        mappings = joint_mappings(values, self._joints, PER_JOINT_NAMES)
        configs = [controller_from_mapping(mapping, others='ignore') for mapping in mappings]
        with self._lock:
            # Between ticks (under the lock): takes effect at the next tick, bumplessly.
            self._accepted = [checked_values(mapping) for mapping in mappings]
            loop = self.loop
            if loop.reconfigure(configs, mappings):
                self._set_gain_fields()
            loop.state_decimation = values['state_decimation']
            if values['sensor_timeout'] != loop.sensor_timeout:
                loop.sensor_timeout = values['sensor_timeout']
                self._watchdog.timer_period_ns = int(loop.sensor_timeout / 5.0 * 1e9)
                self._watchdog.reset()
            if values['pair_timeout'] != loop.pair_timeout:
                loop.pair_timeout = values['pair_timeout']
                self._pair_timer.timer_period_ns = int(pair_check_period(loop.pair_timeout)
                                                       * 1e9)

    def _set_gain_fields(self) -> None:
        configs = self.loop.bank.configs
        self._state.set_gains([config.Kpi for config in configs],
                              [config.Kdi for config in configs])

    # -- messages in ----------------------------------------------------------------------------

    def _take(self, reader: KnownLayouts, data: bytes, topic: str, on_message) -> tuple | None:
        """``(stamp [ns], arrays)`` of serialized ``data`` read in place by ``reader``, or
        None once ``data`` went the slow way: deserialized and handed to ``on_message``, or,
        if the serializer refuses it (only a raw publisher can send such bytes), dropped,
        counted and warned once."""
        key, read = reader.take(data)
        if key is not None:
            self.loop.received_ns = time.perf_counter_ns()
            return key, read
        if read is not None:
            on_message(read)
            return None
        self.loop.undecodable(topic, len(data), reader.msg_type.__name__)
        return None

    def _on_joint_state_data(self, data: bytes) -> None:
        """A serialized joint state (the hot path takes them raw): read in place when it has
        the layout the simulator sends (every joint in order, three arrays of an entry per
        joint; cdr.KnownLayouts), else deserialized and handled as a message."""
        taken = self._take(self._joint_reader, data, 'joint_states', self._on_joint_state)
        if taken is not None:
            key, (position, velocity, _) = taken
            self.loop.joint_state_in_order(key, position, velocity)

    def _on_joint_state(self, msg: JointState) -> None:
        self.loop.received_ns = time.perf_counter_ns()
        self.loop.joint_state(_stamp_key(msg.header.stamp), msg.name, msg.position,
                              msg.velocity)

    def _on_spring_torque_data(self, data: bytes) -> None:
        """A serialized spring torque: as :meth:`_on_joint_state_data`."""
        taken = self._take(self._torque_reader, data, 'spring_torque', self._on_spring_torque)
        if taken is not None:
            key, (torque,) = taken
            self.loop.spring_torque_in_order(key, torque)

    def _on_spring_torque(self, msg: JointTorque) -> None:
        self.loop.received_ns = time.perf_counter_ns()
        self.loop.spring_torque(_stamp_key(msg.header.stamp), msg.name, msg.torque)

    def _on_reference(self, msg: ImpedanceReference) -> None:
        self.loop.reference(_stamp_key(msg.header.stamp), msg.name, msg.position,
                            msg.velocity, msg.feedforward_torque)

    # -- messages out (the supervisor's sink) ---------------------------------------------------

    def command(self, current, key: int | None) -> None:
        """Publish the command ``current`` [A], stamped ``key`` (the sample's stamp [ns];
        None: now)."""
        # Serialized (FixedLayout): what publish(msg) sends, without converting a message.
        self._command_pub.publish(self._command.fill(
            self.get_clock().now().nanoseconds if key is None else key, current))

    def state(self, key: int, inputs: tuple, out, current, saturated, dob_enabled) -> None:
        """Publish the controller state of a tick (sea_core.supervisor.CommandSink.state)."""
        self._state_pub.publish(self._state.fill(key, inputs, out, current, saturated,
                                                 dob_enabled))

    # -- diagnostics and stop -----------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        # The snapshot under the lock; the percentiles and the message outside it, so the
        # report never holds up a tick.
        with self._lock:
            level, message, values, window = self.loop.report()
        values.update(reaction_report(window))
        joints = ', '.join(self._joints)
        self._diagnostics_pub.publish(diagnostics.status_array(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: {joints}',
            joints, _LEVELS[level], message, values))

    def stop(self) -> None:
        """Last words: the control thread ends, zero current for every joint, and wait
        (briefly) until the subscribers have it."""
        self._hot.stop()
        self.command(np.zeros(len(self._joints)), None)
        self._command_pub.wait_for_all_acked(Duration(seconds=0.5))

    def destroy_node(self):
        self._hot.stop()
        self._hot.destroy()
        return super().destroy_node()

    @property
    def joints(self) -> list[str]:
        """The joints controlled, in the order of the arrays published."""
        return list(self._joints)

    @property
    def counters(self) -> dict:
        """Tick, miss and fault counters, summed over the joints (for tests and the
        benchmark)."""
        return self.loop.counters


def main(args=None) -> int:
    """Entry point of ``ros2 run sea_control_node sea_control_node``."""
    return run_node(SeaControlNode, 'sea_control_node', args)


if __name__ == '__main__':
    raise SystemExit(main())
