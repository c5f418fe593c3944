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

import re
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from sea_core.actuator import (ACTUATOR_TABLE, ENVIRONMENT_TABLE, environment_from_mapping,
                               nonidealities_from_mapping)
from sea_core.actuator_bank import ActuatorBank, joint_seeds
from sea_core.params import (PLANT_TABLE, ChoiceSpec, JointNamesSpec, ParameterSpec,
                             SeaParameterError, joint_mappings, joint_prefixes,
                             match_names, plant_from_mapping)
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

#: Each joint's physics, as ``<prefix><row>`` (one joint) or ``<joint>.<prefix><row>``.
JOINT_TABLES = ((PLANT_TABLE, 'plant.'), (ACTUATOR_TABLE, 'nonideal.'),
                (ENVIRONMENT_TABLE, 'environment.'))

#: Parameters of the simulator's plumbing, node-wide (the physics are sea_core's tables).
NODE_TABLE = (
    JointNamesSpec('joints', list, default=['sea_joint'], unit='-', read_only=True,
                   description='the simulated joints, in the order of joint_states; one '
                   'joint has the plain plant.*, nonideal.*, environment.* parameters, each '
                   'of several its own (knee.plant.k for the joint knee)'),
    ChoiceSpec('time_mode', str, default='lockstep', unit='-', read_only=True,
               description='lockstep: the simulator owns time and waits for each command; '
               'realtime: steps on the wall clock', choices=('lockstep', 'realtime')),
    ParameterSpec('rate_hz', float, default=5000.0, unit='Hz', low=10.0, high=100000.0,
                  read_only=True, description='step rate; the controller ticks once per step'),
    ParameterSpec('substeps', int, default=10, unit='-', low=1, high=1000, read_only=True,
                  description='integration sub-steps per step (friction and the hand are '
                  'evaluated at each)'),
    ParameterSpec('seed', int, default=0, unit='-', low=0, high=2 ** 31 - 1, read_only=True,
                  description='seed of the sensor noise (several joints: one independent '
                  'stream each, drawn from it)'),
    ParameterSpec('command_timeout', float, default=2.0, unit='s', low=1e-4, high=60.0,
                  description='lockstep: wait this long for a step\'s command before going on '
                  'with the last (long: on a loaded machine a live controller can take 0.5 s)'),
    ParameterSpec('start_retry', float, default=0.1, unit='s', low=1e-3, high=10.0, read_only=True,
                  description='lockstep: re-send step 0 this often until a controller answers'),
    ParameterSpec('wait_for_subscribers', int, default=1, unit='-', low=1, high=1000,
                  read_only=True, description='lockstep: start once this many subscribers are '
                  'matched on joint_states (the controller, plus a recorder or a test that must '
                  'see step 0)'),
    ParameterSpec('command_watchdog', float, default=0.05, unit='s', low=0.0, high=10.0,
                  description='amplifier watchdog: no valid command for a joint for this long '
                  '(wall clock) and its amplifier applies zero current until the next one, in '
                  'both time modes (0: off)'),
    ParameterSpec('real_time_factor', float, default=0.0, unit='-', low=0.0, high=1000.0,
                  description='lockstep: 0 steps as fast as the controller answers; r > 0 never '
                  'lets sim time run ahead of r times the wall time (1: as Gazebo does)'),
    ParameterSpec('monitor_decimation', int, default=1, unit='-', low=1, high=100000,
                  description='publish external_torque, ground_truth and /clock every this many '
                  'steps (1: every step, as experiments record; joint_states and spring_torque '
                  'always go every step)'),
    *REALTIME_TABLE,
    ParameterSpec('duration', float, default=0.0, unit='s', low=0.0, high=1.0e6, read_only=True,
                  description='simulated time after which the node ends by itself; 0 runs until '
                  'stopped'),
    ParameterSpec('diagnostics_period', float, default=1.0, unit='s', low=0.05, high=60.0,
                  read_only=True, description='period of the /diagnostics status'),
)



