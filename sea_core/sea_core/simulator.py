"""The simulator's side of the stack without ROS: its parameters, its actuators, its amplifiers.

What ``sea_plant_sim_node`` runs, apart from messages and topics (the node converts and
wires, as ``control_toolbox``'s ``PidROS`` does around ``Pid``):

- :data:`SIMULATOR_TABLE` (node-wide rows, :func:`simulator_table` with the thread's rows
  where the node declares them) and :data:`JOINT_TABLES` (each joint's physics): every
  default of the simulator, written once, read by the node, the offline player and the tools;
- :func:`actuator_bank_from_mapping`: the simulated joints from a flat parameter mapping (as
  :func:`~sea_core.params.controller_from_mapping` builds the controller's config);
- :class:`AmplifierFailSafe`: what each joint's motor drive does with a command stream (a
  fault zeroes the joint, a lost stream trips its watchdog), and :class:`CommandMap`, where
  each joint's entry is in a command;
- :class:`LockstepSchedule`: when a lockstep step is due (an answer, a pace, a timeout), and
  :func:`start_readers`: the readers each published topic needs before the first step.

Times passed in are monotonic wall-clock seconds (``time.monotonic()``): the amplifiers'
watchdog and the lockstep deadlines run on the wall clock in both time modes.
"""

from __future__ import annotations

import re
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .actuator import (ACTUATOR_TABLE, ENVIRONMENT_TABLE, environment_from_mapping,
                       nonidealities_from_mapping)
from .actuator_bank import ActuatorBank, joint_seeds
from .params import (PLANT_TABLE, ChoiceSpec, ParameterSpec, SeaParameterError,
                     joint_mappings, joint_prefixes, joints_spec, match_names,
                     plant_from_mapping)

__all__ = [
    'JOINTS',
    'JOINT_TABLES',
    'SIMULATOR_TABLE',
    'SIMULATOR_DEFAULTS',
    'FAULT_KINDS',
    'simulator_table',
    'actuator_bank_from_mapping',
    'CommandMap',
    'AmplifierFailSafe',
    'LockstepSchedule',
    'START_TOPICS',
    'start_readers',
    'readers_missing',
]

#: The simulated joints: the first row the node reads (it names every per-joint parameter).
JOINTS = joints_spec(
    'the simulated joints, in the order of joint_states; one joint has the plain plant.*, '
    'nonideal.*, environment.* parameters, each of several its own (knee.plant.k for the '
    'joint knee)')

#: Each joint's physics, as ``<prefix><row>`` (one joint) or ``<joint>.<prefix><row>``.
JOINT_TABLES = ((PLANT_TABLE, 'plant.'), (ACTUATOR_TABLE, 'nonideal.'),
                (ENVIRONMENT_TABLE, 'environment.'))

#: Node-wide rows before the control thread's (the node puts its REALTIME_TABLE there).
_PLUMBING = (
    JOINTS,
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
                  read_only=True, description='lockstep: start once this many reliable '
                  'subscribers are matched on joint_states (the controller, plus a recorder or a '
                  'test that must see step 0; a best-effort live view does not count)'),
    ParameterSpec('wait_for_recorders', int, default=0, unit='-', low=0, high=100,
                  read_only=True, description='start also once this many reliable readers '
                  'of every topic it publishes each step (recorders) are matched: spring_torque the '
                  'controller and them, external_torque, ground_truth and /clock them, '
                  'joint_states at least the controller and them; so that they have every '
                  'step; > 0 holds a realtime run\'s first step for them too'),
    ParameterSpec('command_watchdog', float, default=0.05, unit='s', low=0.0, high=10.0,
                  description='amplifier watchdog: no valid command for a joint for this long '
                  '(wall clock) and its amplifier applies zero current until the next one, in '
                  'both time modes (0: off)'),
    ParameterSpec('real_time_factor', float, default=1.0, unit='-', low=0.0, high=1000.0,
                  description='lockstep: r > 0 never lets sim time run ahead of r times the '
                  'wall time (1, the default: real time, as Gazebo does, so that a pair run by '
                  'hand leaves the CPU to ros2 param and ros2 topic); 0 steps as fast as the '
                  'controller answers (experiments, the study and the bench ask for it)'),
    ParameterSpec('monitor_decimation', int, default=1, unit='-', low=1, high=100000,
                  description='publish external_torque, ground_truth and /clock every this many '
                  'steps (1: every step, as experiments record; joint_states and spring_torque '
                  'always go every step)'),
)

