"""sea_control_node: the impedance controller cascaded with DOB torque control (Fig. 4).

A thin adapter around :class:`sea_core.controller.DobImpedanceController`: it pairs the joint
state and the spring torque of one sample by their stamp, runs one controller tick per pair,
and publishes the motor current command (stamped with the sample's stamp, which is what lets
the simulator's lockstep mode match command to step) and the per-tick controller state.
What it does with bad input and lost sensors: :class:`SeaControlNode`.
"""

from __future__ import annotations

import bisect
import math
import time
import warnings

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from sea_core.controller import DobImpedanceController
from sea_core.model import ClosedLoopModel, discrete_stability
from sea_core.params import (CONTROLLER_TABLE, PLANT_TABLE, ParameterSpec, SeaParameterError,
                             TextSpec, controller_from_mapping)
from sea_msgs.msg import ControllerState, ImpedanceReference, MotorCurrentCommand, SpringTorque
from sea_ros_common import diagnostics, interfaces as io
from sea_ros_common.hotpath import HotPath, HotPathOwner
from sea_ros_common.parameters import ParameterBinding, table_specs
from sea_ros_common.realtime import REALTIME_TABLE, configure_thread
from sea_ros_common.runner import run_node

__all__ = ['SeaControlNode', 'NODE_TABLE', 'main']

#: Parameters of the node's plumbing (the control law's are sea_core's CONTROLLER_TABLE).
NODE_TABLE = (
    TextSpec('joint_name', str, default='sea_joint', unit='-', read_only=True,
             description='name of the output joint in joint_states'),
    ParameterSpec('sensor_timeout', float, default=0.1, unit='s', low=1e-3, high=10.0,
                  description='no valid measurement for this long sends zero current'),
    ParameterSpec('pair_timeout', float, default=0.02, unit='s', low=1e-5, high=1.0,
                  description='wait for the second message of a sample (joint state or spring '
                  'torque) before ticking with the last valid value of the missing one; a newer '
                  'sample arriving first ends the wait at once'),
    ParameterSpec('diagnostics_period', float, default=1.0, unit='s', low=0.05, high=60.0,
                  read_only=True, description='period of the /diagnostics status'),
    ParameterSpec('state_decimation', int, default=1, unit='-', low=1, high=100000,
                  description='publish controller_state every this many ticks (1: every tick, '
                  'as experiments record); the command goes every tick'),
    *REALTIME_TABLE,
    # What the actuator can be: a finite measurement outside is a sensor fault, treated like
    # a NaN (counted, warned once, never used), and a reference outside is dropped.
    ParameterSpec('position_min', float, default=-math.pi, unit='rad', low=-1.0e4, high=1.0e4,
                  description='lower joint limit: a measured position or a reference below it '
                  'is not used'),
    ParameterSpec('position_max', float, default=math.pi, unit='rad', low=-1.0e4, high=1.0e4,
                  description='upper joint limit: a measured position or a reference above it '
                  'is not used; must be > position_min'),
    ParameterSpec('velocity_limit', float, default=100.0, unit='rad/s', low=1e-3, high=1.0e5,
                  description='largest plausible output velocity magnitude (measured or '
                  'referenced)'),
    ParameterSpec('torque_sensor_range', float, default=1000.0, unit='N*m', low=1e-3, high=1.0e6,
                  description='range of the spring torque sensor: a larger measured magnitude, '
                  'or a larger feed-forward torque, is not used'),
)

#: Reaction times kept per /diagnostics report (the newest, when more ticks come).
REACTION_WINDOW = 1 << 16

#: Pending (future-stamped) references kept at most; beyond it the one due last is dropped
#: and counted.
MAX_PENDING_REFERENCES = 1000


def _pair_check_period(pair_timeout: float) -> float:
    """Period [s] of the pair-timeout check: half the timeout, not below 1 ms (a Python
    timer cannot do better, and a faster one would only burn CPU)."""
    return max(pair_timeout / 2.0, 1e-3)