class SeaPlantSimNode(HotPathOwner, Node):
    """The simulator node: one actuator step per period, in lockstep or in realtime.

    Two time modes:

    - ``lockstep``: the simulator owns time. It publishes ``/clock``, and each step waits
      for the command stamped with that step's time, so the same inputs and seed give the
      same run on a busy machine as on an idle one. Until a first command comes it re-sends
      step 0 (waiting for a controller); afterwards a command that does not come within
      ``command_timeout`` lets the step proceed with the last command, counted, so a dead
      controller never hangs it. ``real_time_factor`` > 0 keeps sim time from running ahead
      of that multiple of wall time.
    - ``realtime``: steps on the wall clock at ``rate_hz``, on absolute deadlines in a thread
      of its own (optionally pinned and SCHED_FIFO); from the first command on, a step not
      answered when the next one is due is counted late and the last command is kept. The
      step a command answers in time is computed when the command comes, and its
      measurements go out at the deadline (as a sensor samples at it), so the time the
      plant's step and the messages take is not on the loop's path; a second command before
      the deadline (a re-sent or an older one) is kept for the step after.

    Only joint_states and spring_torque close the loop; external_torque and the ground truth
    (and /clock) are monitoring and go every ``monitor_decimation`` steps (1: every step,
    what an experiment records).

    Joints: ``joints`` names them (default one, ``sea_joint``); each has its own plant,
    non-idealities and environment (``plant.k`` for one joint, ``knee.plant.k`` for several)
    and its own noise stream (:func:`~sea_core.actuator_bank.joint_seeds` of ``seed``).

    The amplifiers fail safe, as motor drives do, each joint on its own. A command is
    ``name[]``/``current[]`` (an empty ``name`` means the joints in order); a joint whose
    entry is not finite or beyond its ``nonideal.amplifier_current_limit``, that the command
    does not name, that it names more than once, or whose entry is missing (``current``
    shorter than the names) applies zero current: an amplifier fault, counted per joint and
    per kind, warned once per kind (an unknown name or a surplus entry is counted and warned
    too; it has no joint to zero). The other joints follow the command. A joint with no valid
    command for ``command_watchdog`` seconds of wall time (a dead controller) applies zero
    current until a valid one comes, in both modes. All of it is in ``/diagnostics``.
    """

    def __init__(self, **kwargs):
        super().__init__('sea_plant_sim_node', **kwargs)
        self._joints = tuple(declare_joints(self, NODE_TABLE[0]))
        specs = {name: spec for table, prefix in JOINT_TABLES
                 for name, spec in joint_table_specs(self._joints, table, prefix).items()}
        specs.update(table_specs(NODE_TABLE[1:]))
        self._params = ParameterBinding(self, specs, apply=self._apply_parameters)
        values = self._params.values()
        self._lockstep = values['time_mode'] == 'lockstep'
        self._period = 1.0 / values['rate_hz']
        self._steps_total = (round(values['duration'] / self._period)
                             if values['duration'] > 0.0 else None)
        self._command_timeout = values['command_timeout']
        self._command_watchdog = values['command_watchdog']
        self._wait_for_subscribers = values['wait_for_subscribers']
        self._start_retry = values['start_retry']
        self._real_time_factor = values['real_time_factor']
        self._monitor_decimation = values['monitor_decimation']
        self._thread_settings = (values['realtime_priority'], values['cpu_core'])
        self._actuator = _actuator_bank(self._joints, values, self._period, values['substeps'])
        n = len(self._joints)
        self._amplifier_limits = np.array([ni.amplifier_current_limit
                                           for ni in self._actuator.nonideals])
        self.finished = False
        self._current = np.zeros(n)
        self._commands = _CommandMap(self._joints)
        # One joint stepped as its SimulatedActuator: the usual command takes a lane of
        # floats (_command_value); None turns it off (the tests' way to the general path).
        self._one_joint = self._joints[0] if self._actuator.single is not None else None
        self._one_limit = float(self._amplifier_limits[0])
        self._awaiting = None          # stamp key of the published step awaiting its command
        self._answered = False         # a command came (realtime) or a step was answered
        self._deadline = None          # lockstep: steady time [s] the awaited step times out
        self._started = False          # realtime: step 0 published
        self._ahead = False            # realtime: the next step taken, its messages filled
        self._filled = None            # realtime: those messages
        self._late = 0
        # Steady time [s] of each joint's last valid command (nan: none yet).
        self._last_valid_command = np.full(n, np.nan)
        self._any_valid_command = False
        self._amplifier_faults = 0     # joint-commands zeroed by a fault, all joints
        self._joint_faults = np.zeros(n, dtype=np.int64)
        self._fault_kinds = dict.fromkeys(_FAULT_KINDS, 0)
        self._watchdog_trips = 0
        self._watchdog_tripped = np.zeros(n, dtype=bool)
        self._any_tripped = False
        self._overruns = 0             # realtime: deadlines skipped, the loop a step behind
        self._undecodable = 0          # commands the serializer refused (dropped)
        self._pace_origin = None       # lockstep, real_time_factor > 0: wall time of sim t = 0
        self._held = None              # lockstep: wall time [s] a held step may be taken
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
        if self._lockstep:
            self._clock_pub = self.create_publisher(ClockMsg, io.CLOCK, io.CLOCK_QOS)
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

    def _apply_parameters(self, values: dict) -> None:
        with self._lock:
            self._command_timeout = values['command_timeout']
            self._command_watchdog = values['command_watchdog']
            self._monitor_decimation = values['monitor_decimation']
            if values['real_time_factor'] != self._real_time_factor:
                self._real_time_factor = values['real_time_factor']
                self._pace_origin = None     # paced from the present step on, no catch-up
                if self._held is not None:
                    self._held = self._paced_time() or time.monotonic()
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
        self._actuator.step(self._current)   # finite and within the limit (_command_value)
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
        """The currents the amplifiers apply for a command's ``names`` and ``current`` [A]
        (``in_order``: known to name every joint in order), one per joint: the command, or
        zero for a joint whose entry is faulty (see the class notes), counted. One joint's
        usual command gives a float (the same value, without numpy: ~6 us a step)."""
        if self._one_joint is not None and not self._any_tripped:
            # The joint by name or unnamed, one current, within the limit (NaN is not):
            # valid as the general path would find it; anything else goes that way.
            if len(current) == 1 and (not names or (len(names) == 1
                                                    and names[0] == self._one_joint)):
                value = float(current[0])
                if abs(value) <= self._one_limit:
                    self._last_valid_command[0] = time.monotonic()
                    self._any_valid_command = True
                    return value
        # A message read in place names the joints in order (cdr.KnownLayouts).
        entry, faults = (None, None) if in_order else self._commands.plan(names, len(current))
        currents = np.array(current, dtype=float)
        if entry is None:
            values = currents               # every joint in order, one entry each
        else:
            values = np.where(entry >= 0, np.take(currents, entry, mode='clip')
                              if currents.size else np.nan, np.nan)
        # Not finite or beyond the limit: False (a NaN compares False).
        valid = np.abs(values) <= self._amplifier_limits
        now = time.monotonic()
        if faults is None and valid.all():
            self._last_valid_command[:] = now
            if self._any_tripped:
                self._untrip(valid)
            self._any_valid_command = True
            return values
        self._last_valid_command[valid] = now
        self._any_valid_command = self._any_valid_command or bool(valid.any())
        if self._any_tripped:
            self._untrip(valid)
        zeroed = ~valid
        self._joint_faults += zeroed
        self._amplifier_faults += int(zeroed.sum())
        kinds = dict(faults or {})
        value_faults = zeroed & (entry >= 0) if entry is not None else zeroed
        if value_faults.any():
            joint = int(np.flatnonzero(value_faults)[0])
            kinds['value'] = (int(value_faults.sum()), f'joint {self._joints[joint]!r}: current '
                              f'{values[joint]} A is not finite or beyond '
                              f'{self._joint_prefix(joint)}nonideal.amplifier_current_limit = '
                              f'{self._amplifier_limits[joint]:g} A')
        for kind, (count, detail) in kinds.items():
            if self._fault_kinds[kind] == 0:
                self.get_logger().warning(
                    f'amplifier fault ({_FAULT_KINDS[kind]}): {detail}: zero current for the '
                    'joint(s) concerned, the others follow (reported once per kind; counted '
                    'in /diagnostics)')
            self._fault_kinds[kind] += count
        return np.where(valid, values, 0.0)

    def _joint_prefix(self, joint: int) -> str:
        return joint_prefixes(self._joints)[joint]

    def _untrip(self, valid: np.ndarray) -> None:
        back = self._watchdog_tripped & valid
        if back.any():
            self._watchdog_tripped &= ~valid
            self._any_tripped = bool(self._watchdog_tripped.any())
            self.get_logger().info(f'valid commands again for {_joint_list(self._joints, back)}: '
                                   'the amplifier follows them')

    def _check_watchdog(self) -> None:
        """Zero current for each joint whose last valid command is ``command_watchdog``
        seconds old."""
        if self._command_watchdog <= 0.0 or not self._any_valid_command:
            return
        stale = time.monotonic() - self._last_valid_command > self._command_watchdog
        tripping = stale & ~self._watchdog_tripped    # (nan: never valid, never stale)
        if tripping.any():
            self._watchdog_tripped |= tripping
            self._any_tripped = True
            self._watchdog_trips += int(tripping.sum())
            self.get_logger().error(f'no valid command for {self._command_watchdog:g} s '
                                    f'(command_watchdog) for {_joint_list(self._joints, tripping)}'
                                    ': zero current')
        if self._any_tripped:
            self._current = np.where(self._watchdog_tripped, 0.0, self._current)

    # -- lockstep -----------------------------------------------------------------------------

    def _controller_present(self) -> bool:
        return (self._command_sub.get_publisher_count() > 0
                and self._joint_pub.get_subscription_count() >= self._wait_for_subscribers
                and self._torque_pub.get_subscription_count() > 0)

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
        self._answered = True
        due = self._paced_time()
        if due is not None and due > time.monotonic():
            # Ahead of real_time_factor x wall time: the loop takes the step when due.
            self._awaiting = None
            self._held = due
            return
        self._advance()
        self._deadline = time.monotonic() + self._command_timeout

    def _paced_time(self) -> float | None:
        """Monotonic time [s] the next lockstep step is due by ``real_time_factor`` (None: 0,
        as fast as it goes). Paced from the first step taken under the present factor."""
        if self._real_time_factor <= 0.0:
            return None
        step_time = self._period / self._real_time_factor
        if self._pace_origin is None:
            self._pace_origin = time.monotonic() - self._actuator.step_index * step_time
        return self._pace_origin + (self._actuator.step_index + 1) * step_time

    def _lockstep_due(self, now: float) -> float:
        """Take what is due at ``now`` (under the lock); return when to look again [s]."""
        if not self._answered:
            # Waiting for a controller: (re-)send step 0 once one is there.
            if now >= self._retry_at:
                self._retry_at = now + self._start_retry
                if self._controller_present():
                    self._publish_step()
            return self._retry_at
        if self._held is not None:
            if now < self._held:
                return self._held
            self._held = None
            self._advance()
            self._deadline = now + self._command_timeout
            return self._deadline
        if now < self._deadline:
            return self._deadline
        # No command within command_timeout: go on with the last one, counted. The next
        # deadline counts from this one, so with a dead controller the steps come at
        # 1/command_timeout on average; after a stall at most twice as fast.
        self._deadline = max(self._deadline + self._command_timeout,
                             now + 0.5 * self._command_timeout)
        self._late += 1
        self._check_watchdog()
        self._advance()
        return self._deadline

    def _run_lockstep(self) -> None:
        self._retry_at = 0.0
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
        if self._any_tripped:
            level = diagnostics.ERROR
            message = 'amplifier watchdog: no valid command, zero current'
        elif self._late or self._amplifier_faults:
            level, message = diagnostics.WARN, 'running; late or faulty commands counted'
        else:
            level, message = diagnostics.OK, 'running'
        if self._lockstep and not self._answered:
            message = 'waiting for a controller'
        joints = self._joints
        values = {'steps_per_second': f'{rate:.1f}', 'steps': self._steps,
                  'sim_time': f'{self._actuator.time:.4f}', 'late_commands': self._late,
                  'amplifier_faults': self._amplifier_faults,
                  'watchdog_trips': self._watchdog_trips,
                  'watchdog': 'tripped' if self._any_tripped else 'ok',
                  'overruns': self._overruns,
                  'undecodable_commands': self._undecodable,
                  'real_time_factor': f'{self._real_time_factor:g}',
                  'time_mode': 'lockstep' if self._lockstep else 'realtime',
                  'joints': len(joints)}
        values.update({f'amplifier_faults_{kind}': count
                       for kind, count in self._fault_kinds.items()})
        values['watchdog_tripped_joints'] = ','.join(
            joints[j] for j in np.flatnonzero(self._watchdog_tripped))
        # Per joint only where there is something to say: 100 joints stay one short status.
        values.update({f'{joints[j]}.amplifier_faults': int(self._joint_faults[j])
                       for j in np.flatnonzero(self._joint_faults)})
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
        """Step and late-command counters (for tests and the benchmark)."""
        return {'steps': self._steps, 'late_commands': self._late,
                'undecodable_commands': self._undecodable,
                'sim_time': self._actuator.time, 'amplifier_faults': self._amplifier_faults,
                'watchdog_trips': self._watchdog_trips,
                'joint_faults': dict(zip(self._joints, self._joint_faults.tolist())),
                **{f'faults_{kind}': count for kind, count in self._fault_kinds.items()}}