#: Node-wide rows after the control thread's.
_RUN = (
    ParameterSpec('duration', float, default=0.0, unit='s', low=0.0, high=1.0e6, read_only=True,
                  description='simulated time after which the node ends by itself; 0 runs until '
                  'stopped'),
    ParameterSpec('diagnostics_period', float, default=1.0, unit='s', low=0.05, high=60.0,
                  read_only=True, description='period of the /diagnostics status'),
)


def simulator_table(thread_rows: Sequence[ParameterSpec] = ()) -> tuple[ParameterSpec, ...]:
    """The simulator's node-wide rows, ``thread_rows`` (the control thread's priority and
    core, which the ROS side defines) in their place among them: the node's and the README's
    order."""
    return (*_PLUMBING, *thread_rows, *_RUN)


#: The simulator's node-wide rows without the thread's (those are the node's own).
SIMULATOR_TABLE = simulator_table()
#: Their defaults by name (``SIMULATOR_DEFAULTS['substeps']``): what a run without a
#: parameter file gets, for whoever reads a simulator's parameters without the node.
SIMULATOR_DEFAULTS = {spec.name: spec.default for spec in SIMULATOR_TABLE}

#: A group name in a message of sea_core (``plant.k``), to be given the joint's prefix.
_GROUP = re.compile(r'(?<![\w.])(?:plant|nonideal|environment)\.(?=\w)')


def _for_joint(error: Exception | str, prefix: str) -> str:
    """``error``'s message with its parameters named as the joint's (``knee.plant.k``)."""
    text = str(error)
    if not prefix:
        return text
    named = _GROUP.sub(lambda match: prefix + match.group(0), text)
    return named if named != text else f'{prefix[:-1]}: {text}'


def actuator_bank_from_mapping(values: Mapping[str, Any],
                               period: float | None = None) -> ActuatorBank:
    """The simulated joints from a simulator's flat parameters, as the node builds them.

    Parameters
    ----------
    values : mapping
        Flat parameters of ``sea_plant_sim_node`` (a parameter file's section, flattened):
        ``joints``, ``rate_hz``, ``substeps``, ``seed`` (each its :data:`SIMULATOR_TABLE`
        default when absent) and each joint's ``[<joint>.]plant.*``, ``nonideal.*``,
        ``environment.*``; other names are ignored.
    period : float > 0, optional
        Step period [s]; default ``1 / rate_hz``.

    Returns
    -------
    ActuatorBank
        One joint per name of ``joints``, seeded by :func:`~sea_core.actuator_bank.joint_seeds`
        of ``seed`` (one joint: its SimulatedActuator steps, ``bank.single``).

    Raises
    ------
    SeaParameterError
        If a value is refused; the message names the joint's parameter (``knee.plant.k``).
    """
    def node_wide(name):
        spec = next(spec for spec in SIMULATOR_TABLE if spec.name == name)
        return spec.validate(values.get(name, spec.default))

    joints = node_wide('joints')
    if period is None:
        period = 1.0 / node_wide('rate_hz')
    per_joint = [prefix + spec.name for table, prefix in JOINT_TABLES for spec in table]
    prefixes = joint_prefixes(joints)
    plants, nonideals, environments = [], [], []
    for prefix, mapping in zip(prefixes, joint_mappings(values, joints, per_joint)):
        try:
            plants.append(plant_from_mapping(mapping))
            nonideals.append(nonidealities_from_mapping(mapping))
            environments.append(environment_from_mapping(mapping))
        except SeaParameterError as error:
            raise SeaParameterError(_for_joint(error, prefix)) from None
    try:
        return ActuatorBank(plants, period, node_wide('substeps'), nonideals, environments,
                            joint_seeds(node_wide('seed'), len(joints)))
    except SeaParameterError as error:
        # 'joint 2: nonideal.... ' from the bank: named by the joint's parameters instead.
        match = re.match(r'joint (\d+): ', str(error))
        if match is None:
            raise
        rest = str(error)[match.end():]
        raise SeaParameterError(_for_joint(rest, prefixes[int(match.group(1))])) from None


