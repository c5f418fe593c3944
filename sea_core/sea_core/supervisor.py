"""What the controller node does between its messages and the control law, free of ROS.

The node (``sea_control_node``) converts messages to numbers and stamps and parameters to
configs; :class:`ControlSupervisor` does the rest, joint by joint: it maps a message's names to
the joints (:class:`NameMapping`), refuses measurements the actuator cannot produce
(:class:`JointLimits`), pairs the joint state and the spring torque of one sample by their
stamp (:class:`SamplePairing`), applies stamped references when they are due
(:class:`ReferenceQueue`), keeps the sensor-timeout / fault / prime state machine, ticks the
:class:`~sea_core.controller_bank.ControllerBank`, and hands the command and the state of each
tick to a sink. Time comes from a clock it is given (steady time [s]), so a test drives it
sample by sample.

The parameter rows of the controller node's plumbing are here too (:data:`JOINTS`,
:data:`SUPERVISOR_TABLE`, :data:`LIMITS_TABLE`, :data:`PER_JOINT_NAMES`).
"""

from __future__ import annotations

import bisect
import math
import time
from typing import Callable, Protocol, Sequence

import numpy as np

from .controller_bank import ControllerBank
from .params import (CONTROLLER_TABLE, PLANT_TABLE, ControllerConfig, ParameterSpec,
                     joints_spec, match_names)

__all__ = ['JOINTS', 'SUPERVISOR_TABLE', 'LIMITS_TABLE', 'COMMON_CONTROLLER',
           'JOINT_CONTROLLER', 'PER_JOINT_NAMES', 'CHECKED_NAMES', 'checked_values',
           'pair_check_period', 'NameMapping', 'NameMappings', 'JointLimits', 'ReferenceQueue',
           'SamplePairing', 'ControlSupervisor', 'CommandSink', 'reaction_report',
           'PAIR_DEPTH', 'MAX_PENDING_REFERENCES', 'REACTION_WINDOW']

#: The joints the node controls: read first, it names every per-joint parameter.
JOINTS = joints_spec('the joints controlled, in the order of the command and state arrays; '
                     "with several, each joint's parameters are <joint>.<name> (knee.Kpi), "
                     'with one the plain names (Kpi)')

#: The node-wide rows of the supervision (timeouts, pairing, reporting).
SUPERVISOR_TABLE = (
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
)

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
#: Each limit's default, by name.
LIMIT_DEFAULTS = {spec.name: spec.default for spec in LIMITS_TABLE}

#: The rows of the control law that are common to all joints (the bank ticks at one rate).
COMMON_CONTROLLER = ('control_rate_hz',)
JOINT_CONTROLLER = tuple(spec for spec in CONTROLLER_TABLE if spec.name not in COMMON_CONTROLLER)
#: The plain names that exist once per joint: ``<joint>.<name>`` with several joints.
PER_JOINT_NAMES = (tuple(spec.name for spec in JOINT_CONTROLLER)
                   + tuple(f'nominal.{spec.name}' for spec in PLANT_TABLE)
                   + tuple(spec.name for spec in LIMITS_TABLE))
#: What the stability check of one joint reads.
CHECKED_NAMES = PER_JOINT_NAMES + COMMON_CONTROLLER

#: Reaction times kept per /diagnostics report (the newest, when more ticks come).
REACTION_WINDOW = 1 << 16
#: Halves of one topic that wait for their partners at most (see SamplePairing.arrive).
PAIR_DEPTH = 2
#: Pending (future-stamped) reference messages kept at most; beyond it the one due last is
#: dropped and counted.
MAX_PENDING_REFERENCES = 1000
#: Distinct name lists of incoming messages whose mapping to the joints is kept.
MAPPINGS_KEPT = 256
#: Stamp key of a joint never measured validly.
_NO_KEY = np.iinfo(np.int64).min


def checked_values(mapping: dict) -> tuple:
    """What one joint's stability check depends on, for telling a changed set."""
    return tuple(mapping.get(name) for name in CHECKED_NAMES)


def pair_check_period(pair_timeout: float) -> float:
    """Period [s] of the pair-timeout check: half the timeout, not below 1 ms (a Python
    timer cannot do better, and a faster one would only burn CPU)."""
    return max(pair_timeout / 2.0, 1e-3)


def _arrays(*values) -> tuple:
    """One joint's floats (and valid flag) of the float lane as the general path's arrays."""
    return tuple(np.array((v,)) if type(v) in (float, bool) else v for v in values)


def _floats(field) -> np.ndarray:
    """A message's float64[] field (array.array, or a list when built in-process) as an
    ndarray, without a copy when it can."""
    return np.asarray(field, dtype=np.float64)


class NameMapping:
    """Where a message's entries go, for one tuple of names (built once, then cached).

    ``size``: entries the message must have per array (its names; the node's joints for an
    empty name list). ``index`` (None: the joints in order): entry of each joint;
    ``present`` (None: all): joints found once in the names; ``targets``: the joint of each
    entry (-1: not one of the node's, or named twice); ``unknown``: names of no joint;
    ``twice``: joints named more than once (sea_core.params.match_names).
    """

    __slots__ = ('size', 'index', 'present', 'targets', 'unknown', 'twice')

    def __init__(self, names: tuple, joints: Sequence[str]):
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


class NameMappings:
    """The :class:`NameMapping` of each distinct name list seen, at most MAPPINGS_KEPT."""

    def __init__(self, joints: Sequence[str]):
        self._joints = list(joints)
        self._kept: dict[tuple, NameMapping] = {}

    def __call__(self, names) -> NameMapping:
        key = tuple(names)
        found = self._kept.get(key)
        if found is None:
            if len(self._kept) >= MAPPINGS_KEPT:
                self._kept.clear()      # a stream of ever new names: start over
            found = self._kept[key] = NameMapping(key, self._joints)
        return found