#: Kinds of amplifier faults (the keys of /diagnostics' amplifier_faults_<kind>), described.
_FAULT_KINDS = {'value': 'current not finite or beyond the limit',
                'missing': 'joint not in the command',
                'unknown': 'name not a joint of this simulator',
                'duplicate': 'joint named more than once',
                'length': 'name and current of different lengths'}
#: A group name in a message of sea_core (``plant.k``), to be given the joint's prefix.
_GROUP = re.compile(r'(?<![\w.])(?:plant|nonideal|environment)\.(?=\w)')


def _joint_list(joints, mask) -> str:
    chosen = [joints[j] for j in np.flatnonzero(mask)]
    text = ', '.join(repr(name) for name in chosen[:5])
    return ('joint ' if len(chosen) == 1 else 'joints ') + text + \
        (f' and {len(chosen) - 5} more' if len(chosen) > 5 else '')


def _for_joint(error: Exception, prefix: str) -> str:
    """``error``'s message with its parameters named as the joint's (``knee.plant.k``)."""
    text = str(error)
    if not prefix:
        return text
    named = _GROUP.sub(lambda match: prefix + match.group(0), text)
    return named if named != text else f'{prefix[:-1]}: {text}'


def _actuator_bank(joints, values: dict, period: float, substeps: int) -> ActuatorBank:
    """The joints' ActuatorBank from the node's parameters; a refusal names the joint's
    parameter (StartupParameterError)."""
    per_joint = [prefix + spec.name for table, prefix in JOINT_TABLES for spec in table]
    prefixes = joint_prefixes(joints)
    plants, nonideals, environments = [], [], []
    for prefix, mapping in zip(prefixes, joint_mappings(values, joints, per_joint)):
        try:
            plants.append(plant_from_mapping(mapping))
            nonideals.append(nonidealities_from_mapping(mapping))
            environments.append(environment_from_mapping(mapping))
        except SeaParameterError as error:
            raise StartupParameterError(_for_joint(error, prefix)) from None
    try:
        return ActuatorBank(plants, period, substeps, nonideals, environments,
                            joint_seeds(values['seed'], len(joints)))
    except SeaParameterError as error:
        # 'joint 2: nonideal.... ' from the bank: named by the joint's parameters instead.
        match = re.match(r'joint (\d+): ', str(error))
        if match is None:
            raise StartupParameterError(str(error)) from None
        rest = str(error)[match.end():]
        raise StartupParameterError(_for_joint(rest, prefixes[int(match.group(1))])) from None