#: Kinds of amplifier faults (the keys of /diagnostics' amplifier_faults_<kind>), described.
FAULT_KINDS = {'value': 'current not finite',
               'missing': 'joint not in the command',
               'unknown': 'name not a joint of this simulator',
               'duplicate': 'joint named more than once',
               'length': 'name and current of different lengths'}


def _joint_list(joints, mask) -> str:
    chosen = [joints[j] for j in np.flatnonzero(mask)]
    text = ', '.join(repr(name) for name in chosen[:5])
    return ('joint ' if len(chosen) == 1 else 'joints ') + text + \
        (f' and {len(chosen) - 5} more' if len(chosen) > 5 else '')


class CommandMap:
    """Where each joint's entry is in a command, cached per distinct (names, length).

    Parameters
    ----------
    joints : sequence of str
        The simulator's joints, in order.

    Notes
    -----
    ``plan(names, length)`` returns ``(entry, faults)``: ``entry`` (N,) int, the index of
    each joint's current in the message or -1 (no valid entry), or None when the message is
    the joints in order, one entry each; ``faults`` None or ``{kind: (count, detail)}`` of
    the structural faults (missing, unknown, duplicate, length; see :data:`FAULT_KINDS`).
    An empty ``names`` means the joints in order.
    """

    #: Distinct name tuples kept; past it the cache starts again (a fuzzer's random names).
    LIMIT = 256

    def __init__(self, joints: Sequence[str]):
        self._joints = tuple(joints)
        self._cache: dict = {}

    def plan(self, names: Sequence[str], length: int):
        """``(entry, faults)`` of a command naming ``names`` with ``length`` currents."""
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


def _no_log(level: str, text: str) -> None:
    """The default ``log`` of AmplifierFailSafe: nothing said."""


