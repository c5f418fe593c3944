"""sea_control_node: the impedance controller cascaded with DOB torque control (Fig. 4), N joints.

A thin adapter around :class:`sea_core.controller_bank.ControllerBank`: it pairs the joint
states and the spring torques of one sample by their stamp, runs one tick of all the joints
of its ``joints`` parameter per pair, and publishes their motor current commands in one
message (stamped with the sample's stamp, which is what lets the simulator's lockstep mode
match command to step) and the controller state. Per-joint parameters, and what it does with
bad input and lost sensors, joint by joint: :class:`SeaControlNode`.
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

from sea_core.controller import DobImpedanceController
from sea_core.controller_bank import ControllerBank
from sea_core.model import ClosedLoopModel, discrete_stability
from sea_core.params import (CONTROLLER_TABLE, PLANT_TABLE, JointNamesSpec, ParameterSpec,
                             SeaParameterError, controller_from_mapping, joint_mappings,
                             joint_prefixes, match_names)
from sea_msgs.msg import ControllerState, ImpedanceReference, JointTorque, MotorCurrentCommand
from sea_ros_common import diagnostics, interfaces as io
from sea_ros_common.cdr import FixedLayout, KnownLayouts
from sea_ros_common.hotpath import HotPath, HotPathOwner
from sea_ros_common.parameters import (ParameterBinding, declare_joints, joint_table_specs,
                                       table_specs)
from sea_ros_common.realtime import REALTIME_TABLE, configure_thread
from sea_ros_common.runner import run_node

__all__ = ['SeaControlNode', 'NODE_TABLE', 'LIMITS_TABLE', 'PER_JOINT_NAMES', 'main',
           'check_controller_values']

#: The joints the node controls: read first, it names every per-joint parameter.
JOINTS = JointNamesSpec('joints', list, default=['sea_joint'], unit='-', read_only=True,
                        description='the joints controlled, in the order of the command and '
                        "state arrays; with several, each joint's parameters are "
                        '<joint>.<name> (knee.Kpi), with one the plain names (Kpi)')

#: What each actuator can be: a finite measurement outside is a sensor fault, treated like a
#: NaN (counted, warned once, never used), and a reference outside is dropped. Per joint.
LIMITS_TABLE = (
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

#: Parameters of the node's plumbing (the control law's are sea_core's CONTROLLER_TABLE):
#: node-wide, but for the per-joint limits (LIMITS_TABLE, its last rows).
NODE_TABLE = (
    JOINTS,
    ParameterSpec('sensor_timeout', float, default=0.1, unit='s', low=1e-3, high=10.0,
                  description='no valid measurement of a joint for this long sends it zero '
                  'current'),
    ParameterSpec('pair_timeout', float, default=0.02, unit='s', low=1e-5, high=1.0,
                  description='wait for the second message of a sample (joint state or spring '
                  'torque) before ticking with the last valid value of the missing one; a newer '
                  'sample on the other topic ends the wait at once, as does a third on its own '
                  '(two of one topic wait: in a backlog the next joint state may come first)'),
    ParameterSpec('diagnostics_period', float, default=1.0, unit='s', low=0.05, high=60.0,
                  read_only=True, description='period of the /diagnostics status'),
    ParameterSpec('state_decimation', int, default=1, unit='-', low=1, high=100000,
                  description='publish controller_state every this many ticks (1: every tick, '
                  'as experiments record); the command goes every tick'),
    *REALTIME_TABLE,
    *LIMITS_TABLE,
)

#: The rows of the control law that are common to all joints (the bank ticks at one rate).
_COMMON_CONTROLLER = ('control_rate_hz',)
_JOINT_CONTROLLER = tuple(spec for spec in CONTROLLER_TABLE
                          if spec.name not in _COMMON_CONTROLLER)
#: The plain names that exist once per joint: ``<joint>.<name>`` with several joints.
PER_JOINT_NAMES = (tuple(spec.name for spec in _JOINT_CONTROLLER)
                   + tuple(f'nominal.{spec.name}' for spec in PLANT_TABLE)
                   + tuple(spec.name for spec in LIMITS_TABLE))
#: What the stability check of one joint reads.
_CHECKED_NAMES = PER_JOINT_NAMES + _COMMON_CONTROLLER

#: Reaction times kept per /diagnostics report (the newest, when more ticks come).
REACTION_WINDOW = 1 << 16
#: Halves of one topic that wait for their partners at most (see SeaControlNode._arrive).
PAIR_DEPTH = 2

#: Pending (future-stamped) reference messages kept at most; beyond it the one due last is
#: dropped and counted.
MAX_PENDING_REFERENCES = 1000

#: Distinct name lists of incoming messages whose mapping to the joints is kept.
_MAPPINGS_KEPT = 256
#: Stamp key of a joint never measured validly.
_NO_KEY = np.iinfo(np.int64).min
#: ControllerState's float64[] fields of the tick's inputs, in the order _publish_state takes
#: them, and those named as the tick's output fields (ControllerOutput, BankOutput).
_STATE_INPUTS = ('reference_position', 'reference_velocity', 'position', 'velocity',
                 'spring_torque')
_STATE_OUTPUTS = ('position_error', 'impedance_torque', 'disturbance_estimate',
                  'torque_command', 'current_unlimited')
#: JointState's float64[] fields, in the order of a FixedLayout's views.
_JOINT_FIELDS = ('position', 'velocity', 'effort')
#: All ControllerState's float64[] fields, in the order of its FixedLayout's views.
_STATE_DOUBLES = _STATE_INPUTS + _STATE_OUTPUTS + ('current_command', 'kpi', 'kdi')


def _pair_check_period(pair_timeout: float) -> float:
    """Period [s] of the pair-timeout check: half the timeout, not below 1 ms (a Python
    timer cannot do better, and a faster one would only burn CPU)."""
    return max(pair_timeout / 2.0, 1e-3)


def _stamp_key(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _arrays(*values) -> tuple:
    """One joint's floats (and valid flag) of the float lane as the general path's arrays."""
    return tuple(np.array((v,)) if type(v) in (float, bool) else v for v in values)


def _floats(field) -> np.ndarray:
    """A message's float64[] field (array.array, or a list when built in-process) as an
    ndarray, without a copy when it can."""
    return np.asarray(field, dtype=np.float64)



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




class _Mapping:
    """Where a message's entries go, for one tuple of names (built once, then cached).

    ``size``: entries the message must have per array (its names; the node's joints for an
    empty name list). ``index`` (None: the joints in order): entry of each joint;
    ``present`` (None: all): joints found once in the names; ``targets``: the joint of each
    entry (-1: not one of the node's, or named twice); ``unknown``: names of no joint;
    ``twice``: joints named more than once (sea_core.params.match_names).
    """

    __slots__ = ('size', 'index', 'present', 'targets', 'unknown', 'twice')

    def __init__(self, names: tuple, joints: list[str]):
        match = match_names(names, joints)
        self.size = len(names) or len(joints)
        self.targets = np.array(match.targets, dtype=np.intp)
        self.unknown, self.twice = match.unknown, match.twice
        if match.in_order:
            self.index = self.present = None
            return
        entry = np.array(match.entry, dtype=np.intp)
        self.present = entry >= 0
        # A joint without an entry reads entry 0 (there is one), never used: not present.
        self.index = np.maximum(entry, 0)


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

    Safety, per joint: a measurement that is missing, not finite or not what the actuator
    can be (outside the joint limits, faster than ``velocity_limit``, beyond
    ``torque_sensor_range``), or all of a message whose arrays do not match its names, is
    never used (the tick holds the joint's last valid value and counts it, warned once per
    kind and joint); such a reference entry is dropped. No valid measurement of a joint for
    longer than ``sensor_timeout`` sends that joint zero current (the others go on) and
    reports it; its control resumes on its own, primed without a kick, when valid samples
    return. The current commands are always finite and never exceed ``current_limit``; a
    parameter set is refused, never a crash, when the stability check cannot reach a verdict.
    """

    def __init__(self, **kwargs):
        super().__init__('sea_control_node', **kwargs)
        joints = self._joints = declare_joints(self, JOINTS)
        n = len(joints)
        plain = [spec for spec in NODE_TABLE if spec is not JOINTS and spec not in LIMITS_TABLE]
        specs = {**joint_table_specs(joints, _JOINT_CONTROLLER),
                 **joint_table_specs(joints, PLANT_TABLE, 'nominal.'),
                 **joint_table_specs(joints, LIMITS_TABLE),
                 **table_specs(spec for spec in CONTROLLER_TABLE
                               if spec.name in _COMMON_CONTROLLER),
                 **table_specs(plain)}
        # The nominal plant is a model the user may refine at runtime (system id).
        dynamic_nominal = {f'{prefix}nominal.{spec.name}': False
                           for prefix in joint_prefixes(joints) for spec in PLANT_TABLE}
        if n > 1:
            # A one-joint file given to several joints: its plain names declare nothing
            # (ROS ignores an override nothing declares), so say so rather than run defaults.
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
        self._accepted = [_checked(mapping) for mapping in mappings]
        configs = [controller_from_mapping(mapping, others='ignore') for mapping in mappings]
        self._bank = ControllerBank(configs)
        self._period_ns = configs[0].period * 1e9
        self._sensor_timeout = values['sensor_timeout']
        self._pair_timeout = values['pair_timeout']
        self._state_decimation = values['state_decimation']
        # One joint: the usual sample (valid, its name or none, no fault) runs on floats,
        # without numpy (arrays of one cost more than the arithmetic); the rest, and any
        # number of joints, on the general path of arrays, which gives the same numbers.
        self._one = n == 1
        self._set_limits(mappings)
        self._mappings: dict[tuple, _Mapping] = {}
        self._undecodable_messages = 0

        # Last valid measurements, pairing and references; one entry per joint.
        # Halves waiting for their partner, oldest first, at most PAIR_DEPTH a topic:
        # joint states (stamp key [ns], position, velocity, valid), spring torques (stamp
        # key, torque, valid).
        self._joints_waiting: list[tuple] = []
        self._torques_waiting: list[tuple] = []
        self._zeros = np.zeros(n)
        self._zeros.flags.writeable = False
        self._last_position = np.zeros(n)
        self._last_velocity = np.zeros(n)
        self._last_torque = np.zeros(n)
        self._last_valid_rx = np.full(n, -math.inf)   # steady time [s] of the last valid sample
        self._last_valid_key = np.full(n, _NO_KEY, dtype=np.int64)   # its stamp key
        self._last_tick_key = None
        self._last_command = None
        # Pending references, sorted by (stamp key, arrival): (key, n, joints, position,
        # velocity, feed-forward), the joints an index array or slice, the rest arrays.
        self._references: list[tuple] = []
        self._reference_count = 0
        self._reference = (np.zeros(n), np.zeros(n), np.zeros(n))
        self._reference_one = (0.0, 0.0, 0.0)   # one joint: the same as floats
        self._faulted = np.ones(n, dtype=bool)
        self._any_fault = True
        self._faults = ['waiting for measurements'] * n
        self._needs_prime = np.ones(n, dtype=bool)
        self._any_prime = True
        self._broken = np.zeros(n, dtype=bool)   # non-finite output: a fresh start, always

        # Counters for /diagnostics: node-wide, and per joint.
        self._ticks = 0
        self._ticks_at_report = 0
        self._report_time = time.monotonic()
        self._pair_misses = 0
        self._invalid_samples = np.zeros(n, dtype=np.int64)
        self._saturated_ticks = np.zeros(n, dtype=np.int64)
        self._timeouts = np.zeros(n, dtype=np.int64)
        self._invalid_references = 0
        self._joint_invalid_references = np.zeros(n, dtype=np.int64)
        self._output_faults = np.zeros(n, dtype=np.int64)
        self._unknown_names = 0          # messages that named a joint not controlled here
        self._received_ns = 0
        self._reaction_ns = np.zeros(REACTION_WINDOW, dtype=np.int64)
        self._reactions = 0             # since the last report

        self._command_pub = self.create_publisher(MotorCurrentCommand, io.MOTOR_CURRENT_COMMAND,
                                                  io.LOOP_QOS)
        self._state_pub = self.create_publisher(ControllerState, io.CONTROLLER_STATE,
                                                io.LOOP_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, io.DIAGNOSTICS, 10)
        # Each message kept serialized with its names (FixedLayout): a tick writes the stamp
        # and the numbers into its bytes and publishes them.
        self._command_layout = FixedLayout(
            MotorCurrentCommand(name=list(joints), current=[0.0] * n), ('current',))
        self._command_current, = self._command_layout.views
        self._state_layout = FixedLayout(
            ControllerState(name=list(joints), time_step=configs[0].period,
                            **{field: [0.0] * n for field in _STATE_DOUBLES},
                            saturated=[False] * n, dob_enabled=[False] * n),
            _STATE_DOUBLES, bools=('saturated', 'dob_enabled'))
        views = self._state_layout.views
        self._state_inputs, self._state_outputs = views[:5], views[5:10]
        self._state_current, self._state_kpi, self._state_kdi = views[10:]
        self._state_saturated, self._state_dob = self._state_layout.bool_views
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
        self._in_order = self._mapping(joints)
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
        self._pending_since = None  # steady time [s] a half sample has waited since
        self._pair_timer = self.create_timer(_pair_check_period(self._pair_timeout),
                                             self._hot.locked(self._on_pair_timeout), clock=steady)
        self._ticked = False        # a sample came since the watchdog's last run
        self._stale_seen = np.zeros(n, dtype=bool)
        self._watchdog_ran = -math.inf   # steady time [s] of the watchdog's last run
        self._watchdog = self.create_timer(self._sensor_timeout / 5.0,
                                           self._hot.locked(self._on_watchdog), clock=steady)
        self._diagnostics_timer = self.create_timer(
            values['diagnostics_period'], self._publish_diagnostics, clock=steady)
        self._warned = set()
        settings = (values['realtime_priority'], values['cpu_core'])
        self._hot.start(lambda: self._run_thread(settings), 'sea_control_loop')
        rate = self._bank.control_rate_hz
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

    def _who(self, j: int) -> str:
        """What a log line about joint ``j`` starts with ('' with one joint, as always)."""
        return '' if len(self._joints) == 1 else f'joint {self._joints[j]!r}: '

    # -- parameters ---------------------------------------------------------------------------

    def _check_values(self, values: dict) -> None:
        """check_controller_values for each joint whose set changes (every joint at startup);
        the first refusal refuses the whole set, naming the joint when there are several."""
        mappings = joint_mappings(values, self._joints, PER_JOINT_NAMES)
        for j, mapping in enumerate(mappings):
            if self._accepted is not None and _checked(mapping) == self._accepted[j]:
                continue
            try:
                check_controller_values(mapping)
            except SeaParameterError as error:
                if len(self._joints) == 1:
                    raise
                raise SeaParameterError(f'{self._joints[j]}: {error}') from None

    def _apply_parameters(self, values: dict) -> None:
        with self._lock:
            self._apply_locked(values)

    def _apply_locked(self, values: dict) -> None:
        mappings = joint_mappings(values, self._joints, PER_JOINT_NAMES)
        self._accepted = [_checked(mapping) for mapping in mappings]
        configs = [controller_from_mapping(mapping, others='ignore') for mapping in mappings]
        changes = {j: config for j, config in enumerate(configs)
                   if config != self._bank.configs[j]}
        if changes:
            # Between ticks (under the lock): takes effect at the next tick, bumplessly.
            self._bank.reconfigure_joints(changes)
            self._set_gain_fields()
        if values['sensor_timeout'] != self._sensor_timeout:
            self._sensor_timeout = values['sensor_timeout']
            self._watchdog.timer_period_ns = int(self._sensor_timeout / 5.0 * 1e9)
            self._watchdog.reset()
        self._set_limits(mappings)
        self._state_decimation = values['state_decimation']
        if values['pair_timeout'] != self._pair_timeout:
            self._pair_timeout = values['pair_timeout']
            self._pair_timer.timer_period_ns = int(_pair_check_period(self._pair_timeout) * 1e9)

    def _set_limits(self, mappings: list[dict]) -> None:
        def limits(name):
            return np.array([mapping[name] for mapping in mappings])
        self._position_min = limits('position_min')
        self._position_max = limits('position_max')
        self._velocity_limit = limits('velocity_limit')
        self._torque_range = limits('torque_sensor_range')
        self._limits_one = (float(self._position_min[0]), float(self._position_max[0]),
                            float(self._velocity_limit[0]), float(self._torque_range[0]))

    def _set_gain_fields(self) -> None:
        configs = self._bank.configs
        self._kpi = np.array([config.Kpi for config in configs])
        self._kdi = np.array([config.Kdi for config in configs])
        self._state_kpi[...] = self._kpi
        self._state_kdi[...] = self._kdi

    # -- measurements -------------------------------------------------------------------------

    def _warn_once(self, key, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text + ' (reported once; counted in /diagnostics)')

    def _mapping(self, names) -> _Mapping:
        key = tuple(names)
        found = self._mappings.get(key)
        if found is None:
            if len(self._mappings) >= _MAPPINGS_KEPT:
                self._mappings.clear()      # a stream of ever new names: start over
            found = self._mappings[key] = _Mapping(key, self._joints)
        return found

    def _note_names(self, mapping: _Mapping, topic: str) -> None:
        # Rare: a message naming joints this node does not control, or one twice.
        self._unknown_names += bool(mapping.unknown)
        for name in mapping.unknown:
            self._warn_once(('unknown', topic, name), f'{topic} names joint {name!r}, which '
                            f'this controller does not control (joints: {self._joints}): '
                            'ignored')
        for name in mapping.twice:
            self._warn_once(('twice', topic, name), f'{topic} names joint {name!r} more than '
                            'once: its entries are not used')

    def _on_joint_state_data(self, data: bytes) -> None:
        """A serialized joint state (the hot path takes them raw): read in place when it has
        the layout the simulator sends (every joint in order, three arrays of an entry per
        joint; cdr.KnownLayouts), else deserialized and handled as a message."""
        taken = self._take(self._joint_reader, data, 'joint_states', self._on_joint_state)
        if taken is None:
            return
        key, (position, velocity, _) = taken
        if not (self._one and self._joint_state_one(key, float(position[0]),
                                                    float(velocity[0]))):
            self._joint_state_entries(key, position, velocity, self._in_order)

    def _take(self, reader: KnownLayouts, data: bytes, topic: str, on_message) -> tuple | None:
        """``(stamp [ns], arrays)`` of serialized ``data`` read in place by ``reader``, or
        None once ``data`` went the slow way: deserialized and handed to ``on_message``, or,
        if the serializer refuses it (only a raw publisher can send such bytes), dropped,
        counted and warned once."""
        key, read = reader.take(data)
        if key is not None:
            self._received_ns = time.perf_counter_ns()
            return key, read
        if read is not None:
            on_message(read)
            return None
        self._undecodable_messages += 1
        self._warn_once(('undecodable', topic), f'{topic}: a message of {len(data)} bytes '
                        f'that is not a valid {reader.msg_type.__name__}: dropped')
        return None

    def _on_joint_state(self, msg: JointState) -> None:
        self._received_ns = time.perf_counter_ns()
        key = _stamp_key(msg.header.stamp)
        if self._one:
            # One joint, the usual message: one entry, named as the joint or unnamed.
            position, velocity = msg.position, msg.velocity
            if len(position) == 1 and len(velocity) <= 1 and \
                    (not msg.name or msg.name == self._joints):
                if self._joint_state_one(key, position[0],
                                         velocity[0] if len(velocity) else 0.0):
                    return
        mapping = self._mapping(msg.name)
        position, velocity = _floats(msg.position), _floats(msg.velocity)
        if mapping.unknown or mapping.twice:
            self._note_names(mapping, 'joint_states')
        if len(position) != mapping.size or len(velocity) not in (0, mapping.size):
            valid = np.zeros(len(self._joints), dtype=bool)
            self._invalid_joint_states(valid, self._zeros, self._zeros, mapping,
                                       (len(msg.name), len(msg.position), len(msg.velocity)))
            self._arrive(self._joints_waiting, (key, self._last_position.copy(),
                                                self._last_velocity.copy(), valid))
            return
        self._joint_state_entries(key, position, velocity, mapping)

    def _joint_state_one(self, key: int, p: float, v: float) -> bool:
        """One joint's sample on floats, if valid (False: the general path handles it)."""
        low, high, fastest, _ = self._limits_one
        if low <= p <= high and abs(v) <= fastest:
            self._arrive(self._joints_waiting, (key, p, v, True))
            return True
        return False

    def _joint_state_entries(self, key: int, position: np.ndarray, velocity: np.ndarray,
                             mapping: _Mapping) -> None:
        """A joint state's entries (one per name of ``mapping``; no velocities: zero)."""
        if not len(velocity):
            velocity = self._zeros
        elif mapping.index is not None:
            velocity = velocity[mapping.index]
        if mapping.index is not None:
            position = position[mapping.index]
        # NaN fails every comparison, inf the limits: one test covers both.
        valid = ((position >= self._position_min) & (position <= self._position_max)
                 & (np.abs(velocity) <= self._velocity_limit))
        if mapping.present is not None:
            valid &= mapping.present
        if not valid.all():
            self._invalid_joint_states(valid, position, velocity, mapping, None)
            position = np.where(valid, position, self._last_position)
            velocity = np.where(valid, velocity, self._last_velocity)
        self._arrive(self._joints_waiting, (key, position, velocity, valid))

    def _invalid_joint_states(self, valid, position, velocity, mapping, lengths) -> None:
        """Count and report (once per kind and joint) the joints this joint state cannot
        give; ``lengths`` (names, positions, velocities) when its arrays do not match."""
        self._invalid_samples += ~valid
        if lengths is not None:
            # The whole message is unusable: one line for all the joints.
            self._warn_once('length_joint', f'joint_states with {lengths[0]} names, '
                            f'{lengths[1]} positions and {lengths[2]} velocities: every joint '
                            f'({", ".join(self._joints)}) holds its last valid state')
            return
        for j in np.flatnonzero(~valid).tolist():
            joint, who = self._joints[j], self._who(j)
            if mapping.present is not None and not mapping.present[j]:
                self._warn_once(('joint', joint), f'joint_states without joint {joint!r} '
                                '(or naming it twice): holding its last valid state')
            elif not (math.isfinite(position[j]) and math.isfinite(velocity[j])):
                self._warn_once(('nan_joint', joint), f'{who}non-finite joint state (position '
                                f'= {position[j]}, velocity = {velocity[j]}): holding the last '
                                'valid one')
            elif not self._position_min[j] <= position[j] <= self._position_max[j]:
                self._warn_once(('range_position', joint), f'{who}joint position '
                                f'{position[j]:g} rad outside the joint limits '
                                f'[{self._position_min[j]:g}, {self._position_max[j]:g}] rad: '
                                'holding the last valid one')
            else:
                self._warn_once(('range_velocity', joint), f'{who}joint velocity '
                                f'{velocity[j]:g} rad/s beyond velocity_limit = '
                                f'{self._velocity_limit[j]:g} rad/s: holding the last valid one')

    def _on_spring_torque_data(self, data: bytes) -> None:
        """A serialized spring torque: as :meth:`_on_joint_state_data`."""
        taken = self._take(self._torque_reader, data, 'spring_torque', self._on_spring_torque)
        if taken is None:
            return
        key, (torque,) = taken
        if not (self._one and self._spring_torque_one(key, float(torque[0]))):
            self._spring_torque_entries(key, torque, self._in_order)

    def _on_spring_torque(self, msg: JointTorque) -> None:
        self._received_ns = time.perf_counter_ns()
        key = _stamp_key(msg.header.stamp)
        if self._one and len(msg.torque) == 1 and (not msg.name or msg.name == self._joints):
            if self._spring_torque_one(key, msg.torque[0]):
                return
        mapping = self._mapping(msg.name)
        torque = _floats(msg.torque)
        if mapping.unknown or mapping.twice:
            self._note_names(mapping, 'spring_torque')
        if len(torque) != mapping.size:
            valid = np.zeros(len(self._joints), dtype=bool)
            self._invalid_torques(valid, self._zeros, mapping, (len(msg.name), len(torque)))
            self._arrive(self._torques_waiting, (key, self._last_torque.copy(), valid))
            return
        self._spring_torque_entries(key, torque, mapping)

    def _spring_torque_one(self, key: int, t: float) -> bool:
        """One joint's spring torque on floats, if valid (False: the general path)."""
        if abs(t) <= self._limits_one[3]:       # False for NaN and inf
            self._arrive(self._torques_waiting, (key, t, True))
            return True
        return False

    def _spring_torque_entries(self, key: int, torque: np.ndarray, mapping: _Mapping) -> None:
        """A spring torque message's entries (one per name of ``mapping``)."""
        if mapping.index is not None:
            torque = torque[mapping.index]
        valid = np.abs(torque) <= self._torque_range     # False for NaN and inf
        if mapping.present is not None:
            valid &= mapping.present
        if not valid.all():
            self._invalid_torques(valid, torque, mapping, None)
            torque = np.where(valid, torque, self._last_torque)
        self._arrive(self._torques_waiting, (key, torque, valid))

    def _invalid_torques(self, valid, torque, mapping, lengths) -> None:
        """As :meth:`_invalid_joint_states`, for a spring torque message."""
        self._invalid_samples += ~valid
        if lengths is not None:
            self._warn_once('length_torque', f'spring_torque with {lengths[0]} names and '
                            f'{lengths[1]} torques: every joint ({", ".join(self._joints)}) '
                            'holds its last valid spring torque')
            return
        for j in np.flatnonzero(~valid).tolist():
            joint, who = self._joints[j], self._who(j)
            if mapping.present is not None and not mapping.present[j]:
                self._warn_once(('torque', joint), f'spring_torque without joint {joint!r} '
                                '(or naming it twice): holding its last valid spring torque')
            elif math.isfinite(torque[j]):
                self._warn_once(('range_torque', joint), f'{who}spring torque {torque[j]:g} '
                                f'N*m beyond torque_sensor_range = {self._torque_range[j]:g} '
                                'N*m: holding the last valid one')
            else:
                self._warn_once(('nan_torque', joint), f'{who}non-finite spring torque '
                                f'({torque[j]}): holding the last valid one')

    def _on_reference(self, msg: ImpedanceReference) -> None:
        mapping = self._mapping(msg.name)
        position = _floats(msg.position)
        velocity, torque = _floats(msg.velocity), _floats(msg.feedforward_torque)
        size = mapping.size
        if len(position) != size or len(velocity) not in (0, size) or \
                len(torque) not in (0, size):
            self._invalid_references += 1
            self._warn_once('reference_length', f'impedance reference with {len(position)} '
                            f'positions, {len(velocity)} velocities and {len(torque)} '
                            f'feed-forward torques for {size} joints '
                            f'({list(msg.name) or self._joints}): dropped')
            return
        velocity = velocity if len(velocity) else np.zeros(size)
        torque = torque if len(torque) else np.zeros(size)
        if mapping.index is None:
            # Every joint, in order (the usual message): the limits as they are.
            targets = slice(None)
            keep = ((position >= self._position_min) & (position <= self._position_max)
                    & (np.abs(velocity) <= self._velocity_limit)
                    & (np.abs(torque) <= self._torque_range))
        else:
            targets = mapping.targets
            joint = np.maximum(targets, 0)
            keep = ((targets >= 0) & (position >= self._position_min[joint])
                    & (position <= self._position_max[joint])
                    & (np.abs(velocity) <= self._velocity_limit[joint])
                    & (np.abs(torque) <= self._torque_range[joint]))
        if not keep.all():
            targets = mapping.targets
            self._drop_reference_entries(keep, targets, position, velocity, torque, msg.name)
            if not keep.any():
                return
            targets, position = targets[keep], position[keep]
            velocity, torque = velocity[keep], torque[keep]
        # A reference applies from its stamp on (zero stamp: at once), so a run can be
        # scripted ahead of sim time and still be repeatable; equal stamps in arrival order.
        self._reference_count += 1
        bisect.insort(self._references, (_stamp_key(msg.header.stamp), self._reference_count,
                                         targets, position, velocity, torque))
        if len(self._references) > MAX_PENDING_REFERENCES:
            # The one due last goes: a flood stamped far ahead never keeps out one due now.
            dropped = self._references.pop()
            self._invalid_references += 1
            self._warn_once('reference_full', f'more than {MAX_PENDING_REFERENCES} impedance '
                            'references pending: dropped the one due last (position '
                            f'{dropped[3].tolist()} rad)')

    def _drop_reference_entries(self, keep, targets, position, velocity, torque, names) -> None:
        for i in np.flatnonzero(~keep).tolist():
            self._invalid_references += 1
            j = int(targets[i])
            values = (f'(position {position[i]:g} rad, velocity {velocity[i]:g} rad/s, '
                      f'feed-forward {torque[i]:g} N*m)')
            if j < 0:
                name = names[i]
                self._warn_once(('reference_joint', name), f'impedance reference for joint '
                                f'{name!r}, which this controller does not control (or named '
                                f'twice; joints: {self._joints}): dropped')
                continue
            self._joint_invalid_references[j] += 1
            joint = self._joints[j]
            if not all(math.isfinite(v) for v in (position[i], velocity[i], torque[i])):
                kind, problem = 'nan', 'is not finite'
            elif not self._position_min[j] <= position[i] <= self._position_max[j]:
                kind, problem = 'position', (f'has a position outside the joint limits '
                                             f'[{self._position_min[j]:g}, '
                                             f'{self._position_max[j]:g}] rad')
            elif abs(velocity[i]) > self._velocity_limit[j]:
                kind, problem = 'velocity', (f'has a velocity beyond velocity_limit = '
                                             f'{self._velocity_limit[j]:g} rad/s')
            else:
                kind, problem = 'torque', (f'has a feed-forward torque beyond '
                                           f'torque_sensor_range = {self._torque_range[j]:g} N*m')
            self._warn_once(('reference_' + kind, joint), f'impedance reference for joint '
                            f'{joint!r} {values} {problem}: dropped')

    def _arrive(self, waiting: list, half: tuple) -> None:
        """A new half of one topic (``waiting``: its topic's list), paired if it can be.

        It waits beside an older half of its topic (up to PAIR_DEPTH): in a backlog the next
        joint state can be taken before this sample's spring torque, and flushing the waiting
        joint state then made every tick of a controller a step behind a pair miss. A half
        beyond the depth flushes the oldest.
        """
        if len(waiting) >= PAIR_DEPTH:
            self._flush_older()
        waiting.append(half)
        self._try_tick()

    def _try_tick(self) -> None:
        joints, torques = self._joints_waiting, self._torques_waiting
        while joints and torques:
            joint, torque = joints[0], torques[0]
            if joint[0] != torque[0]:
                # Two different samples: the older one's partner will not come (its topic
                # has passed it).
                self._flush_older()
                continue
            del joints[0], torques[0]
            self._pending_since = None
            self._tick(joint[0], joint[1], joint[2], torque[1], joint[3] & torque[2])
            # Reaction time: the sample's second half taken from DDS -> its command
            # published (the executor's delivery before the callback is not in it).
            self._reaction_ns[self._reactions % REACTION_WINDOW] = \
                time.perf_counter_ns() - self._received_ns
            self._reactions += 1
        # What is left waits for its partner: the oldest since it came, or since the last
        # tick (after one, what is left starts a wait of its own).
        if not (joints or torques):
            self._pending_since = None
        elif self._pending_since is None:
            self._pending_since = time.monotonic()

    def _flush_older(self) -> None:
        """Tick the oldest waiting half with the last valid value of its missing partner
        (a counted miss); the others stay."""
        joints, torques = self._joints_waiting, self._torques_waiting
        self._pair_misses += 1
        self._pending_since = None
        if not torques or (joints and joints[0][0] < torques[0][0]):
            joint = joints.pop(0)
            self._tick(joint[0], joint[1], joint[2], self._last_torque, joint[3])
        else:
            torque = torques.pop(0)
            self._tick(torque[0], self._last_position, self._last_velocity, torque[1],
                       torque[2])

    def _on_pair_timeout(self) -> None:
        if not (self._joints_waiting or self._torques_waiting):
            self._pending_since = None
            return
        if (self._pending_since is not None
                and time.monotonic() - self._pending_since < self._pair_timeout):
            return
        self._flush_older()
        # A newer half left waiting by the flush waits a full pair_timeout of its own.
        self._try_tick()

    # -- the tick -----------------------------------------------------------------------------

    def _tick(self, key: int, position: np.ndarray, velocity: np.ndarray,
              torque: np.ndarray, valid: np.ndarray) -> None:
        self._ticked = True
        if valid is True and type(torque) is float and type(position) is float:
            if self._tick_one(key, position, velocity, torque):
                return
            position, velocity, torque, valid = _arrays(position, velocity, torque, valid)
        elif type(valid) is bool or type(position) is float or type(torque) is float:
            # One half of the float lane, the other held or invalid.
            position, velocity, torque, valid = _arrays(position, velocity, torque, valid)
        if key == self._last_tick_key:
            # The same sample again: a simulator that did not get our answer re-sends it.
            # Once the watchdog has zeroed a joint, a re-sent old sample never brings its old
            # command back (it used to: a nonzero current while reporting the fault).
            if self._any_fault:
                self._publish_current(self._faulted_zero(), key)
            elif self._last_command is not None:
                self._publish_current(self._last_command, key)
            return
        if (not self._faulted.all() and self._last_tick_key is not None
                and key < self._last_tick_key
                and self._last_tick_key - key < self._sensor_timeout * 1e9):
            # Older than a sample already ticked: the late half of a pair whose newer sample
            # came first (counted as a miss when it was flushed). Stepping the controller with
            # it would run its filters backwards in time, so it is dropped. (Reordering across
            # the two topics happens when the EventsExecutor catches up on a backlog: it takes
            # several messages of one subscription in a row.) A jump back by more than
            # sensor_timeout, or any sample once every joint is in a fault, is a sensor clock
            # that restarted (a new simulator run): new samples.
            return
        self._last_tick_key = key
        now = time.monotonic()
        if self._any_fault or not valid.all():
            if not self._joint_faults(key, now, position, velocity, torque, valid):
                return
        else:
            self._last_valid_rx.fill(now)
            self._last_valid_key.fill(key)
            # Copied into the node's own arrays (the float lane writes them in place).
            np.copyto(self._last_position, position)
            np.copyto(self._last_velocity, velocity)
            np.copyto(self._last_torque, torque)
        references = self._references
        if references and references[0][0] <= key:
            self._take_references(key)
        theta_ref, omega_ref, tau_ff = self._reference
        if self._any_prime:
            self._prime(position, torque)
        out = self._bank.step(position, torque, theta_ref, tau_ff=tau_ff)
        current, saturated = out.current, out.saturated
        if self._any_fault:
            current = np.where(self._faulted, 0.0, current)
            saturated = saturated & ~self._faulted
        if not math.isfinite(current.sum()):
            current = self._output_fault(current, position, torque)
            if self._faulted.all():
                self._publish_current(self._zeros, key)
                self._last_command = self._zeros
                return
        self._ticks += 1
        self._saturated_ticks += saturated
        self._publish_current(current, key)
        self._last_command = current
        if self._ticks % self._state_decimation:
            return
        self._publish_state(key, (theta_ref, omega_ref, position, velocity, torque), out,
                            current, saturated, out.dob_enabled)

    def _tick_one(self, key: int, position: float, velocity: float,
                  torque: float) -> bool:
        """The tick of one joint's valid sample on floats: what the general path computes,
        in the same operations. Returns False, having done nothing, for what only the general
        path handles (a fault, a prime, a re-sent or older sample)."""
        last = self._last_tick_key
        if self._any_fault or self._any_prime or (last is not None and key <= last):
            return False
        self._last_tick_key = key
        self._last_valid_rx[0] = time.monotonic()
        self._last_valid_key[0] = key
        self._last_position[0], self._last_velocity[0], self._last_torque[0] = \
            position, velocity, torque
        references = self._references
        if references and references[0][0] <= key:
            self._take_references(key)
        theta_ref, omega_ref, tau_ff = self._reference_one
        out = self._bank.single.step(position, torque, theta_ref, tau_ff=tau_ff)
        current = out.current
        if not math.isfinite(current):
            self._output_fault(*_arrays(current, position, torque))
            self._publish_current(self._zeros, key)
            self._last_command = self._zeros
            return True
        self._ticks += 1
        self._saturated_ticks[0] += out.saturated
        self._publish_current(current, key)
        self._last_command = current
        if self._ticks % self._state_decimation == 0:
            self._publish_state(key, (theta_ref, omega_ref, position, velocity, torque), out,
                                current, out.saturated, out.dob_enabled)
        return True

    def _publish_state(self, key: int, inputs: tuple, out, current, saturated,
                       dob_enabled) -> None:
        """controller_state of this tick: ``inputs`` (reference position and velocity,
        position, velocity, spring torque), the tick's ``out`` (a BankOutput, or one joint's
        ControllerOutput: the same fields), the current sent and the saturated and DOB
        flags; arrays, or one joint's floats and bools."""
        for view, value in zip(self._state_inputs, inputs):
            view[...] = value
        for view, field in zip(self._state_outputs, _STATE_OUTPUTS):
            view[...] = getattr(out, field)
        self._state_current[...] = current
        self._state_saturated[...] = saturated
        self._state_dob[...] = dob_enabled
        self._state_pub.publish(self._state_layout.payload(key))

    def _joint_faults(self, key, now, position, velocity, torque, valid) -> bool:
        """The tick's per-joint safety when a joint is invalid or in a fault (a rare path).

        Returns False when no joint may be commanded: zero current went out, nothing ticks.
        """
        previous_keys = self._last_valid_key.copy()
        np.copyto(self._last_valid_rx, now, where=valid)
        np.copyto(self._last_valid_key, key, where=valid)
        self._last_position = np.where(valid, position, self._last_position)
        self._last_velocity = np.where(valid, velocity, self._last_velocity)
        self._last_torque = np.where(valid, torque, self._last_torque)
        # Zero current, also when the watchdog has tripped already: only a valid sample
        # resumes control (an invalid one used to clear the fault and re-prime).
        expired = ~valid & (self._faulted | (now - self._last_valid_rx > self._sensor_timeout))
        for j in np.flatnonzero(expired).tolist():
            self._enter_fault(j, 'invalid measurements for longer than sensor_timeout')
        for j in np.flatnonzero(valid & self._faulted).tolist():
            # The sample right after the last one ticked: the sensor stalled (a lockstep
            # simulator held its state, ignoring the zero commands, which matched no step), so
            # the run goes on where it was. Anything else is a new start: primed, no kick.
            stalled = (previous_keys[j] != _NO_KEY
                       and abs(key - int(previous_keys[j]) - self._period_ns) < 1e3)
            self.get_logger().info(f'{self._who(j)}valid measurements again after: '
                                   f'{self._faults[j]}; control '
                                   + ('continues' if stalled else 'resumes'))
            self._faulted[j] = False
            self._faults[j] = ''
            self._needs_prime[j] = self._broken[j] or not stalled
            self._broken[j] = False
        self._any_fault = bool(self._faulted.any())
        self._any_prime = bool(self._needs_prime.any())
        if self._faulted.all():
            self._publish_current(self._zeros, key)
            self._last_command = self._zeros
            return False
        return True

    def _take_references(self, key: int) -> None:
        position, velocity, torque = self._reference
        references = self._references
        while references and references[0][0] <= key:
            _, _, joints, theta_ref, omega_ref, tau_ff = references.pop(0)
            position[joints], velocity[joints], torque[joints] = theta_ref, omega_ref, tau_ff
        if self._one:
            self._reference_one = (float(position[0]), float(velocity[0]), float(torque[0]))

    def _prime(self, position: np.ndarray, torque: np.ndarray) -> None:
        # Joints starting afresh: a new controller's state, primed on this sample (no kick).
        chosen = np.flatnonzero(self._needs_prime & ~self._faulted)
        if len(chosen):
            theta_ref, _, tau_ff = self._reference
            self._bank.reset(chosen)
            self._bank.prime(position, torque, theta_ref, tau_ff, joints=chosen)
            self._needs_prime[chosen] = False
            self._any_prime = bool(self._needs_prime.any())

    def _output_fault(self, current, position, torque) -> np.ndarray:
        # Cannot come from the checked inputs and gains; if it ever does, the filters' state
        # is what broke: zero current, and a fresh, primed controller once valid again.
        bad = ~np.isfinite(current)
        for j in np.flatnonzero(bad).tolist():
            self._output_faults[j] += 1
            self._broken[j] = True
            self._enter_fault(j, f'the control law gave a non-finite current '
                              f'({current[j]}) for position {position[j]:g} rad, spring torque '
                              f'{torque[j]:g} N*m')
        return np.where(bad, 0.0, current)

    def _faulted_zero(self) -> np.ndarray:
        """The last command with the joints in a fault at zero."""
        last = self._zeros if self._last_command is None else self._last_command
        return np.where(self._faulted, 0.0, last)

    def _publish_current(self, current, key: int | None = None) -> None:
        """The command ``current`` [A], stamped ``key`` (the sample's stamp [ns]; None:
        now)."""
        self._command_current[...] = current
        # Serialized (FixedLayout): what publish(msg) sends, without converting a message.
        self._command_pub.publish(self._command_layout.payload(
            self.get_clock().now().nanoseconds if key is None else key))

    def _enter_fault(self, j: int, reason: str) -> None:
        if not self._faulted[j]:
            self._timeouts[j] += 1
            self.get_logger().error(f'{self._who(j)}{reason}: sending zero current')
        self._faulted[j] = True
        self._faults[j] = reason
        self._needs_prime[j] = True
        self._any_fault = self._any_prime = True

    def _on_watchdog(self) -> None:
        now = time.monotonic()
        if now - self._watchdog_ran < 0.5 * self._sensor_timeout / 5.0:
            # A run right after the last: an rcl timer keeps its phase, so a run delayed by a
            # long callback (a parameter set's check or reconfigure) is followed at once by
            # the next, with no chance for the control thread to tick in between. Two such
            # looks are one: the stale test needs two runs some period apart.
            return
        self._watchdog_ran = now
        if self._ticked:
            # Samples came since the last run: the executor was free to deliver them.
            self._stale_seen[:] = False
            self._ticked = False
        heard = np.isfinite(self._last_valid_rx)
        if not heard.any():
            return          # nothing heard yet: nothing commanded yet either
        # Stale at two runs in a row, with the executor free to deliver samples in between:
        # a long callback of this node (a parameter change) is not a dead sensor. Period
        # timeout/5 and threshold 0.6 timeout keep the detection within the timeout.
        stale = heard & (now - self._last_valid_rx > 0.6 * self._sensor_timeout)
        tripped = stale & self._stale_seen
        if tripped.any():
            for j in np.flatnonzero(tripped).tolist():
                self._enter_fault(j, f'no valid measurement for {self._sensor_timeout:g} s '
                                  '(sensor_timeout)')
            self._publish_current(self._faulted_zero())
        self._stale_seen = stale

    # -- diagnostics and stop -----------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        # The snapshot under the lock; the percentiles and the message outside it, so the
        # report never holds up a tick.
        with self._lock:
            values, level, message, window = self._diagnostics_snapshot()
        values.update(_reaction_report(window))
        joints = ', '.join(self._joints)
        self._diagnostics_pub.publish(diagnostics.status_array(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: {joints}',
            joints, level, message, values))

    def _diagnostics_snapshot(self) -> tuple:
        now = time.monotonic()
        rate = (self._ticks - self._ticks_at_report) / max(now - self._report_time, 1e-9)
        self._ticks_at_report, self._report_time = self._ticks, now
        several = len(self._joints) > 1
        faulted = np.flatnonzero(self._faulted).tolist()
        if faulted:
            level = diagnostics.ERROR
            message = ('; '.join(f'{self._joints[j]}: {self._faults[j]}' for j in faulted)
                       if several else self._faults[0])
        elif self._pair_misses or self._invalid_samples.any() or self._invalid_references:
            level, message = diagnostics.WARN, 'running; late or invalid samples counted'
        else:
            level, message = diagnostics.OK, 'running'
        configs = self._bank.configs

        def each(values):
            return ', '.join(values)
        values = {
            'loop_rate_hz': f'{rate:.1f}', 'ticks': self._ticks,
            'late_samples': self._pair_misses,
            'invalid_samples': int(self._invalid_samples.sum()),
            'saturated_ticks': int(self._saturated_ticks.sum()),
            'sensor_timeouts': int(self._timeouts.sum()),
            'invalid_references': self._invalid_references,
            'output_faults': int(self._output_faults.sum()),
            'unknown_joint_messages': self._unknown_names,
            'undecodable_messages': self._undecodable_messages,
            'watchdog': 'tripped' if faulted else 'ok',
            # With several joints: the values of all, in the order of `joints`.
            'dob_enabled': each(str(c.dob_enabled).lower() for c in configs),
            'Kpi': each(f'{c.Kpi:g}' for c in configs),
            'Kdi': each(f'{c.Kdi:g}' for c in configs),
        }
        if several:
            for j, (joint, config) in enumerate(zip(self._joints, configs)):
                values.update({
                    f'{joint}.watchdog': 'tripped' if self._faulted[j] else 'ok',
                    f'{joint}.fault': self._faults[j] or '-',
                    f'{joint}.invalid_samples': int(self._invalid_samples[j]),
                    f'{joint}.invalid_references': int(self._joint_invalid_references[j]),
                    f'{joint}.saturated_ticks': int(self._saturated_ticks[j]),
                    f'{joint}.sensor_timeouts': int(self._timeouts[j]),
                    f'{joint}.output_faults': int(self._output_faults[j]),
                    f'{joint}.dob_enabled': str(config.dob_enabled).lower(),
                    f'{joint}.Kpi': f'{config.Kpi:g}', f'{joint}.Kdi': f'{config.Kdi:g}'})
        # The reaction times since the last report [us], then a new window.
        window = self._reaction_ns[:min(self._reactions, REACTION_WINDOW)] / 1000.0
        self._reactions = 0
        return values, level, message, window

    def stop(self) -> None:
        """Last words: the control thread ends, zero current for every joint, and wait
        (briefly) until the subscribers have it."""
        self._hot.stop()
        self._publish_current(self._zeros)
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
        return {'ticks': self._ticks, 'late_samples': self._pair_misses,
                'invalid_samples': int(self._invalid_samples.sum()),
                'sensor_timeouts': int(self._timeouts.sum()),
                'invalid_references': self._invalid_references,
                'output_faults': int(self._output_faults.sum()),
                'undecodable_messages': self._undecodable_messages}


def _checked(mapping: dict) -> tuple:
    """What one joint's stability check depends on, for telling a changed set."""
    return tuple(mapping.get(name) for name in _CHECKED_NAMES)


def _reaction_report(window) -> dict:
    """Percentiles [us] of a window of reaction times [us] ('-' for an empty one), and how
    many samples it holds (ticks of a paired sample; a flushed half has no reaction)."""
    if len(window) == 0:
        return {**{f'reaction_time_{name}_us': '-' for name in ('p50', 'p99', 'p999', 'max')},
                'reaction_time_samples': 0}
    p50, p99, p999 = np.percentile(window, (50.0, 99.0, 99.9))
    return {'reaction_time_p50_us': f'{p50:.1f}', 'reaction_time_p99_us': f'{p99:.1f}',
            'reaction_time_p999_us': f'{p999:.1f}', 'reaction_time_max_us': f'{window.max():.1f}',
            'reaction_time_samples': len(window)}




def main(args=None) -> int:
    """Entry point of ``ros2 run sea_control_node sea_control_node``."""
    return run_node(SeaControlNode, 'sea_control_node', args)


if __name__ == '__main__':
    raise SystemExit(main())