def _stamp_key(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def check_controller_values(values: dict) -> None:
    """Refuse a parameter set that is invalid or makes the closed loop unstable.

    Two checks, for the node's nominal plant and the DOB state of the set: the continuous
    closed loop of eqs. (14)-(15) with the derivative filters, and the loop as it runs, in
    discrete time at the control rate (sampling destabilises gains the continuous model
    accepts). Marginal stability (a free load, e.g. Kpi = Kdi = 0 for transparency) is
    accepted.

    A check that cannot reach a verdict (a numerical failure of any kind) refuses the set
    too: a parameter set never ends the node.

    Raises
    ------
    SeaParameterError
        With the gains and the offending pole in the message.
    """
    low, high = values.get('position_min', -math.pi), values.get('position_max', math.pi)
    if not low < high:
        raise SeaParameterError(f'position_min = {low:g} rad must be < position_max = '
                                f'{high:g} rad')
    config = controller_from_mapping(values, others='ignore')
    gains = (f'Kpi = {config.Kpi:g}, Kdi = {config.Kdi:g}, Kpt = {config.Kpt:g}, '
             f'Kdt = {config.Kdt:g}, wq = {config.wq:g} with dob_enabled = '
             f'{str(config.dob_enabled).lower()}')
    try:
        with warnings.catch_warnings(), np.errstate(over='raise', invalid='raise',
                                                    divide='raise'):
            # A warning (scipy's LinAlgWarning: an ill-conditioned matrix in the Tustin
            # discretization, e.g. Kdt = 1e-300) means the verdict cannot be trusted either.
            warnings.simplefilter('error')
            _check_stability(config, gains)
    except SeaParameterError:
        raise
    except Exception as error:      # noqa: BLE001 - any failure is a refusal, never a crash
        first = str(error).splitlines()[0] if str(error) else ''
        raise SeaParameterError(
            f'{gains}: the stability check failed numerically '
            f'({type(error).__name__}: {first}), so the set is refused') from None


def _check_stability(config, gains: str) -> None:
    # The controller this set builds, one tick from rest: its discrete filters must be
    # finite (Tustin of extreme but in-range values can overflow), or applying the set
    # after it was accepted would fail.
    probe = DobImpedanceController(config)
    probe.prime(0.0, 0.0)
    if not math.isfinite(probe.step(0.0, 1.0, 0.0).current):
        raise FloatingPointError('the discretized controller is not finite')
    verdict, pole = ClosedLoopModel(config.nominal, config, derivative_filters=True).stability()
    if verdict == 'unstable':
        raise SeaParameterError(
            f'{gains} make the closed loop of eqs. (14)-(15) unstable for the nominal plant: '
            f'pole at s = {pole.real:.4g}{pole.imag:+.4g}j rad/s')
    verdict, pole = discrete_stability(config.nominal, config)
    if verdict == 'unstable':
        raise SeaParameterError(
            f'{gains} make the closed loop (14)-(15) unstable at {config.control_rate_hz:g} Hz '
            f'for the nominal plant: discrete pole at z = {pole.real:.4g}{pole.imag:+.4g}j, '
            f'|z| = {abs(pole):.4g} > 1')




class SeaControlNode(HotPathOwner, Node):
    """The controller node: one controller tick per stamped measurement pair.

    Safety: a measurement that is not finite or not what the actuator can be (outside the
    joint limits, faster than ``velocity_limit``, beyond ``torque_sensor_range``) is never
    used (the tick holds the last valid value and counts it); such a reference is dropped. No
    valid measurement for longer than ``sensor_timeout`` sends zero current and reports it,
    and control resumes on its own, primed without a kick, when valid samples return. The
    current command is always finite and never exceeds ``current_limit``; a parameter set is
    refused, never a crash, when the stability check cannot reach a verdict.
    """

    def __init__(self, **kwargs):
        super().__init__('sea_control_node', **kwargs)
        specs = {**table_specs(CONTROLLER_TABLE), **table_specs(PLANT_TABLE, 'nominal.'),
                 **table_specs(NODE_TABLE)}
        # The nominal plant is a model the user may refine at runtime (system id).
        dynamic_nominal = {f'nominal.{spec.name}': False for spec in PLANT_TABLE}
        self._params = ParameterBinding(self, specs, check=check_controller_values,
                                        apply=self._apply_parameters, read_only=dynamic_nominal)
        values = self._params.values()
        self._config = controller_from_mapping(values, others='ignore')
        self._joint_name = values['joint_name']
        self._sensor_timeout = values['sensor_timeout']
        self._pair_timeout = values['pair_timeout']
        self._state_decimation = values['state_decimation']
        self._set_limits(values)
        self._controller = DobImpedanceController(self._config)
        self._needs_prime = True

        # Last valid measurements, pairing and references.
        self._joint = None          # (stamp key, stamp msg, position, velocity)
        self._torque = None         # (stamp key, stamp msg, torque)
        self._last_position = 0.0
        self._last_velocity = 0.0
        self._last_torque = 0.0
        self._last_valid_rx = None  # steady time [s] of the last valid sample
        self._last_tick_key = None
        self._last_valid_key = None   # stamp key of the last valid sample ticked
        self._last_command = None
        self._references: list[tuple[int, float, float, float]] = []   # sorted by stamp
        self._reference = (0.0, 0.0, 0.0)
        self._fault = 'waiting for measurements'

        # Counters for /diagnostics.
        self._ticks = 0
        self._ticks_at_report = 0
        self._report_time = time.monotonic()
        self._pair_misses = 0
        self._invalid_samples = 0
        self._saturated_ticks = 0
        self._timeouts = 0
        self._invalid_references = 0
        self._output_faults = 0
        self._received_ns = 0
        self._reaction_ns = np.zeros(REACTION_WINDOW, dtype=np.int64)
        self._reactions = 0             # since the last report

        self._command_pub = self.create_publisher(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND,
                                                  io.LOOP_QOS)
        self._state_pub = self.create_publisher(ControllerState, io.CONTROLLER_STATE,
                                                io.LOOP_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, io.DIAGNOSTICS, 10)
        # The two measurements are taken by the control thread (a HotPath), not the executor;
        # the executor's callbacks share the controller's state with it under this lock.
        self._hot = HotPath(self)
        self._lock = self._hot.lock
        self._joint_sub = self._hot.subscribe(JointState, io.JOINT_STATES,
                                              self._on_joint_state, io.LOOP_QOS)
        self._torque_sub = self._hot.subscribe(SpringTorque, io.SPRING_TORQUE,
                                               self._on_spring_torque, io.LOOP_QOS)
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
        self._pending_since = None  # steady time [s] a half sample has waited since
        self._pair_timer = self.create_timer(_pair_check_period(self._pair_timeout),
                                             self._hot.locked(self._on_pair_timeout), clock=steady)
        self._stale_seen = False
        self._watchdog = self.create_timer(self._sensor_timeout / 5.0,
                                           self._hot.locked(self._on_watchdog), clock=steady)
        self._diagnostics_timer = self.create_timer(
            values['diagnostics_period'], self._publish_diagnostics, clock=steady)
        self._warned = set()
        settings = (values['realtime_priority'], values['cpu_core'])
        self._hot.start(lambda: self._run_thread(settings), 'sea_control_loop')
        self.get_logger().info(
            f'controlling joint {self._joint_name!r} at {self._config.control_rate_hz:g} Hz, '
            f'Kpi = {self._config.Kpi:g} N*m/rad, Kdi = {self._config.Kdi:g} N*m*s/rad, '
            f'DOB {"on" if self._config.dob_enabled else "off"}')

    def _run_thread(self, settings: tuple[int, int]) -> None:
        for warning in configure_thread(*settings):
            self.get_logger().warning(warning)
        while not self._hot.stopping:
            self._hot.spin_once(100_000_000)    # handlers run under the lock

    # -- parameters ---------------------------------------------------------------------------

    def _apply_parameters(self, values: dict) -> None:
        with self._lock:
            self._apply_locked(values)

    def _apply_locked(self, values: dict) -> None:
        config = controller_from_mapping(values, others='ignore')
        if config != self._config:
            # Between ticks (single-threaded executor): takes effect at the next tick.
            self._controller.reconfigure(config)
            self._controller.set_dob_enabled(config.dob_enabled)
            self._config = config
        if values['sensor_timeout'] != self._sensor_timeout:
            self._sensor_timeout = values['sensor_timeout']
            self._watchdog.timer_period_ns = int(self._sensor_timeout / 5.0 * 1e9)
            self._watchdog.reset()
        self._set_limits(values)
        self._state_decimation = values['state_decimation']
        if values['pair_timeout'] != self._pair_timeout:
            self._pair_timeout = values['pair_timeout']
            self._pair_timer.timer_period_ns = int(_pair_check_period(self._pair_timeout) * 1e9)

    def _set_limits(self, values: dict) -> None:
        self._position_min = values['position_min']
        self._position_max = values['position_max']
        self._velocity_limit = values['velocity_limit']
        self._torque_range = values['torque_sensor_range']

    # -- measurements -------------------------------------------------------------------------

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text + ' (reported once; counted in /diagnostics)')

    def _on_joint_state(self, msg: JointState) -> None:
        self._received_ns = time.perf_counter_ns()
        try:
            index = msg.name.index(self._joint_name) if msg.name else 0
            position = msg.position[index]
            velocity = msg.velocity[index] if len(msg.velocity) > index else 0.0
        except (ValueError, IndexError):
            self._invalid_samples += 1
            self._warn_once('joint', f'joint_states without joint {self._joint_name!r} '
                                     f'(names: {list(msg.name)})')
            return
        key = _stamp_key(msg.header.stamp)
        valid = False
        if not _finite(position, velocity):
            self._warn_once('nan_joint', f'non-finite joint state (position = {position}, '
                                         f'velocity = {velocity}): holding the last valid one')
        elif not self._position_min <= position <= self._position_max:
            self._warn_once('range_position', f'joint position {position:g} rad outside the '
                            f'joint limits [{self._position_min:g}, {self._position_max:g}] '
                            'rad: holding the last valid one')
        elif abs(velocity) > self._velocity_limit:
            self._warn_once('range_velocity', f'joint velocity {velocity:g} rad/s beyond '
                            f'velocity_limit = {self._velocity_limit:g} rad/s: holding the last '
                            'valid one')
        else:
            valid = True
        if not valid:
            self._invalid_samples += 1
            position, velocity = self._last_position, self._last_velocity
        if self._joint is not None:
            self._flush_older()     # its spring torque never came
        self._joint = (key, msg.header.stamp, position, velocity, valid)
        self._try_tick()

    def _on_spring_torque(self, msg: SpringTorque) -> None:
        self._received_ns = time.perf_counter_ns()
        key = _stamp_key(msg.header.stamp)
        torque = msg.torque
        valid = _finite(torque) and abs(torque) <= self._torque_range
        if not valid:
            self._invalid_samples += 1
            if _finite(torque):
                self._warn_once('range_torque', f'spring torque {torque:g} N*m beyond '
                                f'torque_sensor_range = {self._torque_range:g} N*m: holding '
                                'the last valid one')
            else:
                self._warn_once('nan_torque', f'non-finite spring torque ({torque}): holding '
                                'the last valid one')
            torque = self._last_torque
        if self._torque is not None:
            self._flush_older()     # its joint state never came
        self._torque = (key, msg.header.stamp, torque, valid)
        self._try_tick()

    def _on_reference(self, msg: ImpedanceReference) -> None:
        values = (msg.position, msg.velocity, msg.feedforward_torque)
        if not _finite(*values):
            kind, problem = 'nan', 'is not finite'
        elif not self._position_min <= values[0] <= self._position_max:
            kind, problem = 'position', (f'has a position outside the joint limits '
                                         f'[{self._position_min:g}, {self._position_max:g}] rad')
        elif abs(values[1]) > self._velocity_limit:
            kind, problem = 'velocity', (f'has a velocity beyond velocity_limit = '
                                         f'{self._velocity_limit:g} rad/s')
        elif abs(values[2]) > self._torque_range:
            kind, problem = 'torque', (f'has a feed-forward torque beyond torque_sensor_range '
                                       f'= {self._torque_range:g} N*m')
        else:
            kind = ''
        if kind:
            self._invalid_references += 1
            self._warn_once('reference_' + kind, f'impedance reference {values} {problem}: '
                            'dropped')
            return
        # A reference applies from its stamp on (zero stamp: at once), so a run can be
        # scripted ahead of sim time and still be repeatable.
        bisect.insort(self._references, (_stamp_key(msg.header.stamp),) + values)
        if len(self._references) > MAX_PENDING_REFERENCES:
            # The one due last goes: a flood stamped far ahead never keeps out one due now.
            dropped = self._references.pop()
            self._invalid_references += 1
            self._warn_once('reference_full', f'more than {MAX_PENDING_REFERENCES} impedance '
                            f'references pending: dropped the one due last {dropped[1:]}')

    def _try_tick(self) -> None:
        joint, torque = self._joint, self._torque
        if joint is not None and torque is not None:
            if joint[0] == torque[0]:
                self._pending_since = None
                self._tick(joint[0], joint[1], joint[2], joint[3], torque[2],
                           joint[4] and torque[3])
                # Reaction time: the sample's second half taken from DDS -> its command
                # published (the executor's delivery before the callback is not in it).
                self._reaction_ns[self._reactions % REACTION_WINDOW] = \
                    time.perf_counter_ns() - self._received_ns
                self._reactions += 1
                return
            # Two different samples: the older one's partner will not come.
            self._flush_older()
            return self._try_tick()
        # One half pending (a new one: the previous half paired or was flushed first).
        self._pending_since = time.monotonic()

    def _flush_older(self) -> None:
        """Tick the older pending message with the last valid value of its missing partner
        (a counted miss); a newer message stays pending."""
        joint, torque = self._joint, self._torque
        self._pair_misses += 1
        if torque is None or (joint is not None and joint[0] < torque[0]):
            self._tick(joint[0], joint[1], joint[2], joint[3], self._last_torque, joint[4])
            self._torque = torque
        else:
            self._tick(torque[0], torque[1], self._last_position, self._last_velocity,
                       torque[2], torque[3])
            self._joint = joint

    def _on_pair_timeout(self) -> None:
        if self._joint is None and self._torque is None:
            self._pending_since = None
            return
        if (self._pending_since is not None
                and time.monotonic() - self._pending_since < self._pair_timeout):
            return
        self._flush_older()
        # A newer half left pending by the flush waits a full pair_timeout of its own.
        self._pending_since = (time.monotonic() if self._joint is not None
                               or self._torque is not None else None)

    # -- the tick -----------------------------------------------------------------------------

    def _tick(self, key: int, stamp, position: float, velocity: float, torque: float,
              valid: bool) -> None:
        self._joint = self._torque = None
        self._stale_seen = False
        if key == self._last_tick_key:
            # The same sample again: a simulator that did not get our answer re-sends it.
            # Once the watchdog has zeroed the output, a re-sent old sample never brings the
            # old command back (it used to: a nonzero current while reporting the fault).
            if self._fault:
                self._publish_current(0.0, stamp)
            elif self._last_command is not None:
                self._publish_current(self._last_command, stamp)
            return
        if (not self._fault and self._last_tick_key is not None and key < self._last_tick_key
                and self._last_tick_key - key < self._sensor_timeout * 1e9):
            # Older than a sample already ticked: the late half of a pair whose newer sample
            # came first (counted as a miss when it was flushed). Stepping the controller with
            # it would run its filters backwards in time, so it is dropped. (Reordering across
            # the two topics happens when the EventsExecutor catches up on a backlog: it takes
            # several messages of one subscription in a row.) A jump back by more than
            # sensor_timeout, or any sample after a fault, is a sensor clock that restarted (a
            # new simulator run): new samples.
            return
        self._last_tick_key = key
        now = time.monotonic()
        if valid:
            self._last_valid_rx = now
            self._last_position, self._last_velocity, self._last_torque = \
                position, velocity, torque
            valid_key, self._last_valid_key = self._last_valid_key, key
        elif (self._fault or self._last_valid_rx is None
              or now - self._last_valid_rx > self._sensor_timeout):
            # Zero current, also when the watchdog has tripped already: only a valid sample
            # resumes control (an invalid one used to clear the fault and re-prime).
            self._enter_fault('invalid measurements for longer than sensor_timeout')
            self._publish_current(0.0, stamp)
            self._last_command = 0.0
            return
        if self._fault:
            # The sample right after the last one ticked: the sensor stalled (a lockstep
            # simulator held its state, ignoring the zero commands, which matched no step), so
            # the run goes on where it was. Anything else is a new start: primed, no kick.
            stalled = (valid_key is not None and abs(
                key - valid_key - self._config.period * 1e9) < 1e3)
            self.get_logger().info(f'valid measurements again after: {self._fault}; '
                                   'control ' + ('continues' if stalled else 'resumes'))
            self._fault = ''
            self._needs_prime = not stalled
        while self._references and self._references[0][0] <= key:
            self._reference = self._references.pop(0)[1:]
        theta_ref, omega_ref, tau_ff = self._reference
        if self._needs_prime:
            self._controller = DobImpedanceController(self._config)
            self._controller.prime(position, torque, theta_ref, tau_ff)
            self._needs_prime = False
        out = self._controller.step(position, torque, theta_ref, omega_ref, tau_ff)
        if not math.isfinite(out.current):
            # Cannot come from the checked inputs and gains; if it ever does, the filters'
            # state is what broke: zero current, and a fresh, primed controller next tick.
            self._output_faults += 1
            self._enter_fault(f'the control law gave a non-finite current '
                              f'({out.current}) for position {position:g} rad, spring torque '
                              f'{torque:g} N*m')
            self._publish_current(0.0, stamp)
            self._last_command = 0.0
            return
        self._ticks += 1
        self._saturated_ticks += out.saturated
        self._publish_current(out.current, stamp)
        self._last_command = out.current
        if self._ticks % self._state_decimation:
            return
        cfg = self._config
        self._state_pub.publish(ControllerState(
            header=_header(stamp, self._joint_name), time_step=cfg.period,
            reference_position=theta_ref, reference_velocity=omega_ref, position=position,
            velocity=velocity, spring_torque=torque, position_error=out.position_error,
            impedance_torque=out.impedance_torque,
            disturbance_estimate=out.disturbance_estimate, torque_command=out.torque_command,
            current_command=out.current, current_unlimited=out.current_unlimited,
            saturated=out.saturated, dob_enabled=out.dob_enabled, kpi=cfg.Kpi, kdi=cfg.Kdi))

    def _publish_current(self, current: float, stamp=None) -> None:
        if stamp is None:
            stamp = self.get_clock().now().to_msg()
        self._command_pub.publish(MotorCurrentCommand(header=_header(stamp, self._joint_name),
                                                      current=float(current)))

    def _enter_fault(self, reason: str) -> None:
        if not self._fault:
            self._timeouts += 1
            self.get_logger().error(f'{reason}: sending zero current')
        self._fault = reason
        self._needs_prime = True

    def _on_watchdog(self) -> None:
        if self._last_valid_rx is None:
            return          # nothing heard yet: nothing commanded yet either
        # Stale at two runs in a row, with the executor free to deliver samples in between:
        # a long callback of this node (a parameter change) is not a dead sensor. Period
        # timeout/5 and threshold 0.6 timeout keep the detection within the timeout.
        stale = time.monotonic() - self._last_valid_rx > 0.6 * self._sensor_timeout
        if stale and self._stale_seen:
            self._enter_fault(f'no valid measurement for {self._sensor_timeout:g} s '
                              '(sensor_timeout)')
            self._publish_current(0.0)
        self._stale_seen = stale

    # -- diagnostics and stop -----------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        # The snapshot under the lock; the percentiles and the message outside it, so the
        # report never holds up a tick.
        with self._lock:
            values, level, message, window = self._diagnostics_snapshot()
        values.update(_reaction_report(window))
        self._diagnostics_pub.publish(diagnostics.status_array(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: '
            f'{self._joint_name}', self._joint_name, level, message, values))

    def _diagnostics_snapshot(self) -> tuple:
        now = time.monotonic()
        rate = (self._ticks - self._ticks_at_report) / max(now - self._report_time, 1e-9)
        self._ticks_at_report, self._report_time = self._ticks, now
        if self._fault:
            level, message = diagnostics.ERROR, self._fault
        elif self._pair_misses or self._invalid_samples or self._invalid_references:
            level, message = diagnostics.WARN, 'running; late or invalid samples counted'
        else:
            level, message = diagnostics.OK, 'running'
        values = {
            'loop_rate_hz': f'{rate:.1f}', 'ticks': self._ticks,
            'late_samples': self._pair_misses, 'invalid_samples': self._invalid_samples,
            'saturated_ticks': self._saturated_ticks, 'sensor_timeouts': self._timeouts,
            'invalid_references': self._invalid_references,
            'output_faults': self._output_faults,
            'watchdog': 'tripped' if self._fault else 'ok',
            'dob_enabled': str(self._config.dob_enabled).lower(),
            'Kpi': f'{self._config.Kpi:g}', 'Kdi': f'{self._config.Kdi:g}',
        }
        # The reaction times since the last report [us], then a new window.
        window = self._reaction_ns[:min(self._reactions, REACTION_WINDOW)] / 1000.0
        self._reactions = 0
        return values, level, message, window

    def stop(self) -> None:
        """Last words: the control thread ends, zero current, and wait (briefly) until the
        subscribers have it."""
        self._hot.stop()
        self._publish_current(0.0)
        self._command_pub.wait_for_all_acked(Duration(seconds=0.5))

    def destroy_node(self):
        self._hot.stop()
        self._hot.destroy()
        return super().destroy_node()

    @property
    def counters(self) -> dict:
        """Tick, miss and fault counters (for tests and the benchmark)."""
        return {'ticks': self._ticks, 'late_samples': self._pair_misses,
                'invalid_samples': self._invalid_samples, 'sensor_timeouts': self._timeouts,
                'invalid_references': self._invalid_references,
                'output_faults': self._output_faults}


def _reaction_report(window) -> dict:
    """Percentiles [us] of a window of reaction times [us] ('-' for an empty one)."""
    if len(window) == 0:
        return {f'reaction_time_{name}_us': '-' for name in ('p50', 'p99', 'p999', 'max')}
    p50, p99, p999 = np.percentile(window, (50.0, 99.0, 99.9))
    return {'reaction_time_p50_us': f'{p50:.1f}', 'reaction_time_p99_us': f'{p99:.1f}',
            'reaction_time_p999_us': f'{p999:.1f}', 'reaction_time_max_us': f'{window.max():.1f}'}


def _header(stamp, frame_id: str) -> Header:
    return Header(stamp=stamp, frame_id=frame_id)


def main(args=None) -> int:
    """Entry point of ``ros2 run sea_control_node sea_control_node``."""
    return run_node(SeaControlNode, 'sea_control_node', args)


if __name__ == '__main__':
    raise SystemExit(main())