class AmplifierFailSafe:
    """The motor drives of the simulated joints: what each applies for a command stream.

    A real servo drive limits its current command at its peak current and goes on (the
    simulated amplifier does that: :meth:`SimulatedActuator.step
    <sea_core.actuator.SimulatedActuator.step>` saturates at ``amplifier_current_limit``),
    but trips to zero torque, with a fault, on a command it cannot use and on a lost command
    stream. Here, each joint on its own: a joint whose entry is not finite, that the command
    does not name, names more than once, or has no current for (``current`` shorter than the
    names) applies zero current for that command, counted per joint and per kind
    (:data:`FAULT_KINDS`) and logged once per kind; an unknown name or a surplus entry is
    counted and logged too (it has no joint to zero). The other joints follow the command. A
    joint with no valid command for ``watchdog`` seconds (a dead controller) applies zero
    current until a valid one comes. An entry beyond its joint's limit is valid (it keeps
    the stream alive) and is applied at the limit: counted as a saturation, logged once.

    Parameters
    ----------
    joints : sequence of str, length N
        The joints' names, in order.
    limits : array_like, shape (N,)
        Each joint's ``nonideal.amplifier_current_limit`` [A].
    watchdog : float >= 0
        Watchdog time [s] (0: off); the attribute may be changed between commands.
    log : callable, optional
        ``log(level, text)`` with level ``'info'``, ``'warning'`` or ``'error'``: what the
        drives report (a trip, a first fault of a kind, a joint back).
    float_lane : bool, optional
        One joint: check its usual command on floats and return a float (default). False
        sends every command the array path, the reference the lane is tested against.

    Attributes
    ----------
    faults : int
        Joint-commands zeroed by a fault, all joints.
    joint_faults : ndarray of int, shape (N,)
        The same per joint.
    fault_kinds : dict
        Count per kind of :data:`FAULT_KINDS`.
    saturations : int
        Joint-commands beyond their limit (applied at the limit).
    watchdog_trips : int
        Times a joint's watchdog tripped.
    tripped : ndarray of bool, shape (N,)
        Joints whose watchdog holds zero current now.
    any_tripped : bool
        ``tripped.any()``.
    """

    def __init__(self, joints: Sequence[str], limits, watchdog: float,
                 log: Callable[[str, str], None] = _no_log, float_lane: bool = True):
        self.joints = tuple(joints)
        n = len(self.joints)
        self.limits = np.array(limits, dtype=float).reshape(n)
        self.watchdog = float(watchdog)
        self._log = log
        self._prefixes = joint_prefixes(self.joints)
        self._map = CommandMap(self.joints)
        # One joint: its usual command is checked on floats (the node's lane, ~6 us a step).
        self._one = self.joints[0] if n == 1 and float_lane else None
        self._one_limit = float(self.limits[0])
        # Monotonic time [s] of each joint's last valid command (nan: none yet).
        self._last_valid = np.full(n, np.nan)
        self._any_valid = False
        self.faults = 0
        self.joint_faults = np.zeros(n, dtype=np.int64)
        self.fault_kinds = dict.fromkeys(FAULT_KINDS, 0)
        self.saturations = 0
        self.watchdog_trips = 0
        self.tripped = np.zeros(n, dtype=bool)
        self.any_tripped = False

    def command(self, names: Sequence[str], current: Sequence[float], now: float,
                in_order: bool = False) -> np.ndarray | float:
        """The currents the amplifiers are commanded for one command [A], one per joint.

        Parameters
        ----------
        names : sequence of str
            The command's ``name[]`` (empty: the joints in order).
        current : sequence of float
            Its ``current[]`` [A].
        now : float
            Monotonic time of the command [s] (the watchdog's clock).
        in_order : bool
            Known to name every joint in order, one current each (skips the name match).

        Returns
        -------
        float or ndarray, shape (N,)
            The command, zero for a joint whose entry is faulty; an entry beyond the limit
            is passed on (the amplifier saturates it). One joint's usual command (its one
            current, finite and within the limit) gives a float, the general path an array.
        """
        if self._one is not None and not self.any_tripped:
            # The joint by name or unnamed, one current, within the limit (NaN is not):
            # valid as the general path would find it; anything else goes that way.
            if len(current) == 1 and (not names or (len(names) == 1 and names[0] == self._one)):
                value = float(current[0])
                if abs(value) <= self._one_limit:
                    self._last_valid[0] = now
                    self._any_valid = True
                    return value
        # A message read in place names the joints in order.
        entry, faults = (None, None) if in_order else self._map.plan(names, len(current))
        currents = np.array(current, dtype=float)
        if entry is None:
            values = currents               # every joint in order, one entry each
        else:
            values = np.where(entry >= 0, np.take(currents, entry, mode='clip')
                              if currents.size else np.nan, np.nan)
        valid = np.isfinite(values)
        over = valid & (np.abs(values) > self.limits)
        if over.any():
            self._saturated(over, values)
        if faults is None and valid.all():
            self._last_valid[:] = now
            if self.any_tripped:
                self._untrip(valid)
            self._any_valid = True
            return values
        self._last_valid[valid] = now
        self._any_valid = self._any_valid or bool(valid.any())
        if self.any_tripped:
            self._untrip(valid)
        zeroed = ~valid
        self.joint_faults += zeroed
        self.faults += int(zeroed.sum())
        kinds = dict(faults or {})
        value_faults = zeroed & (entry >= 0) if entry is not None else zeroed
        if value_faults.any():
            joint = int(np.flatnonzero(value_faults)[0])
            kinds['value'] = (int(value_faults.sum()), f'joint {self.joints[joint]!r}: current '
                              f'{values[joint]} A is not finite')
        for kind, (count, detail) in kinds.items():
            if self.fault_kinds[kind] == 0:
                self._log('warning', f'amplifier fault ({FAULT_KINDS[kind]}): {detail}: zero '
                          'current for the joint(s) concerned, the others follow (reported '
                          'once per kind; counted in /diagnostics)')
            self.fault_kinds[kind] += count
        return np.where(valid, values, 0.0)

    def _saturated(self, over: np.ndarray, values: np.ndarray) -> None:
        if not self.saturations:
            joint = int(np.flatnonzero(over)[0])
            self._log('warning', f'amplifier at its current limit: joint {self.joints[joint]!r}: '
                      f'current {values[joint]:g} A is beyond {self._prefixes[joint]}nonideal.'
                      f'amplifier_current_limit = {self.limits[joint]:g} A: applied at the limit '
                      '(reported once; counted in /diagnostics)')
        self.saturations += int(over.sum())

    def _untrip(self, valid: np.ndarray) -> None:
        back = self.tripped & valid
        if back.any():
            self.tripped &= ~valid
            self.any_tripped = bool(self.tripped.any())
            self._log('info', f'valid commands again for {_joint_list(self.joints, back)}: the '
                      'amplifier follows them')

    def check_watchdog(self, current, now: float):
        """``current`` [A] with zero for each joint whose last valid command is more than
        ``watchdog`` seconds before ``now`` (tripping it); unchanged while none is tripped."""
        if self.watchdog <= 0.0 or not self._any_valid:
            return current
        stale = now - self._last_valid > self.watchdog
        tripping = stale & ~self.tripped    # (nan: never valid, never stale)
        if tripping.any():
            self.tripped |= tripping
            self.any_tripped = True
            self.watchdog_trips += int(tripping.sum())
            self._log('error', f'no valid command for {self.watchdog:g} s (command_watchdog) '
                      f'for {_joint_list(self.joints, tripping)}: zero current')
        if self.any_tripped:
            return np.where(self.tripped, 0.0, current)
        return current