class JointLimits:
    """What each joint's actuator can be (the rows of :data:`LIMITS_TABLE`), as arrays.

    Parameters
    ----------
    mappings : sequence of mapping
        One per joint, with the plain names of :data:`LIMITS_TABLE` (a row missing: its
        default).

    Attributes
    ----------
    position_min, position_max : ndarray, shape (N,)
        Joint limits [rad].
    velocity_limit : ndarray, shape (N,)
        Largest plausible output velocity magnitude [rad/s].
    torque_range : ndarray, shape (N,)
        Range of the spring torque sensor [N*m].
    one : tuple of float
        Joint 0's four limits as floats (the one-joint float lane's).
    """

    def __init__(self, mappings: Sequence[dict]):
        def limits(name):
            return np.array([mapping.get(name, LIMIT_DEFAULTS[name]) for mapping in mappings],
                            dtype=float)
        self.position_min = limits('position_min')
        self.position_max = limits('position_max')
        self.velocity_limit = limits('velocity_limit')
        self.torque_range = limits('torque_sensor_range')
        self.one = (float(self.position_min[0]), float(self.position_max[0]),
                    float(self.velocity_limit[0]), float(self.torque_range[0]))

    def joint_state_valid(self, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Per joint: the position within the limits and the velocity plausible (False for
        NaN, which fails every comparison, and inf)."""
        return ((position >= self.position_min) & (position <= self.position_max)
                & (np.abs(velocity) <= self.velocity_limit))

    def torque_valid(self, torque: np.ndarray) -> np.ndarray:
        """Per joint: the spring torque within the sensor's range (False for NaN and inf)."""
        return np.abs(torque) <= self.torque_range


class ReferenceQueue:
    """Stamped impedance references, pending until their stamp, then applied in order.

    Entries sorted by (stamp key, arrival): ``(key, arrival, joints, position, velocity,
    feed-forward)``, the joints an index array or slice, the rest arrays. :attr:`current`
    holds the reference in force: position [rad], velocity [rad/s], feed-forward [N*m], one
    entry per joint; :attr:`current_one` joint 0's as floats.
    """

    def __init__(self, n: int):
        self.pending: list[tuple] = []
        self._count = 0
        self.current = (np.zeros(n), np.zeros(n), np.zeros(n))
        self.current_one = (0.0, 0.0, 0.0)
        self._one = n == 1

    def add(self, key: int, joints, position, velocity, torque) -> tuple | None:
        """Queue a reference due at ``key`` [ns]; the entry dropped to keep at most
        MAX_PENDING_REFERENCES (the one due last), or None."""
        # A reference applies from its stamp on (zero stamp: at once), so a run can be
        # scripted ahead of sim time and still be repeatable; equal stamps in arrival order.
        self._count += 1
        bisect.insort(self.pending, (key, self._count, joints, position, velocity, torque))
        if len(self.pending) > MAX_PENDING_REFERENCES:
            # The one due last goes: a flood stamped far ahead never keeps out one due now.
            return self.pending.pop()
        return None

    def take(self, key: int) -> None:
        """Apply every reference due at ``key`` [ns] (stamp <= key)."""
        pending = self.pending
        if not (pending and pending[0][0] <= key):
            return
        position, velocity, torque = self.current
        while pending and pending[0][0] <= key:
            _, _, joints, theta_ref, omega_ref, tau_ff = pending.pop(0)
            position[joints], velocity[joints], torque[joints] = theta_ref, omega_ref, tau_ff
        if self._one:
            self.current_one = (float(position[0]), float(velocity[0]), float(torque[0]))


class SamplePairing:
    """The halves of each sample (joint state, spring torque) paired by their stamp.

    Parameters
    ----------
    pair : callable ``(joint_half, torque_half)``
        Ticks a sample whose two halves came.
    joint_alone, torque_alone : callable ``(half)``
        Tick a half whose partner will not come (a counted miss).
    clock : callable, optional
        Steady time [s] (default: time.monotonic).

    Notes
    -----
    A joint-state half is ``(stamp key [ns], position, velocity, valid)``, a torque half
    ``(stamp key, torque, valid)``. Halves wait for their partner, oldest first, at most
    PAIR_DEPTH a topic.
    """

    def __init__(self, pair: Callable, joint_alone: Callable, torque_alone: Callable,
                 clock: Callable[[], float] = time.monotonic):
        self.joints: list[tuple] = []
        self.torques: list[tuple] = []
        self.misses = 0
        self.pending_since = None   # steady time [s] a half sample has waited since
        self._pair, self._joint_alone, self._torque_alone = pair, joint_alone, torque_alone
        self._clock = clock

    def arrive(self, waiting: list, half: tuple) -> None:
        """A new half of one topic (``waiting``: :attr:`joints` or :attr:`torques`), paired
        if it can be.

        It waits beside an older half of its topic (up to PAIR_DEPTH): in a backlog the next
        joint state can be taken before this sample's spring torque, and flushing the waiting
        joint state then made every tick of a controller a step behind a pair miss. A half
        beyond the depth flushes the oldest.
        """
        if len(waiting) >= PAIR_DEPTH:
            self.flush_older()
        waiting.append(half)
        self.try_pair()

    def try_pair(self) -> None:
        """Tick every sample whose two halves are here."""
        joints, torques = self.joints, self.torques
        while joints and torques:
            joint, torque = joints[0], torques[0]
            if joint[0] != torque[0]:
                # Two different samples: the older one's partner will not come (its topic
                # has passed it).
                self.flush_older()
                continue
            del joints[0], torques[0]
            self.pending_since = None
            self._pair(joint, torque)
        # What is left waits for its partner: the oldest since it came, or since the last
        # tick (after one, what is left starts a wait of its own).
        if not (joints or torques):
            self.pending_since = None
        elif self.pending_since is None:
            self.pending_since = self._clock()

    def flush_older(self) -> None:
        """Tick the oldest waiting half alone (a counted miss); the others stay."""
        joints, torques = self.joints, self.torques
        self.misses += 1
        self.pending_since = None
        if not torques or (joints and joints[0][0] < torques[0][0]):
            self._joint_alone(joints.pop(0))
        else:
            self._torque_alone(torques.pop(0))

    def timeout(self, pair_timeout: float) -> None:
        """The periodic check: a half that waited ``pair_timeout`` [s] ticks alone."""
        if not (self.joints or self.torques):
            self.pending_since = None
            return
        if self.pending_since is not None and self._clock() - self.pending_since < pair_timeout:
            return
        self.flush_older()
        # A newer half left waiting by the flush waits a full pair_timeout of its own.
        self.try_pair()


class CommandSink(Protocol):
    """Where the supervisor's output goes (the node: its publishers)."""

    def command(self, current, key: int | None) -> None:
        """The command ``current`` [A] of every joint, stamped ``key`` [ns] (None: now)."""

    def state(self, key: int, inputs: tuple, out, current, saturated, dob_enabled) -> None:
        """The state of the tick of ``key``: ``inputs`` (reference position and velocity,
        position, velocity, spring torque), the tick's ``out`` (BankOutput, or one joint's
        ControllerOutput), the current sent and the saturated and DOB flags; arrays, or one
        joint's floats and bools."""


class ControlSupervisor:
    """The controller node's logic without ROS: validity, pairing, references, safety, ticks.

    Parameters
    ----------
    joints : sequence of str, length N
        The joints, in the order of every array.
    configs : sequence of ControllerConfig, length N
        Each joint's control law.
    limits : sequence of mapping, length N
        Each joint's :data:`LIMITS_TABLE` values (plain names).
    sensor_timeout, pair_timeout : float > 0
        [s], as the rows of :data:`SUPERVISOR_TABLE`.
    state_decimation : int >= 1
        A state every this many ticks.
    sink : CommandSink
        Takes each command and state.
    log : object with ``info``, ``warning`` and ``error`` methods taking a str
        Where its lines go (the node's logger).
    clock : callable, optional
        Steady time [s] (default: time.monotonic).

    Notes
    -----
    Safety, per joint: a measurement that is missing, not finite or not what the actuator
    can be (outside the joint limits, faster than ``velocity_limit``, beyond
    ``torque_sensor_range``), or all of a message whose arrays do not match its names, is
    never used (the tick holds the joint's last valid value and counts it, warned once per
    kind and joint); such a reference entry is dropped. No valid measurement of a joint for
    longer than ``sensor_timeout`` sends that joint zero current (the others go on) and
    reports it; its control resumes on its own, primed without a kick, when valid samples
    return. The current commands are always finite and never exceed ``current_limit``.

    One joint: the usual sample (valid, no fault) runs on floats, without numpy, through the
    bank's single DobImpedanceController (arrays of one cost more than the arithmetic: the
    node's two handlers of a sample took a median 12 us in-process on the float lane, 23 us
    on the general path and 29 us with the bank on arrays of one); the rest, and any number
    of joints, on the general path of arrays, which gives the same numbers, bit for bit. Set
    :attr:`float_lane` False to run the general path alone.
    """

    def __init__(self, joints: Sequence[str], configs: Sequence[ControllerConfig],
                 limits: Sequence[dict], sensor_timeout: float, pair_timeout: float,
                 state_decimation: int, sink: CommandSink, log,
                 clock: Callable[[], float] = time.monotonic):
        joints = self.joints = list(joints)
        n = len(joints)
        self.bank = ControllerBank(configs)
        self._period_ns = self.bank.period * 1e9
        self.sensor_timeout = sensor_timeout
        self.pair_timeout = pair_timeout
        self.state_decimation = state_decimation
        self._sink, self._log, self._clock = sink, log, clock
        self.float_lane = n == 1
        self.limits = JointLimits(limits)
        self.mapping = NameMappings(joints)
        self.in_order = self.mapping(joints)
        self.undecodable_messages = 0
        self.pairing = SamplePairing(self._pair, self._joint_alone, self._torque_alone, clock)
        self.references = ReferenceQueue(n)

        # Last valid measurements; one entry per joint.
        self._zeros = np.zeros(n)
        self._zeros.flags.writeable = False
        self._last_position = np.zeros(n)
        self._last_velocity = np.zeros(n)
        self._last_torque = np.zeros(n)
        self.last_valid_rx = np.full(n, -math.inf)   # steady time [s] of the last valid sample
        self._last_valid_key = np.full(n, _NO_KEY, dtype=np.int64)   # its stamp key
        self._last_tick_key = None
        self._last_command = None
        self.faulted = np.ones(n, dtype=bool)
        self.any_fault = True
        self.faults = ['waiting for measurements'] * n
        self._needs_prime = np.ones(n, dtype=bool)
        self._any_prime = True
        self._broken = np.zeros(n, dtype=bool)   # non-finite output: a fresh start, always

        # Counters for /diagnostics: node-wide, and per joint.
        self.ticks = 0
        self._ticks_at_report = 0
        self._report_time = clock()
        self.invalid_samples = np.zeros(n, dtype=np.int64)
        self.saturated_ticks = np.zeros(n, dtype=np.int64)
        self.timeouts = np.zeros(n, dtype=np.int64)
        self.invalid_references = 0
        self.joint_invalid_references = np.zeros(n, dtype=np.int64)
        self.output_faults = np.zeros(n, dtype=np.int64)
        self.unknown_names = 0          # messages that named a joint not controlled here
        #: perf_counter time [ns] the last sample's half was taken (the caller sets it).
        self.received_ns = 0
        self._reaction_ns = np.zeros(REACTION_WINDOW, dtype=np.int64)
        self._reactions = 0             # since the last report

        self.ticked = False             # a sample came since the watchdog's last run
        self._stale_seen = np.zeros(n, dtype=bool)
        self._watchdog_ran = -math.inf   # steady time [s] of the watchdog's last run
        self._warned = set()

    def _who(self, j: int) -> str:
        """What a log line about joint ``j`` starts with ('' with one joint, as always)."""
        return '' if len(self.joints) == 1 else f'joint {self.joints[j]!r}: '

    def warn_once(self, key, text: str) -> None:
        """Log ``text`` the first time ``key`` is seen."""
        if key not in self._warned:
            self._warned.add(key)
            self._log.warning(text + ' (reported once; counted in /diagnostics)')

    # -- parameters ---------------------------------------------------------------------------

    def reconfigure(self, configs: Sequence[ControllerConfig], limits: Sequence[dict]) -> bool:
        """New control laws (the joints whose config changed, from the next tick, bumplessly)
        and limits; True when a config changed."""
        changes = {j: config for j, config in enumerate(configs)
                   if config != self.bank.configs[j]}
        if changes:
            self.bank.reconfigure_joints(changes)
        self.limits = JointLimits(limits)
        return bool(changes)

    # -- measurements -------------------------------------------------------------------------

    def _note_names(self, mapping: NameMapping, topic: str) -> None:
        # Rare: a message naming joints this node does not control, or one twice.
        self.unknown_names += bool(mapping.unknown)
        for name in mapping.unknown:
            self.warn_once(('unknown', topic, name), f'{topic} names joint {name!r}, which '
                           f'this controller does not control (joints: {self.joints}): '
                           'ignored')
        for name in mapping.twice:
            self.warn_once(('twice', topic, name), f'{topic} names joint {name!r} more than '
                           'once: its entries are not used')

    def undecodable(self, topic: str, size: int, type_name: str) -> None:
        """Bytes the serializer refused on ``topic``: counted, warned once."""
        self.undecodable_messages += 1
        self.warn_once(('undecodable', topic), f'{topic}: a message of {size} bytes that is '
                       f'not a valid {type_name}: dropped')

    def joint_state_in_order(self, key: int, position: np.ndarray,
                             velocity: np.ndarray) -> None:
        """A joint state of every joint in order (arrays of N) stamped ``key`` [ns]."""
        if not (self.float_lane and self._joint_state_one(key, float(position[0]),
                                                          float(velocity[0]))):
            self._joint_state_entries(key, position, velocity, self.in_order)

    def joint_state(self, key: int, names, position, velocity) -> None:
        """A joint state message's ``names``, positions [rad] and velocities [rad/s] (may be
        empty: zero), stamped ``key`` [ns]."""
        if self.float_lane:
            # One joint, the usual message: one entry, named as the joint or unnamed.
            if len(position) == 1 and len(velocity) <= 1 and \
                    (not names or names == self.joints):
                if self._joint_state_one(key, float(position[0]),
                                         float(velocity[0]) if len(velocity) else 0.0):
                    return
        mapping = self.mapping(names)
        position, velocity = _floats(position), _floats(velocity)
        if mapping.unknown or mapping.twice:
            self._note_names(mapping, 'joint_states')
        if len(position) != mapping.size or len(velocity) not in (0, mapping.size):
            valid = np.zeros(len(self.joints), dtype=bool)
            self._invalid_joint_states(valid, self._zeros, self._zeros, mapping,
                                       (len(names), len(position), len(velocity)))
            self.pairing.arrive(self.pairing.joints, (key, self._last_position.copy(),
                                                      self._last_velocity.copy(), valid))
            return
        self._joint_state_entries(key, position, velocity, mapping)

    def _joint_state_one(self, key: int, p: float, v: float) -> bool:
        """One joint's sample on floats, if valid (False: the general path handles it)."""
        low, high, fastest, _ = self.limits.one
        if low <= p <= high and abs(v) <= fastest:
            self.pairing.arrive(self.pairing.joints, (key, p, v, True))
            return True
        return False

    def _joint_state_entries(self, key: int, position: np.ndarray, velocity: np.ndarray,
                             mapping: NameMapping) -> None:
        """A joint state's entries (one per name of ``mapping``; no velocities: zero)."""
        if not len(velocity):
            velocity = self._zeros
        elif mapping.index is not None:
            velocity = velocity[mapping.index]
        if mapping.index is not None:
            position = position[mapping.index]
        valid = self.limits.joint_state_valid(position, velocity)
        if mapping.present is not None:
            valid &= mapping.present
        if not valid.all():
            self._invalid_joint_states(valid, position, velocity, mapping, None)
            position = np.where(valid, position, self._last_position)
            velocity = np.where(valid, velocity, self._last_velocity)
        self.pairing.arrive(self.pairing.joints, (key, position, velocity, valid))

    def _invalid_joint_states(self, valid, position, velocity, mapping, lengths) -> None:
        """Count and report (once per kind and joint) the joints this joint state cannot
        give; ``lengths`` (names, positions, velocities) when its arrays do not match."""
        self.invalid_samples += ~valid
        if lengths is not None:
            # The whole message is unusable: one line for all the joints.
            self.warn_once('length_joint', f'joint_states with {lengths[0]} names, '
                           f'{lengths[1]} positions and {lengths[2]} velocities: every joint '
                           f'({", ".join(self.joints)}) holds its last valid state')
            return
        limits = self.limits
        for j in np.flatnonzero(~valid).tolist():
            joint, who = self.joints[j], self._who(j)
            if mapping.present is not None and not mapping.present[j]:
                self.warn_once(('joint', joint), f'joint_states without joint {joint!r} '
                               '(or naming it twice): holding its last valid state')
            elif not (math.isfinite(position[j]) and math.isfinite(velocity[j])):
                self.warn_once(('nan_joint', joint), f'{who}non-finite joint state (position '
                               f'= {position[j]}, velocity = {velocity[j]}): holding the last '
                               'valid one')
            elif not limits.position_min[j] <= position[j] <= limits.position_max[j]:
                self.warn_once(('range_position', joint), f'{who}joint position '
                               f'{position[j]:g} rad outside the joint limits '
                               f'[{limits.position_min[j]:g}, {limits.position_max[j]:g}] rad: '
                               'holding the last valid one')
            else:
                self.warn_once(('range_velocity', joint), f'{who}joint velocity '
                               f'{velocity[j]:g} rad/s beyond velocity_limit = '
                               f'{limits.velocity_limit[j]:g} rad/s: holding the last valid one')

    def spring_torque_in_order(self, key: int, torque: np.ndarray) -> None:
        """A spring torque of every joint in order (an array of N) stamped ``key`` [ns]."""
        if not (self.float_lane and self._spring_torque_one(key, float(torque[0]))):
            self._spring_torque_entries(key, torque, self.in_order)

    def spring_torque(self, key: int, names, torque) -> None:
        """A spring torque message's ``names`` and torques [N*m], stamped ``key`` [ns]."""
        if self.float_lane and len(torque) == 1 and (not names or names == self.joints):
            if self._spring_torque_one(key, float(torque[0])):
                return
        mapping = self.mapping(names)
        torque = _floats(torque)
        if mapping.unknown or mapping.twice:
            self._note_names(mapping, 'spring_torque')
        if len(torque) != mapping.size:
            valid = np.zeros(len(self.joints), dtype=bool)
            self._invalid_torques(valid, self._zeros, mapping, (len(names), len(torque)))
            self.pairing.arrive(self.pairing.torques, (key, self._last_torque.copy(), valid))
            return
        self._spring_torque_entries(key, torque, mapping)

    def _spring_torque_one(self, key: int, t: float) -> bool:
        """One joint's spring torque on floats, if valid (False: the general path)."""
        if abs(t) <= self.limits.one[3]:       # False for NaN and inf
            self.pairing.arrive(self.pairing.torques, (key, t, True))
            return True
        return False

    def _spring_torque_entries(self, key: int, torque: np.ndarray,
                               mapping: NameMapping) -> None:
        """A spring torque message's entries (one per name of ``mapping``)."""
        if mapping.index is not None:
            torque = torque[mapping.index]
        valid = self.limits.torque_valid(torque)
        if mapping.present is not None:
            valid &= mapping.present
        if not valid.all():
            self._invalid_torques(valid, torque, mapping, None)
            torque = np.where(valid, torque, self._last_torque)
        self.pairing.arrive(self.pairing.torques, (key, torque, valid))

    def _invalid_torques(self, valid, torque, mapping, lengths) -> None:
        """As :meth:`_invalid_joint_states`, for a spring torque message."""
        self.invalid_samples += ~valid
        if lengths is not None:
            self.warn_once('length_torque', f'spring_torque with {lengths[0]} names and '
                           f'{lengths[1]} torques: every joint ({", ".join(self.joints)}) '
                           'holds its last valid spring torque')
            return
        for j in np.flatnonzero(~valid).tolist():
            joint, who = self.joints[j], self._who(j)
            if mapping.present is not None and not mapping.present[j]:
                self.warn_once(('torque', joint), f'spring_torque without joint {joint!r} '
                               '(or naming it twice): holding its last valid spring torque')
            elif math.isfinite(torque[j]):
                self.warn_once(('range_torque', joint), f'{who}spring torque {torque[j]:g} '
                               f'N*m beyond torque_sensor_range = '
                               f'{self.limits.torque_range[j]:g} N*m: holding the last valid '
                               'one')
            else:
                self.warn_once(('nan_torque', joint), f'{who}non-finite spring torque '
                               f'({torque[j]}): holding the last valid one')

    def reference(self, key: int, names, position, velocity, torque) -> None:
        """An impedance reference message: ``names``, positions [rad], velocities [rad/s]
        and feed-forward torques [N*m] (the last two may be empty: zero), due at ``key`` [ns]
        (0: at once). The joints it does not name keep theirs."""
        mapping = self.mapping(names)
        position = _floats(position)
        velocity, torque = _floats(velocity), _floats(torque)
        size = mapping.size
        if len(position) != size or len(velocity) not in (0, size) or \
                len(torque) not in (0, size):
            self.invalid_references += 1
            self.warn_once('reference_length', f'impedance reference with {len(position)} '
                           f'positions, {len(velocity)} velocities and {len(torque)} '
                           f'feed-forward torques for {size} joints '
                           f'({list(names) or self.joints}): dropped')
            return
        velocity = velocity if len(velocity) else np.zeros(size)
        torque = torque if len(torque) else np.zeros(size)
        limits = self.limits
        if mapping.index is None:
            # Every joint, in order (the usual message): the limits as they are.
            targets = slice(None)
            keep = (limits.joint_state_valid(position, velocity)
                    & (np.abs(torque) <= limits.torque_range))
        else:
            targets = mapping.targets
            joint = np.maximum(targets, 0)
            keep = ((targets >= 0) & (position >= limits.position_min[joint])
                    & (position <= limits.position_max[joint])
                    & (np.abs(velocity) <= limits.velocity_limit[joint])
                    & (np.abs(torque) <= limits.torque_range[joint]))
        if not keep.all():
            targets = mapping.targets
            self._drop_reference_entries(keep, targets, position, velocity, torque, names)
            if not keep.any():
                return
            targets, position = targets[keep], position[keep]
            velocity, torque = velocity[keep], torque[keep]
        dropped = self.references.add(key, targets, position, velocity, torque)
        if dropped is not None:
            self.invalid_references += 1
            self.warn_once('reference_full', f'more than {MAX_PENDING_REFERENCES} impedance '
                           'references pending: dropped the one due last (position '
                           f'{dropped[3].tolist()} rad)')

    def _drop_reference_entries(self, keep, targets, position, velocity, torque, names) -> None:
        limits = self.limits
        for i in np.flatnonzero(~keep).tolist():
            self.invalid_references += 1
            j = int(targets[i])
            values = (f'(position {position[i]:g} rad, velocity {velocity[i]:g} rad/s, '
                      f'feed-forward {torque[i]:g} N*m)')
            if j < 0:
                name = names[i]
                self.warn_once(('reference_joint', name), f'impedance reference for joint '
                               f'{name!r}, which this controller does not control (or named '
                               f'twice; joints: {self.joints}): dropped')
                continue
            self.joint_invalid_references[j] += 1
            joint = self.joints[j]
            if not all(math.isfinite(v) for v in (position[i], velocity[i], torque[i])):
                kind, problem = 'nan', 'is not finite'
            elif not limits.position_min[j] <= position[i] <= limits.position_max[j]:
                kind, problem = 'position', (f'has a position outside the joint limits '
                                             f'[{limits.position_min[j]:g}, '
                                             f'{limits.position_max[j]:g}] rad')
            elif abs(velocity[i]) > limits.velocity_limit[j]:
                kind, problem = 'velocity', (f'has a velocity beyond velocity_limit = '
                                             f'{limits.velocity_limit[j]:g} rad/s')
            else:
                kind, problem = 'torque', (f'has a feed-forward torque beyond '
                                           f'torque_sensor_range = '
                                           f'{limits.torque_range[j]:g} N*m')
            self.warn_once(('reference_' + kind, joint), f'impedance reference for joint '
                           f'{joint!r} {values} {problem}: dropped')

    # -- pairing --------------------------------------------------------------------------------

    def _pair(self, joint: tuple, torque: tuple) -> None:
        self._tick(joint[0], joint[1], joint[2], torque[1], joint[3] & torque[2])
        # Reaction time: the sample's second half taken from DDS -> its command
        # published (the executor's delivery before the callback is not in it).
        self._reaction_ns[self._reactions % REACTION_WINDOW] = \
            time.perf_counter_ns() - self.received_ns
        self._reactions += 1

    def _joint_alone(self, joint: tuple) -> None:
        self._tick(joint[0], joint[1], joint[2], self._last_torque, joint[3])

    def _torque_alone(self, torque: tuple) -> None:
        self._tick(torque[0], self._last_position, self._last_velocity, torque[1], torque[2])

    def pair_timeout_check(self) -> None:
        """The periodic pair-timeout check (see :meth:`SamplePairing.timeout`)."""
        self.pairing.timeout(self.pair_timeout)

    # -- the tick -----------------------------------------------------------------------------

    def _tick(self, key: int, position: np.ndarray, velocity: np.ndarray,
              torque: np.ndarray, valid: np.ndarray) -> None:
        self.ticked = True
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
            if self.any_fault:
                self._sink.command(self.faulted_zero(), key)
            elif self._last_command is not None:
                self._sink.command(self._last_command, key)
            return
        if (not self.faulted.all() and self._last_tick_key is not None
                and key < self._last_tick_key
                and self._last_tick_key - key < self.sensor_timeout * 1e9):
            # Older than a sample already ticked: the late half of a pair whose newer sample
            # came first (counted as a miss when it was flushed). Stepping the controller with
            # it would run its filters backwards in time, so it is dropped. (Reordering across
            # the two topics happens when the EventsExecutor catches up on a backlog: it takes
            # several messages of one subscription in a row.) A jump back by more than
            # sensor_timeout, or any sample once every joint is in a fault, is a sensor clock
            # that restarted (a new simulator run): new samples.
            return
        self._last_tick_key = key
        now = self._clock()
        if self.any_fault or not valid.all():
            if not self._joint_faults(key, now, position, velocity, torque, valid):
                return
        else:
            self.last_valid_rx.fill(now)
            self._last_valid_key.fill(key)
            # Copied into the own arrays (the float lane writes them in place).
            np.copyto(self._last_position, position)
            np.copyto(self._last_velocity, velocity)
            np.copyto(self._last_torque, torque)
        self.references.take(key)
        theta_ref, omega_ref, tau_ff = self.references.current
        if self._any_prime:
            self._prime(position, torque)
        out = self.bank.step(position, torque, theta_ref, tau_ff=tau_ff)
        current, saturated = out.current, out.saturated
        if self.any_fault:
            current = np.where(self.faulted, 0.0, current)
            saturated = saturated & ~self.faulted
        if not math.isfinite(current.sum()):
            current = self._output_fault(current, position, torque)
            if self.faulted.all():
                self._sink.command(self._zeros, key)
                self._last_command = self._zeros
                return
        self.ticks += 1
        self.saturated_ticks += saturated
        self._sink.command(current, key)
        self._last_command = current
        if self.ticks % self.state_decimation:
            return
        self._sink.state(key, (theta_ref, omega_ref, position, velocity, torque), out,
                         current, saturated, out.dob_enabled)

    def _tick_one(self, key: int, position: float, velocity: float,
                  torque: float) -> bool:
        """The tick of one joint's valid sample on floats: what the general path computes,
        in the same operations. Returns False, having done nothing, for what only the general
        path handles (a fault, a prime, a re-sent or older sample)."""
        last = self._last_tick_key
        if self.any_fault or self._any_prime or (last is not None and key <= last):
            return False
        self._last_tick_key = key
        self.last_valid_rx[0] = self._clock()
        self._last_valid_key[0] = key
        self._last_position[0], self._last_velocity[0], self._last_torque[0] = \
            position, velocity, torque
        references = self.references
        if references.pending and references.pending[0][0] <= key:
            references.take(key)
        theta_ref, omega_ref, tau_ff = references.current_one
        out = self.bank.single.step(position, torque, theta_ref, tau_ff=tau_ff)
        current = out.current
        if not math.isfinite(current):
            self._output_fault(*_arrays(current, position, torque))
            self._sink.command(self._zeros, key)
            self._last_command = self._zeros
            return True
        self.ticks += 1
        self.saturated_ticks[0] += out.saturated
        self._sink.command(current, key)
        self._last_command = current
        if self.ticks % self.state_decimation == 0:
            self._sink.state(key, (theta_ref, omega_ref, position, velocity, torque), out,
                             current, out.saturated, out.dob_enabled)
        return True

    def _joint_faults(self, key, now, position, velocity, torque, valid) -> bool:
        """The tick's per-joint safety when a joint is invalid or in a fault (a rare path).

        Returns False when no joint may be commanded: zero current went out, nothing ticks.
        """
        previous_keys = self._last_valid_key.copy()
        np.copyto(self.last_valid_rx, now, where=valid)
        np.copyto(self._last_valid_key, key, where=valid)
        self._last_position = np.where(valid, position, self._last_position)
        self._last_velocity = np.where(valid, velocity, self._last_velocity)
        self._last_torque = np.where(valid, torque, self._last_torque)
        # Zero current, also when the watchdog has tripped already: only a valid sample
        # resumes control (an invalid one used to clear the fault and re-prime).
        expired = ~valid & (self.faulted | (now - self.last_valid_rx > self.sensor_timeout))
        for j in np.flatnonzero(expired).tolist():
            self.enter_fault(j, 'invalid measurements for longer than sensor_timeout')
        for j in np.flatnonzero(valid & self.faulted).tolist():
            # The sample right after the last one ticked: the sensor stalled (a lockstep
            # simulator held its state, ignoring the zero commands, which matched no step), so
            # the run goes on where it was. Anything else is a new start: primed, no kick.
            stalled = (previous_keys[j] != _NO_KEY
                       and abs(key - int(previous_keys[j]) - self._period_ns) < 1e3)
            self._log.info(f'{self._who(j)}valid measurements again after: '
                           f'{self.faults[j]}; control ' + ('continues' if stalled else 'resumes'))
            self.faulted[j] = False
            self.faults[j] = ''
            self._needs_prime[j] = self._broken[j] or not stalled
            self._broken[j] = False
        self.any_fault = bool(self.faulted.any())
        self._any_prime = bool(self._needs_prime.any())
        if self.faulted.all():
            self._sink.command(self._zeros, key)
            self._last_command = self._zeros
            return False
        return True

    def _prime(self, position: np.ndarray, torque: np.ndarray) -> None:
        # Joints starting afresh: a new controller's state, primed on this sample (no kick).
        chosen = np.flatnonzero(self._needs_prime & ~self.faulted)
        if len(chosen):
            theta_ref, _, tau_ff = self.references.current
            self.bank.reset(chosen)
            self.bank.prime(position, torque, theta_ref, tau_ff, joints=chosen)
            self._needs_prime[chosen] = False
            self._any_prime = bool(self._needs_prime.any())

    def _output_fault(self, current, position, torque) -> np.ndarray:
        # Cannot come from the checked inputs and gains; if it ever does, the filters' state
        # is what broke: zero current, and a fresh, primed controller once valid again.
        bad = ~np.isfinite(current)
        for j in np.flatnonzero(bad).tolist():
            self.output_faults[j] += 1
            self._broken[j] = True
            self.enter_fault(j, f'the control law gave a non-finite current '
                             f'({current[j]}) for position {position[j]:g} rad, spring torque '
                             f'{torque[j]:g} N*m')
        return np.where(bad, 0.0, current)

    def faulted_zero(self) -> np.ndarray:
        """The last command with the joints in a fault at zero."""
        last = self._zeros if self._last_command is None else self._last_command
        return np.where(self.faulted, 0.0, last)

    def enter_fault(self, j: int, reason: str) -> None:
        """Joint ``j`` to zero current for ``reason`` until valid samples return (primed)."""
        if not self.faulted[j]:
            self.timeouts[j] += 1
            self._log.error(f'{self._who(j)}{reason}: sending zero current')
        self.faulted[j] = True
        self.faults[j] = reason
        self._needs_prime[j] = True
        self.any_fault = self._any_prime = True

    def watchdog(self) -> None:
        """The periodic sensor check (every sensor_timeout / 5): a joint without a valid
        sample at two runs in a row goes to zero current."""
        now = self._clock()
        if now - self._watchdog_ran < 0.5 * self.sensor_timeout / 5.0:
            # A run right after the last: a timer keeps its phase, so a run delayed by a
            # long callback (a parameter set's check or reconfigure) is followed at once by
            # the next, with no chance for the control thread to tick in between. Two such
            # looks are one: the stale test needs two runs some period apart.
            return
        self._watchdog_ran = now
        if self.ticked:
            # Samples came since the last run: the executor was free to deliver them.
            self._stale_seen[:] = False
            self.ticked = False
        heard = np.isfinite(self.last_valid_rx)
        if not heard.any():
            return          # nothing heard yet: nothing commanded yet either
        # Stale at two runs in a row, with the executor free to deliver samples in between:
        # a long callback of the node (a parameter change) is not a dead sensor. Period
        # timeout/5 and threshold 0.6 timeout keep the detection within the timeout.
        stale = heard & (now - self.last_valid_rx > 0.6 * self.sensor_timeout)
        tripped = stale & self._stale_seen
        if tripped.any():
            for j in np.flatnonzero(tripped).tolist():
                self.enter_fault(j, f'no valid measurement for {self.sensor_timeout:g} s '
                                 '(sensor_timeout)')
            self._sink.command(self.faulted_zero(), None)
        self._stale_seen = stale

    # -- report -------------------------------------------------------------------------------

    @property
    def counters(self) -> dict:
        """Tick, miss and fault counters, summed over the joints."""
        return {'ticks': self.ticks, 'late_samples': self.pairing.misses,
                'invalid_samples': int(self.invalid_samples.sum()),
                'sensor_timeouts': int(self.timeouts.sum()),
                'invalid_references': self.invalid_references,
                'output_faults': int(self.output_faults.sum()),
                'undecodable_messages': self.undecodable_messages}

    def report(self) -> tuple[str, str, dict, np.ndarray]:
        """What /diagnostics says now, and a new reporting window.

        Returns
        -------
        level : {'ok', 'warn', 'error'}
        message : str
        values : dict
            Name -> value (str or int) of the status's key-value pairs.
        window : ndarray
            The reaction times since the last report [us] (see :func:`reaction_report`).
        """
        now = self._clock()
        rate = (self.ticks - self._ticks_at_report) / max(now - self._report_time, 1e-9)
        self._ticks_at_report, self._report_time = self.ticks, now
        several = len(self.joints) > 1
        faulted = np.flatnonzero(self.faulted).tolist()
        if faulted:
            level = 'error'
            message = ('; '.join(f'{self.joints[j]}: {self.faults[j]}' for j in faulted)
                       if several else self.faults[0])
        elif self.pairing.misses or self.invalid_samples.any() or self.invalid_references:
            level, message = 'warn', 'running; late or invalid samples counted'
        else:
            level, message = 'ok', 'running'
        configs = self.bank.configs

        def each(values):
            return ', '.join(values)
        values = {
            'loop_rate_hz': f'{rate:.1f}', 'ticks': self.ticks,
            'late_samples': self.pairing.misses,
            'invalid_samples': int(self.invalid_samples.sum()),
            'saturated_ticks': int(self.saturated_ticks.sum()),
            'sensor_timeouts': int(self.timeouts.sum()),
            'invalid_references': self.invalid_references,
            'output_faults': int(self.output_faults.sum()),
            'unknown_joint_messages': self.unknown_names,
            'undecodable_messages': self.undecodable_messages,
            'watchdog': 'tripped' if faulted else 'ok',
            # With several joints: the values of all, in the order of `joints`.
            'dob_enabled': each(str(c.dob_enabled).lower() for c in configs),
            'Kpi': each(f'{c.Kpi:g}' for c in configs),
            'Kdi': each(f'{c.Kdi:g}' for c in configs),
        }
        if several:
            for j, (joint, config) in enumerate(zip(self.joints, configs)):
                values.update({
                    f'{joint}.watchdog': 'tripped' if self.faulted[j] else 'ok',
                    f'{joint}.fault': self.faults[j] or '-',
                    f'{joint}.invalid_samples': int(self.invalid_samples[j]),
                    f'{joint}.invalid_references': int(self.joint_invalid_references[j]),
                    f'{joint}.saturated_ticks': int(self.saturated_ticks[j]),
                    f'{joint}.sensor_timeouts': int(self.timeouts[j]),
                    f'{joint}.output_faults': int(self.output_faults[j]),
                    f'{joint}.dob_enabled': str(config.dob_enabled).lower(),
                    f'{joint}.Kpi': f'{config.Kpi:g}', f'{joint}.Kdi': f'{config.Kdi:g}'})
        # The reaction times since the last report [us], then a new window.
        window = self._reaction_ns[:min(self._reactions, REACTION_WINDOW)] / 1000.0
        self._reactions = 0
        return level, message, values, window


def reaction_report(window) -> dict:
    """Percentiles [us] of a window of reaction times [us] ('-' for an empty one), and how
    many samples it holds (ticks of a paired sample; a flushed half has no reaction)."""
    if len(window) == 0:
        return {**{f'reaction_time_{name}_us': '-' for name in ('p50', 'p99', 'p999', 'max')},
                'reaction_time_samples': 0}
    p50, p99, p999 = np.percentile(window, (50.0, 99.0, 99.9))
    return {'reaction_time_p50_us': f'{p50:.1f}', 'reaction_time_p99_us': f'{p99:.1f}',
            'reaction_time_p999_us': f'{p999:.1f}', 'reaction_time_max_us': f'{window.max():.1f}',
            'reaction_time_samples': len(window)}