class _CommandMap:
    """Where each joint's entry is in a command, cached per distinct (names, length).

    ``plan(names, length)`` returns ``(entry, faults)``: ``entry`` (N,) int, the index of
    each joint's current in the message or -1 (no valid entry), or None when the message is
    the joints in order, one entry each; ``faults`` None or ``{kind: (count, detail)}`` of
    the structural faults (missing, unknown, duplicate, length), as the class notes of
    SeaPlantSimNode say.
    """

    #: Distinct name tuples kept; past it the cache starts again (a fuzzer's random names).
    LIMIT = 256

    def __init__(self, joints):
        self._joints = tuple(joints)
        self._cache: dict = {}

    def plan(self, names, length: int):
        key = (tuple(names), length)
        plan = self._cache.get(key)
        if plan is None:
            if len(self._cache) >= self.LIMIT:
                self._cache.clear()
            plan = self._cache[key] = self._plan(*key)
        return plan

    def _plan(self, names: tuple, length: int):
        n = len(self._joints)
        faults = {}
        if not names:
            # The reference convention: the joints in order.
            if length != n:
                faults['length'] = (1, f'{length} currents for the {n} joints of an unnamed '
                                       'command')
        elif length != len(names):
            faults['length'] = (1, f'{len(names)} names and {length} currents')
        match = match_names(names, self._joints)
        # An entry past the currents is missing too (counted as a length fault).
        entry = np.array([i if i < length else -1 for i in match.entry])
        unknown, twice, missing = (list(listed[:5]) for listed in
                                   (match.unknown, match.twice, match.missing))
        if match.unknown:
            faults['unknown'] = (len(match.unknown), f'unknown joint(s) {unknown!r}')
        if match.twice:
            faults['duplicate'] = (len(match.twice), f'joint(s) {twice!r} named more than once')
        if match.missing:
            faults['missing'] = (len(match.missing), f'joint(s) {missing!r} not in the command')
        if not faults and match.in_order:
            return None, None
        return entry, faults or None


def main(args=None) -> int:
    """Entry point of ``ros2 run sea_plant_sim_node sea_plant_sim_node``."""
    return run_node(SeaPlantSimNode, 'sea_plant_sim_node', args)


if __name__ == '__main__':
    raise SystemExit(main())