#: The topics the simulator publishes each step, as :func:`start_readers` names them.
START_TOPICS = ('joint_states', 'spring_torque', 'external_torque', 'ground_truth', 'clock')


def start_readers(wait_for_subscribers: int, wait_for_recorders: int,
                  lockstep: bool) -> dict[str, int]:
    """The matched subscribers each topic the simulator publishes needs before its first step.

    A reliable, volatile publisher keeps nothing for a reader that matches later, so a reader
    that must have every step (a recorder) has to be matched on each topic before step 0, not
    on joint_states alone: a recorder's readers are announced one by one, and on a busy
    machine a topic's reader matched after the start missed its first steps.

    Parameters
    ----------
    wait_for_subscribers : int >= 1
        Matched readers of joint_states (the controller, and whoever must see step 0).
    wait_for_recorders : int >= 0
        Readers of every topic (recorders), besides the controller's two topics.
    lockstep : bool
        Lockstep (the simulator publishes /clock, and always waits for the controller);
        realtime waits only when ``wait_for_recorders`` > 0.

    Returns
    -------
    dict
        ``{topic: count}`` over :data:`START_TOPICS` (``clock`` in lockstep only); empty when
        the realtime simulator does not wait.
    """
    recorders = int(wait_for_recorders)
    if recorders < 0 or wait_for_subscribers < 1:
        raise SeaParameterError(f'wait_for_subscribers = {wait_for_subscribers} must be >= 1 '
                                f'and wait_for_recorders = {wait_for_recorders} >= 0')
    if not lockstep and recorders == 0:
        return {}
    needed = {'joint_states': max(int(wait_for_subscribers), 1 + recorders),
              'spring_torque': 1 + recorders,      # the controller's other input
              'external_torque': recorders, 'ground_truth': recorders}
    if lockstep:
        needed['clock'] = recorders
    return needed


