"""sea_plant_sim_node: N simulated SEAs (the paper's single-axis testbed, Fig. 2, N times).

A thin adapter around :class:`sea_core.actuator_bank.ActuatorBank` (eqs. 1-2 with each
joint's non-idealities and environment at its output; one joint is a SimulatedActuator).
Each step it publishes all joints in one ``joint_states`` (position, velocity, spring torque
as effort), one spring_torque, and as monitoring one external_torque and the private ground
truth, all stamped with the step's time; then it holds the motor current commands over the
step (zero-order hold). Time modes, monitoring topics, per-joint parameters and the
amplifiers' fail-safe: :class:`SeaPlantSimNode`.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from sea_core.params import SeaParameterError
from sea_core.simulator import (JOINT_TABLES, JOINTS, AmplifierFailSafe, LockstepSchedule,
                                actuator_bank_from_mapping, readers_missing, simulator_table,
                                start_readers)
from sea_msgs.msg import JointTorque, MotorCurrentCommand, PlantGroundTruth
from sea_ros_common import diagnostics, interfaces as io
from sea_ros_common.parameters import (ParameterBinding, StartupParameterError,
                                        declare_joints, joint_table_specs, table_specs)
from sea_ros_common.cdr import FixedLayout, KnownLayouts
from sea_ros_common.hotpath import HotPath, HotPathOwner
from sea_ros_common.realtime import REALTIME_TABLE, configure_thread
from sea_ros_common.runner import run_node

from .messages import StepMessages

__all__ = ['SeaPlantSimNode', 'NODE_TABLE', 'JOINT_TABLES', 'main']

#: Parameters of the simulator's plumbing, node-wide (sea_core.simulator's rows, the control
#: thread's among them; the physics are JOINT_TABLES).
NODE_TABLE = simulator_table(REALTIME_TABLE)


class SeaPlantSimNode(HotPathOwner, Node):
    """The simulator node: one actuator step per period, in lockstep or in realtime.

    Two time modes:

    - ``lockstep``: the simulator owns time. It publishes ``/clock``, and each step waits
      for the command stamped with that step's time, so the same inputs and seed give the
      same run on a busy machine as on an idle one. Until a first command comes it re-sends
      step 0 (waiting for a controller, and for the matched readers each topic needs,
      :func:`~sea_core.simulator.start_readers`: ``wait_for_subscribers`` on joint_states,
      ``wait_for_recorders`` on every topic); afterwards a command that does not come within
      ``command_timeout`` lets the step proceed with the last command, counted, so a dead
      controller never hangs it. ``real_time_factor`` > 0 keeps sim time from running ahead
      of that multiple of wall time.
    - ``realtime``: steps on the wall clock at ``rate_hz``, on absolute deadlines in a thread
      of its own (optionally pinned and SCHED_FIFO; with ``wait_for_recorders`` > 0 the first
      step waits for the same readers as in lockstep, so a recorder has every step); from the
      first command on, a step not answered when the next one is due is counted late and the
      last command is kept. The step a command answers in time is computed when the command
      comes, and its measurements go out at the deadline (as a sensor samples at it), so the
      time the plant's step and the messages take is not on the loop's path; a second
      command before the deadline (a re-sent or an older one) is kept for the step after.

    Only joint_states and spring_torque close the loop; external_torque and the ground truth
    (and /clock) are monitoring and go every ``monitor_decimation`` steps (1: every step,
    what an experiment records).

    Joints: ``joints`` names them (default one, ``sea_joint``); each has its own plant,
    non-idealities and environment (``plant.k`` for one joint, ``knee.plant.k`` for several)
    and its own noise stream (:func:`~sea_core.actuator_bank.joint_seeds` of ``seed``).

    The amplifiers fail safe, as motor drives do, each joint on its own
    (:class:`~sea_core.simulator.AmplifierFailSafe`, the ROS-free part): a command is
    ``name[]``/``current[]`` (an empty ``name`` means the joints in order); a joint whose
    entry is not finite, that the command does not name, that it names more than once, or
    whose entry is missing (``current`` shorter than the names) applies zero current: an
    amplifier fault, counted per joint and per kind, warned once per kind (an unknown name or
    a surplus entry is counted and warned too; it has no joint to zero). The other joints
    follow the command. An entry beyond the joint's ``nonideal.amplifier_current_limit`` is
    applied at the limit, as a drive saturates at its peak current (counted, warned once).
    A joint with no valid command for ``command_watchdog`` seconds of wall time (a dead
    controller) applies zero current until a valid one comes, in both modes. All of it is in
    ``/diagnostics``. When a lockstep step is due is
    :class:`~sea_core.simulator.LockstepSchedule`'s.
    """

    def __init__(self, **kwargs):
        super().__init__('sea_plant_sim_node', **kwargs)
        self._joints = tuple(declare_joints(self, JOINTS))
        specs = {name: spec for table, prefix in JOINT_TABLES
                 for name, spec in joint_table_specs(self._joints, table, prefix).items()}
        specs.update(table_specs(spec for spec in NODE_TABLE if spec is not JOINTS))
        self._params = ParameterBinding(self, specs, apply=self._apply_parameters)
        values = self._params.values()
        self._lockstep = values['time_mode'] == 'lockstep'
        self._period = 1.0 / values['rate_hz']
        self._steps_total = (round(values['duration'] / self._period)
                             if values['duration'] > 0.0 else None)
        # The matched readers each published topic needs before step 0 (a recorder's too).
        self._start_readers = start_readers(values['wait_for_subscribers'],
                                            values['wait_for_recorders'], self._lockstep)
        self._monitor_decimation = values['monitor_decimation']
        self._thread_settings = (values['realtime_priority'], values['cpu_core'])
        try:
            self._actuator = actuator_bank_from_mapping({**values, 'joints': self._joints})
        except SeaParameterError as error:
            raise StartupParameterError(str(error)) from None
        n = len(self._joints)
        self.finished = False
        self._current = np.zeros(n)
        # The amplifiers' fail-safe (sea_core): faults, saturation and watchdog, logged here.
        self._amplifier = AmplifierFailSafe(
            self._joints, [ni.amplifier_current_limit for ni in self._actuator.nonideals],
            values['command_watchdog'], self._log)
        self._schedule = LockstepSchedule(self._period, values['command_timeout'],
                                          values['start_retry'], values['real_time_factor'])
        self._awaiting = None          # stamp key of the published step awaiting its command
        self._answered = False         # realtime: a command came
        self._started = False          # realtime: step 0 published
        self._ahead = False            # realtime: the next step taken, its messages filled
        self._filled = None            # realtime: those messages
        self._late = 0
        self._overruns = 0             # realtime: deadlines skipped, the loop a step behind
        self._undecodable = 0          # commands the serializer refused (dropped)
        # The command is taken by the stepping thread (a HotPath), not the executor; the
        # executor's callbacks share the actuator and counters with it under this lock.
        self._hot = HotPath(self)
        self._lock = self._hot.lock
        self._steps = 0
        self._steps_at_report = 0
        self._report_time = time.monotonic()

        # The step's messages kept serialized (FixedLayout): each step writes its numbers
        # into their bytes and publishes them; no message is built or converted per step.
        self._clock_layout = FixedLayout(ClockMsg(), stamp='clock')
        self._step_messages = StepMessages(self._joints)
        self._joint_pub = self.create_publisher(JointState, io.JOINT_STATES, io.LOOP_QOS)
        self._torque_pub = self.create_publisher(JointTorque, io.SPRING_TORQUE, io.LOOP_QOS)
        self._external_pub = self.create_publisher(JointTorque, io.EXTERNAL_TORQUE, io.LOOP_QOS)
        self._truth_pub = self.create_publisher(PlantGroundTruth, io.GROUND_TRUTH, io.LOOP_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, io.DIAGNOSTICS, 10)
        # Taken serialized: the controller's commands are read in place (cdr.KnownLayouts).
        self._command_reader = KnownLayouts(FixedLayout(
            MotorCurrentCommand(name=self._joints, current=[0.0] * n), ('current',)))
        self._command_sub = self._hot.subscribe(
            MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND, self._on_command_data, io.LOOP_QOS,
            raw=True)
        self._readers = {'joint_states': self._joint_pub, 'spring_torque': self._torque_pub,
                         'external_torque': self._external_pub, 'ground_truth': self._truth_pub}
        if self._lockstep:
            self._clock_pub = self.create_publisher(ClockMsg, io.CLOCK, io.CLOCK_QOS)
            self._readers['clock'] = self._clock_pub
        self.create_timer(values['diagnostics_period'], self._hot.locked(self._publish_diagnostics),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        # Every step is taken by this thread, on absolute deadlines (realtime) or on the
        # awaited command (lockstep): a drifting executor timer lost steps, and an executor
        # round per command cost more than the step.
        self._hot.start(self._run_thread, 'sea_sim_steps')
        what = (f'joint {self._joints[0]!r}' if n == 1 else
                f'{n} joints ({", ".join(self._joints[:5])}{", ..." if n > 5 else ""})')
        self.get_logger().info(
            f'simulating {what} at {values["rate_hz"]:g} Hz, '
            f'{values["time_mode"]}, {values["substeps"]} sub-steps, seed {values["seed"]}')

    def _log(self, level: str, text: str) -> None:
        """What the amplifiers report (AmplifierFailSafe's ``log``), to the node's logger."""
        # One call per severity: rclpy's logger refuses a second severity from one call site.
        logger = self.get_logger()
        if level == 'error':
            logger.error(text)
        elif level == 'warning':
            logger.warning(text)
        else:
            logger.info(text)

    def _apply_parameters(self, values: dict) -> None:
        with self._lock:
            self._schedule.command_timeout = values['command_timeout']
            self._amplifier.watchdog = values['command_watchdog']
            self._monitor_decimation = values['monitor_decimation']
            self._schedule.set_real_time_factor(values['real_time_factor'],
                                                self._actuator.step_index, time.monotonic())
        self._hot.wake()                     # the thread's wait ends on the new values

    # -- publishing a step --------------------------------------------------------------------

    def _stamp(self):
        if self._lockstep:
            nanoseconds = round(self._actuator.step_index * self._period * 1e9)
        else:
            nanoseconds = self.get_clock().now().nanoseconds
        return nanoseconds

    def _publish_step(self) -> None:
        self._send_step(self._fill_step())

    def _fill_step(self) -> tuple:
        # The messages of the actuator's present step (stamped when sent).
        monitor = self._actuator.step_index % self._monitor_decimation == 0
        return self._step_messages.fill(self._actuator, monitor)

    def _send_step(self, layouts: tuple) -> None:
        nanoseconds = self._stamp()
        # Awaited before it is out: the answer may come (on the executor's thread) at once.
        self._awaiting = nanoseconds
        joint, torque, external, truth = layouts
        # Published serialized (FixedLayout): what publish(msg) sends, without converting.
        if external is not None and self._lockstep:
            self._clock_pub.publish(self._clock_layout.payload(nanoseconds))
        self._joint_pub.publish(joint.payload(nanoseconds))
        self._torque_pub.publish(torque.payload(nanoseconds))
        if external is not None:
            # After the loop's two: the controller works while these go out.
            self._external_pub.publish(external.payload(nanoseconds))
            self._truth_pub.publish(truth.payload(nanoseconds))

    def _advance(self) -> None:
        if self._take_step():
            self._publish_step()

    def _take_step(self) -> bool:
        """One actuator step with the present command; False when that ends the run."""
        self._actuator.step(self._current)   # the amplifiers saturate what is beyond the limit
        self._steps += 1
        if self._steps_total is not None and self._actuator.step_index >= self._steps_total:
            self.finished = True
            self._awaiting = None
            self.get_logger().info(f'{self._actuator.time:g} s simulated in {self._steps} '
                                   f'steps, {self._late} late commands: done')
            self._publish_diagnostics()     # the final counts, for whoever ran it
            return False
        return True

    # -- the amplifier --------------------------------------------------------------------------

    def _command_value(self, names, current, in_order: bool = False) -> np.ndarray | float:
        """The currents the amplifiers are commanded for a command's ``names`` and
        ``current`` [A] (``in_order``: known to name every joint in order), one per joint
        (AmplifierFailSafe.command)."""
        return self._amplifier.command(names, current, time.monotonic(), in_order)

    def _check_watchdog(self) -> None:
        """Zero current for each joint whose last valid command is ``command_watchdog``
        seconds old."""
        self._current = self._amplifier.check_watchdog(self._current, time.monotonic())

    # -- lockstep -----------------------------------------------------------------------------

    def _readers_matched(self) -> bool:
        """Each published topic has the reliable readers it needs before step 0
        (sea_core.simulator.start_readers: wait_for_subscribers, wait_for_recorders).

        Only reliable readers count: a best-effort one (a live view such as sea_foxglove's,
        which takes samples at a display rate) may miss steps by its own contract, and
        counting it would start a run before the readers that must see every step."""
        matched = {topic: self._reliable_readers(self._readers[topic].topic_name)
                   for topic in self._start_readers}
        return not readers_missing(self._start_readers, matched)

    def _reliable_readers(self, topic: str) -> int:
        return sum(info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                   for info in self.get_subscriptions_info_by_topic(topic))

    def _controller_present(self) -> bool:
        return self._command_sub.get_publisher_count() > 0 and self._readers_matched()

    def _on_command_data(self, data: bytes) -> None:
        """A serialized command (the hot path takes them raw): read in place when it has the
        layout the controller sends (every joint in order; cdr.KnownLayouts), else
        deserialized and handled as a message."""
        key, read = self._command_reader.take(data)
        if key is not None:
            self._command(key, self._joints, read[0], True)
        elif read is not None:
            self._on_command(read)
        else:
            # Bytes the serializer refuses (only a raw publisher can send them): dropped.
            if not self._undecodable:
                self.get_logger().warning(
                    f'motor_current_command: a message of {len(data)} bytes that is not a '
                    'valid sea_msgs/MotorCurrentCommand: dropped (reported once; counted in '
                    '/diagnostics)')
            self._undecodable += 1

    def _on_command(self, msg: MotorCurrentCommand) -> None:
        self._command(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                      msg.name, msg.current)

    def _command(self, key: int, names, current, in_order: bool = False) -> None:
        # On the stepping thread, under the lock (HotPath.spin_once): a command stamped
        # ``key`` [ns], its names and currents (see _command_value).
        if not self._lockstep:
            self._current = self._command_value(names, current, in_order)
            # Late commands count from the first command on, in time or not: a controller
            # that always answers a step behind never matches the step awaited, and counting
            # from the first match alone reported it as never late.
            self._answered = True
            if key == self._awaiting:
                self._awaiting = None      # answered in time
                if not self.finished:
                    # The step now; its measurements wait for the deadline.
                    self._check_watchdog()
                    self._ahead = self._take_step()
                    if self._ahead:
                        self._filled = self._fill_step()
            return
        if self.finished or key != self._awaiting:
            return      # an answer to a step already taken (after a timeout)
        self._current = self._command_value(names, current, in_order)
        if not self._schedule.answer(self._actuator.step_index, time.monotonic()):
            # Ahead of real_time_factor x wall time: the loop takes the step when due.
            self._awaiting = None
            return
        self._advance()
        self._schedule.taken(time.monotonic())

    def _lockstep_due(self, now: float) -> float:
        """Take what is due at ``now`` (under the lock); return when to look again [s]."""
        action, wake_at = self._schedule.due(now)
        if action == 'retry':
            # Waiting for a controller: (re-)send step 0 once one is there.
            if self._controller_present():
                self._publish_step()
        elif action == 'held':
            self._advance()
        elif action == 'late':
            # No command within command_timeout: go on with the last one, counted.
            self._late += 1
            self._check_watchdog()
            self._advance()
        return wake_at

    def _run_lockstep(self) -> None:
        while True:
            with self._lock:
                if self._hot.stopping or self.finished:
                    return
                wake_at = self._lockstep_due(time.monotonic())
            self._hot.spin_once(max(0, int((wake_at - time.monotonic()) * 1e9)))

    # -- realtime -----------------------------------------------------------------------------

    def _run_thread(self) -> None:
        if self._lockstep:
            self._run_lockstep()
            return
        for warning in configure_thread(*self._thread_settings):
            self.get_logger().warning(warning)
        period_ns = round(self._period * 1e9)
        deadline = time.monotonic_ns()
        while True:
            # Commands until the step is due; then the step, on the absolute deadline.
            remaining = deadline - time.monotonic_ns()
            while remaining > 0 and not self._hot.stopping:
                self._hot.spin_once(remaining)
                remaining = deadline - time.monotonic_ns()
            with self._lock:
                if self._hot.stopping or self.finished:
                    return
                self._realtime_step()
            deadline += period_ns
            behind = time.monotonic_ns() - deadline
            if behind > period_ns:
                # More than a step behind (a stall): skip the missed deadlines, counted,
                # rather than step in a burst.
                skipped = behind // period_ns
                self._overruns += skipped
                deadline += skipped * period_ns

    def _realtime_step(self) -> None:
        if not self._started:
            if self._start_readers and not self._readers_matched():
                return      # wait_for_recorders: the first step once its readers are there
            self._started = True
            self._publish_step()
            return
        if self._ahead:
            self._ahead = False
            self._send_step(self._filled)
            return
        if self._awaiting is not None and self._answered:
            self._late += 1                # the previous step was not answered in time
        self._check_watchdog()
        self._advance()

    # -- diagnostics and stop -----------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        rate = (self._steps - self._steps_at_report) / max(now - self._report_time, 1e-9)
        self._steps_at_report, self._report_time = self._steps, now
        amplifier = self._amplifier
        if amplifier.any_tripped:
            level = diagnostics.ERROR
            message = 'amplifier watchdog: no valid command, zero current'
        elif self._late or amplifier.faults:
            level, message = diagnostics.WARN, 'running; late or faulty commands counted'
        else:
            level, message = diagnostics.OK, 'running'
        if self._lockstep and not self._schedule.answered:
            message = 'waiting for a controller'
        elif not self._lockstep and not self._started and self._start_readers:
            message = 'waiting for the readers of its topics'
        joints = self._joints
        values = {'steps_per_second': f'{rate:.1f}', 'steps': self._steps,
                  'sim_time': f'{self._actuator.time:.4f}', 'late_commands': self._late,
                  'amplifier_faults': amplifier.faults,
                  'amplifier_saturations': amplifier.saturations,
                  'watchdog_trips': amplifier.watchdog_trips,
                  'watchdog': 'tripped' if amplifier.any_tripped else 'ok',
                  'overruns': self._overruns,
                  'undecodable_commands': self._undecodable,
                  'real_time_factor': f'{self._schedule.real_time_factor:g}',
                  'time_mode': 'lockstep' if self._lockstep else 'realtime',
                  'joints': len(joints)}
        values.update({f'amplifier_faults_{kind}': count
                       for kind, count in amplifier.fault_kinds.items()})
        values['watchdog_tripped_joints'] = ','.join(
            joints[j] for j in np.flatnonzero(amplifier.tripped))
        # Per joint only where there is something to say: 100 joints stay one short status.
        values.update({f'{joints[j]}.amplifier_faults': int(amplifier.joint_faults[j])
                       for j in np.flatnonzero(amplifier.joint_faults)})
        label = joints[0] if len(joints) == 1 else f'{len(joints)} joints'
        self._diagnostics_pub.publish(diagnostics.status_array(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: {label}',
            ','.join(joints), level, message, values))

    def stop(self) -> None:
        """End the stepping thread (before the node goes)."""
        self._hot.stop()

    def destroy_node(self):
        self.stop()
        self._hot.destroy()
        return super().destroy_node()

    @property
    def counters(self) -> dict:
        """Step, late-command and amplifier counters (for tests and the benchmark)."""
        amplifier = self._amplifier
        return {'steps': self._steps, 'late_commands': self._late,
                'undecodable_commands': self._undecodable,
                'sim_time': self._actuator.time, 'amplifier_faults': amplifier.faults,
                'amplifier_saturations': amplifier.saturations,
                'watchdog_trips': amplifier.watchdog_trips,
                'joint_faults': dict(zip(self._joints, amplifier.joint_faults.tolist())),
                **{f'faults_{kind}': count for kind, count in amplifier.fault_kinds.items()}}


def main(args=None) -> int:
    """Entry point of ``ros2 run sea_plant_sim_node sea_plant_sim_node``."""
    return run_node(SeaPlantSimNode, 'sea_plant_sim_node', args)


if __name__ == '__main__':
    raise SystemExit(main())