def readers_missing(needed: Mapping[str, int], matched: Mapping[str, int]) -> dict[str, tuple]:
    """``{topic: (matched, needed)}`` of the topics with fewer matched readers than needed."""
    return {topic: (matched.get(topic, 0), count) for topic, count in needed.items()
            if matched.get(topic, 0) < count}


class LockstepSchedule:
    """When the lockstep simulator takes its next step.

    The simulator publishes a step and waits for the command stamped with its time. Until
    a first answer it re-sends step 0 every ``start_retry`` (waiting for a controller);
    afterwards an answer takes the next step at once, or, with ``real_time_factor`` r > 0,
    holds it until sim time is no more than r times the wall time since the pace began; no
    answer within ``command_timeout`` lets the step go on with the last command (late).

    Parameters
    ----------
    period : float > 0
        Step period [s] (sim time).
    command_timeout, start_retry : float > 0
        [s] of wall time.
    real_time_factor : float >= 0
        0: as fast as the answers come.

    Attributes
    ----------
    answered : bool
        A step was answered (the run has begun).
    deadline : float
        Monotonic time [s] the awaited step times out.
    held : float or None
        Monotonic time [s] an answered step is held until (None: none held).
    """

    def __init__(self, period: float, command_timeout: float, start_retry: float,
                 real_time_factor: float = 0.0):
        self.period = float(period)
        self.command_timeout = float(command_timeout)
        self.start_retry = float(start_retry)
        self.real_time_factor = float(real_time_factor)
        self.answered = False
        self.deadline = 0.0
        self.held = None
        self._retry_at = 0.0
        self._pace_origin = None       # wall time [s] of sim t = 0 under the present factor

    def paced_time(self, step_index: int, now: float) -> float | None:
        """Monotonic time [s] the step after ``step_index`` is due by ``real_time_factor``
        (None: 0, as fast as it goes). Paced from the first step taken under the factor."""
        if self.real_time_factor <= 0.0:
            return None
        step_time = self.period / self.real_time_factor
        if self._pace_origin is None:
            self._pace_origin = now - step_index * step_time
        return self._pace_origin + (step_index + 1) * step_time

    def set_real_time_factor(self, factor: float, step_index: int, now: float) -> None:
        """A new factor: paced from the present step on, with no catch-up."""
        if factor == self.real_time_factor:
            return
        self.real_time_factor = float(factor)
        self._pace_origin = None
        if self.held is not None:
            self.held = self.paced_time(step_index, now) or now

    def answer(self, step_index: int, now: float) -> bool:
        """The awaited step was answered at ``now``: True to take the next step now (then
        call :meth:`taken`), False when it is held until due (:meth:`due` says when)."""
        self.answered = True
        due = self.paced_time(step_index, now)
        if due is not None and due > now:
            self.held = due
            return False
        return True

    def taken(self, now: float) -> None:
        """A step was taken and published at ``now``: its answer is awaited from then."""
        self.deadline = now + self.command_timeout

    def due(self, now: float) -> tuple[str | None, float]:
        """What is due at ``now``, and when to look again [s].

        Returns
        -------
        action : {'retry', 'held', 'late', None}
            ``'retry'``: re-send step 0 (if a controller is there); ``'held'``: take the held
            step; ``'late'``: no answer in time, take the step with the last command
            (counted); None: nothing yet.
        wake_at : float
            Monotonic time [s] of the next look.
        """
        if not self.answered:
            if now >= self._retry_at:
                self._retry_at = now + self.start_retry
                return 'retry', self._retry_at
            return None, self._retry_at
        if self.held is not None:
            if now < self.held:
                return None, self.held
            self.held = None
            self.deadline = now + self.command_timeout
            return 'held', self.deadline
        if now < self.deadline:
            return None, self.deadline
        # No command within command_timeout: go on with the last one, counted. The next
        # deadline counts from this one, so with a dead controller the steps come at
        # 1/command_timeout on average; after a stall at most twice as fast.
        self.deadline = max(self.deadline + self.command_timeout,
                            now + 0.5 * self.command_timeout)
        return 'late', self.deadline
