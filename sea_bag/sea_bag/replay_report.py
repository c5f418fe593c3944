"""What ``sea_bag replay`` compares and schedules, free of ROS: numbers in, numbers out.

- :func:`schedule_changes`: the tick at which each recorded parameter change took effect.
  ``/parameter_events`` gives the new values and a log time (the recorder's sim time when it
  received the event, a tick or so after the change); the gains and the DOB switch are in
  every recorded ``controller_state`` (``kpi``, ``kdi``, ``dob_enabled``), so a change of
  those is placed at the tick where the recorded state shows it. A change the state cannot
  show (``Kpt``, a filter cutoff) is placed at its log time, shifted as the confirmed ones
  were, and marked unconfirmed.
- :func:`schedule_references`: the tick before which each recorded reference goes. One
  published ahead (stamped with the time it applies from) before the first; one due on
  arrival (stamp 0, or late) where the recorded ``controller_state`` shows its position in
  force, near its log time (else at its log time).
- :class:`Series` and :func:`compare`: a signal of the recorded and of the replayed run,
  compared bit for bit tick by tick (the float64 bit patterns: ``-0.0`` differs from
  ``0.0``, a NaN equals the same NaN).
- :class:`OfflineController` and :func:`resolve_unconfirmed`: the tick of a change the state
  cannot show, found by feeding the recorded inputs through sea_core's
  :class:`~sea_core.supervisor.ControlSupervisor` (the node's logic, without ROS) with the
  change at each tick near its log time: the tick whose commands are the recorded ones, bit
  for bit, is the one it took effect at.
- :func:`verdict`, :func:`report_dict`, :func:`report_markdown`: the one-line verdict and
  the report files.

Ticks count the samples fed to the controller, from 0; stamps are the samples' [ns].
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ['SIGNALS', 'STATE_FIELDS', 'OPEN_LOOP', 'Series', 'SignalDiff', 'ScheduledChange',
           'series_from_columns', 'schedule_changes', 'compare', 'verdict', 'report_dict',
           'report_markdown', 'TickInputs', 'OfflineController', 'resolve_unconfirmed',
           'schedule_references']

#: The signals compared: the command, then two of the controller state's.
SIGNALS = ('current_command', 'torque_command', 'disturbance_estimate')
#: Parameters every recorded controller_state shows, and its field for each.
STATE_FIELDS = {'Kpi': 'kpi', 'Kdi': 'kdi', 'dob_enabled': 'dob_enabled'}
#: Ticks before the first tick the offline run leaves the recording tried for a change.
_BEFORE_DIVERGED = 8
#: What the verdict says of any difference: the replay cannot close the loop.
OPEN_LOOP = 'open-loop replay: the plant did not answer these commands'
#: Ticks around a log time searched for the tick a change took effect at (0.5 s at 5 kHz:
#: a recorder on a loaded machine logged a reference 40 ms after the controller took it).
SEARCH_TICKS = 2500


@dataclass
class Series:
    """One signal of every joint, a row per tick.

    Attributes
    ----------
    stamps : ndarray of int64, shape (n,)
        The ticks' stamps [ns], increasing, unique.
    values : ndarray of float64, shape (n, joints)
        The signal (SI units: [A], [N*m]).
    joints : tuple of str
        The joint of each column.
    """

    stamps: np.ndarray
    values: np.ndarray
    joints: tuple[str, ...]


def series_from_columns(stamps, values, joints: Sequence[str]) -> Series:
    """A :class:`Series` of messages as read (in arrival order, stamps maybe repeated).

    A stamp that comes more than once (a re-sent sample answered again, or the node's last
    zero command) keeps its first message: the one the tick sent.

    Parameters
    ----------
    stamps : array_like of int, shape (n,)
        Each message's stamp [ns].
    values : array_like of float, shape (n, joints) or (n,)
        Each message's signal per joint.
    joints : sequence of str
    """
    stamps = np.asarray(stamps, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64).reshape(len(stamps), -1)
    unique, first = np.unique(stamps, return_index=True)
    return Series(unique, values[first], tuple(joints))


@dataclass
class SignalDiff:
    """How one joint's signal of the replay differs from the recording.

    Attributes
    ----------
    joint, signal : str
    ticks : int
        Ticks compared (stamps in both runs).
    differing : int
        Ticks whose values differ in any bit.
    first_tick, first_stamp : int or None
        The first differing tick (index among the samples fed) and its stamp [ns].
    first_recorded, first_replayed : float or None
        The two values there.
    max_abs : float
        Largest absolute difference (0 when none; inf when one side is not finite).
    max_tick, max_stamp : int or None
        Where it is.
    missing : int
        Recorded ticks the replay has no value for, and the other way round.
    """

    joint: str
    signal: str
    ticks: int
    differing: int
    first_tick: int | None = None
    first_stamp: int | None = None
    first_recorded: float | None = None
    first_replayed: float | None = None
    max_abs: float = 0.0
    max_tick: int | None = None
    max_stamp: int | None = None
    missing: int = 0

    @property
    def identical(self) -> bool:
        return self.differing == 0 and self.missing == 0

    def as_dict(self) -> dict[str, Any]:
        def number(value):
            return None if value is None else (value if math.isfinite(value) else str(value))
        return {'joint': self.joint, 'signal': self.signal, 'ticks': self.ticks,
                'differing_ticks': self.differing, 'missing_ticks': self.missing,
                'first_tick': self.first_tick,
                'first_time_s': None if self.first_stamp is None else self.first_stamp * 1e-9,
                'first_recorded': number(self.first_recorded),
                'first_replayed': number(self.first_replayed),
                'max_abs_difference': number(self.max_abs), 'max_tick': self.max_tick,
                'max_time_s': None if self.max_stamp is None else self.max_stamp * 1e-9}


def compare(recorded: Series, replayed: Series, signal: str,
            ticks: np.ndarray) -> list[SignalDiff]:
    """Each joint's :class:`SignalDiff` of ``signal``.

    Parameters
    ----------
    recorded, replayed : Series
        The joints of ``replayed`` are looked up in ``recorded`` by name.
    signal : str
        Its name, for the report.
    ticks : ndarray of int64, shape (samples,)
        The stamps of the samples fed [ns], increasing: a stamp's tick is its index here.

    Raises
    ------
    ValueError
        If a joint of ``replayed`` is not in ``recorded``.
    """
    common, in_recorded, in_replayed = np.intersect1d(recorded.stamps, replayed.stamps,
                                                      assume_unique=True, return_indices=True)
    fed = np.isin(recorded.stamps, ticks)
    missing = int(np.count_nonzero(fed)) - common.size + (replayed.stamps.size - common.size)
    diffs = []
    for column, joint in enumerate(replayed.joints):
        if joint not in recorded.joints:
            raise ValueError(f'joint {joint!r} of the replay is not in the recording (joints: '
                             f'{", ".join(recorded.joints)})')
        a = recorded.values[in_recorded, recorded.joints.index(joint)]
        b = replayed.values[in_replayed, column]
        differ = a.view(np.uint64) != b.view(np.uint64)
        diff = SignalDiff(joint, signal, int(common.size), int(np.count_nonzero(differ)),
                          missing=missing)
        if diff.differing:
            first = int(np.argmax(differ))
            diff.first_stamp = int(common[first])
            diff.first_tick = int(np.searchsorted(ticks, diff.first_stamp))
            diff.first_recorded, diff.first_replayed = float(a[first]), float(b[first])
            with np.errstate(invalid='ignore'):
                gap = np.abs(a - b)
            # Where one side is not finite (and the other differs) the gap is unbounded.
            gap = np.where(differ & ~np.isfinite(gap), np.inf, np.where(differ, gap, 0.0))
            where = int(np.argmax(gap))
            diff.max_abs = float(gap[where])
            diff.max_stamp = int(common[where])
            diff.max_tick = int(np.searchsorted(ticks, diff.max_stamp))
        diffs.append(diff)
    return diffs


@dataclass
class ScheduledChange:
    """A recorded parameter change and the tick the replay applies it before.

    Attributes
    ----------
    values : dict
        Parameter name (as the node has it: ``Kpi``, ``knee.Kpi``) to the new value.
    log_time : int
        The event's log time [ns].
    tick : int
        Index of the first sample that ran with the new values.
    confirmed : bool
        The recorded controller_state shows the change at ``tick``.
    how : str
        One line on how the tick was found.
    applied : bool
        False for a change the recorded commands show never took effect (an event of
        another node of the same name: another run on the same ROS domain); the replay
        leaves it out.
    """

    values: dict[str, Any]
    log_time: int
    tick: int
    confirmed: bool
    how: str
    applied: bool = True

    def as_dict(self, ticks: np.ndarray) -> dict[str, Any]:
        stamp = int(ticks[self.tick]) if self.tick < len(ticks) else None
        return {'values': dict(self.values), 'log_time_s': self.log_time * 1e-9,
                'tick': self.tick, 'time_s': None if stamp is None else stamp * 1e-9,
                'confirmed': self.confirmed, 'applied': self.applied, 'how': self.how}


def _shown(name: str, joints: Sequence[str]) -> tuple[str, str] | None:
    """(joint, state field) of a parameter the controller state shows; None for others."""
    if len(joints) == 1:
        return (joints[0], STATE_FIELDS[name]) if name in STATE_FIELDS else None
    joint, _, plain = name.partition('.')
    if joint in joints and plain in STATE_FIELDS:
        return joint, STATE_FIELDS[plain]
    return None


def _shown_at(stamps: np.ndarray, values: np.ndarray, value, around: int) -> int | None:
    """Index (into ``stamps``) of the switch to ``value`` nearest ``around``, within
    SEARCH_TICKS; None when there is none."""
    low = max(around - SEARCH_TICKS, 1)
    high = min(around + SEARCH_TICKS, len(values))
    if high <= low:
        return None
    window = values[low - 1:high]
    target = np.float64(float(value))
    hits = np.flatnonzero((window[1:] == target) & (window[:-1] != target)) + low
    if not hits.size:
        return None
    return int(hits[np.argmin(np.abs(hits - around))])


def schedule_changes(ticks: np.ndarray, changes: Sequence[tuple[int, Mapping[str, Any]]],
                     state: Mapping[str, Mapping[str, np.ndarray]],
                     joints: Sequence[str]) -> list[ScheduledChange]:
    """The tick of each recorded parameter change (see the module docstring).

    Parameters
    ----------
    ticks : ndarray of int64, shape (samples,)
        The samples' stamps [ns], increasing.
    changes : sequence of (int, mapping)
        The controller's ``/parameter_events`` changes: log time [ns] and the new values,
        in time order.
    state : mapping
        Per joint, the recorded controller_state: ``time`` (stamps [ns], increasing) and
        ``kpi``, ``kdi``, ``dob_enabled`` (as floats), one entry per tick.
    joints : sequence of str
        The controller's joints (the parameter names' prefixes when several).

    Returns
    -------
    list of ScheduledChange
        In the order of ``changes``; ticks never decrease along it.
    """
    scheduled: list[ScheduledChange] = []
    offsets = []
    for log_time, values in changes:
        estimate = int(np.searchsorted(ticks, log_time))
        found, how = [], []
        for name, value in values.items():
            shown = _shown(name, joints)
            if shown is None or shown[0] not in state:
                continue
            joint, state_field = shown
            series = state[joint]
            at = int(np.searchsorted(series['time'], log_time))
            index = _shown_at(series['time'], np.asarray(series[state_field], dtype=float),
                              value, at)
            if index is None:
                how.append(f'{name} = {value!r} not seen switching in controller_state')
                continue
            found.append(int(np.searchsorted(ticks, int(series['time'][index]))))
        if found and len(set(found)) == 1 and not how:
            tick, confirmed = found[0], True
            offsets.append(tick - estimate)
            text = 'controller_state shows it at this tick'
        else:
            shift = int(np.median(offsets)) if offsets else 0
            tick, confirmed = estimate + shift, False
            text = ('not shown by controller_state: at the log time' +
                    (f', shifted {shift:+d} tick(s) as the confirmed changes were' if shift
                     else ''))
            if how:
                text += ' (' + '; '.join(how) + ')'
            elif len(set(found)) > 1:
                text += ' (controller_state shows its values at different ticks)'
        if scheduled and tick < scheduled[-1].tick:
            tick = scheduled[-1].tick
        scheduled.append(ScheduledChange(dict(values), int(log_time), min(tick, len(ticks)),
                                         confirmed, text))
    return scheduled


@dataclass
class TickInputs:
    """What the controller got before one tick: references, then the sample's two halves.

    Attributes
    ----------
    references : list of tuple
        ``(stamp [ns], names, position, velocity, feed-forward)`` of each reference that came
        before this tick (stamp 0: at once).
    joint_state : tuple or None
        ``(names, position [rad], velocity [rad/s], effort)`` of the sample's joint state.
    spring_torque : tuple or None
        ``(names, torque [N*m])`` of its spring torque.
    """

    references: list
    joint_state: tuple | None
    spring_torque: tuple | None


class _Commands:
    """The supervisor's sink: the first command of each stamp [ns]."""

    def __init__(self):
        self.found: dict[int, np.ndarray] = {}

    def command(self, current, key) -> None:
        if key is not None and key not in self.found:
            self.found[key] = np.array(current, dtype=np.float64, ndmin=1)

    def state(self, *args) -> None:
        pass


class _Quiet:
    """A log that keeps nothing (the offline controller's lines are the node's, seen there)."""

    def info(self, text: str) -> None:
        pass

    warning = error = info


class OfflineController:
    """The controller node's logic on recorded inputs, without ROS (sea_core only).

    What ``sea_control_node`` does with a sample and a parameter change, on the supervisor it
    ticks: the configs and limits from the node's flat parameters (``joint_mappings``,
    ``controller_from_mapping``), a joint state of every joint in order read in place, any
    other through the message path, the spring torque after it. Time is the sample's stamp,
    so the timers' checks (pair and sensor timeouts) never fire: a recorded run that needed
    them is not reproduced here, and :func:`resolve_unconfirmed` then finds no tick.

    Parameters
    ----------
    joints : sequence of str
        The node's joints.
    values : mapping
        The node's parameters at start, flat as it has them (``Kpi``, ``knee.Kpi``).
    """

    def __init__(self, joints: Sequence[str], values: Mapping[str, Any]):
        from sea_core.supervisor import ControlSupervisor, SUPERVISOR_TABLE
        defaults = {spec.name: spec.default for spec in SUPERVISOR_TABLE}
        self.joints = list(joints)
        self.values = {**defaults, **dict(values)}
        self.now = 0.0
        self.sink = _Commands()
        mappings, configs = self._configs()
        v = self.values
        self.loop = ControlSupervisor(self.joints, configs, mappings, v['sensor_timeout'],
                                      v['pair_timeout'], v['state_decimation'], self.sink,
                                      _Quiet(), clock=self._clock)

    def _clock(self) -> float:
        return self.now

    def _configs(self):
        from sea_core.params import controller_from_mapping, joint_mappings
        from sea_core.supervisor import PER_JOINT_NAMES
        mappings = joint_mappings(self.values, self.joints, PER_JOINT_NAMES)
        return mappings, [controller_from_mapping(m, others='ignore') for m in mappings]

    def apply(self, values: Mapping[str, Any]) -> None:
        """A parameter change, between ticks (as the node's apply)."""
        self.values.update(values)
        mappings, configs = self._configs()
        self.loop.reconfigure(configs, mappings)
        self.loop.state_decimation = self.values['state_decimation']

    def tick(self, key: int, inputs: TickInputs) -> None:
        """Feed one tick's inputs; the command lands in ``sink.found[key]``."""
        self.now = key * 1e-9
        loop, n = self.loop, len(self.joints)
        for stamp, names, position, velocity, torque in inputs.references:
            loop.reference(stamp, list(names), position, velocity, torque)
        if inputs.joint_state is not None:
            names, position, velocity, effort = inputs.joint_state
            if tuple(names) == tuple(self.joints) and \
                    len(position) == len(velocity) == len(effort) == n:
                loop.joint_state_in_order(key, np.asarray(position, dtype=np.float64),
                                          np.asarray(velocity, dtype=np.float64))
            else:
                loop.joint_state(key, list(names), position, velocity)
        if inputs.spring_torque is not None:
            names, torque = inputs.spring_torque
            if tuple(names) == tuple(self.joints) and len(torque) == n:
                loop.spring_torque_in_order(key, np.asarray(torque, dtype=np.float64))
            else:
                loop.spring_torque(key, list(names), torque)


def _arrays(obj, found: dict, seen: set) -> None:
    """Every ndarray reachable from ``obj`` (attributes, slots, containers), by id."""
    stack = [obj]
    while stack:
        item = stack.pop()
        if id(item) in seen or isinstance(item, (str, bytes, int, float, bool, type(None))):
            continue
        seen.add(id(item))
        if isinstance(item, np.ndarray):
            found[id(item)] = item
            continue
        if isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, (list, tuple, set, frozenset)):
            stack.extend(item)
        else:
            stack.extend(getattr(item, '__dict__', {}).values())
            for name in getattr(type(item), '__slots__', ()):
                if hasattr(item, name):
                    stack.append(getattr(item, name))


def faithful_copy(obj):
    """``copy.deepcopy(obj)`` with each numpy view a view of its copied base.

    ``deepcopy`` copies a view and its base apart: a controller bank that writes its state
    matrix in place and reads it through views (sea_core.controller_bank) would then read
    stale numbers. Here every base array reachable from ``obj`` is copied once, and each of
    its views remade over the copy, before the rest is deep-copied.
    """
    found: dict[int, np.ndarray] = {}
    _arrays(obj, found, set())
    roots = {key: _root(array) for key, array in found.items()}
    viewed = {id(root) for key, root in roots.items() if root is not found[key]}
    memo: dict[int, Any] = {}
    raws: dict[int, np.ndarray] = {}
    for key, array in found.items():
        root = roots[key]
        if id(root) not in viewed or root.base is not None or \
                not (root.flags.c_contiguous or root.flags.f_contiguous):
            continue        # no view of it, or over foreign memory: deepcopy copies it
        if id(root) not in raws:
            raw = raws[id(root)] = root.reshape(-1, order='A').view(np.uint8).copy()
            memo[id(root)] = np.ndarray(root.shape, root.dtype, buffer=raw,
                                        strides=root.strides)
            memo[id(root)].flags.writeable = root.flags.writeable
        if array is not root:
            offset = (array.__array_interface__['data'][0]
                      - root.__array_interface__['data'][0])
            view = np.ndarray(array.shape, array.dtype, buffer=raws[id(root)], offset=offset,
                              strides=array.strides)
            view.flags.writeable = array.flags.writeable
            memo[id(array)] = view
    return copy.deepcopy(obj, memo)


def _root(array: np.ndarray) -> np.ndarray:
    while isinstance(array.base, np.ndarray):
        array = array.base
    return array


def resolve_unconfirmed(controller: OfflineController, ticks: np.ndarray,
                        inputs: Sequence[TickInputs], schedule: Sequence[ScheduledChange],
                        recorded: Series, window: int = SEARCH_TICKS, span: int = 200
                        ) -> list[ScheduledChange]:
    """The schedule with each unconfirmed change at the tick that reproduces the recording.

    The recorded inputs go through ``controller`` (consumed) in order, every change applied
    before its tick. For an unconfirmed one, from ``window`` ticks before its estimate on,
    the controller runs without it until its command is not the recorded one: the change
    came by that tick. The change is tried there, then up to a few ticks before (its first
    ticks may give the same numbers), on a copy each; the latest whose commands equal the
    recorded ones bit for bit over the next ``span`` ticks (or up to the next change) is
    taken and marked confirmed. A change whose effect does not show within ``window`` ticks
    after its estimate stays there (unconfirmed: up to then it makes no difference); when no
    tick gives the recorded commands (the offline run leaves the recording for another
    cause), it and the later ones stay as they are.

    Parameters
    ----------
    controller : OfflineController
        At the run's start.
    ticks : ndarray of int64, shape (samples,)
        The samples' stamps [ns].
    inputs : sequence of TickInputs, one per tick
    schedule : sequence of ScheduledChange
        From :func:`schedule_changes`.
    recorded : Series
        The recorded current commands.
    window, span : int > 0
        Ticks searched either side of the estimate; ticks compared after the change.
    """
    recorded_at = {int(stamp): row for stamp, row in zip(recorded.stamps.tolist(),
                                                         recorded.values)}
    columns = [recorded.joints.index(joint) for joint in controller.joints
               if joint in recorded.joints]
    if len(columns) != len(controller.joints):
        return list(schedule)
    keys = ticks.tolist()
    resolved: list[ScheduledChange] = []
    fed = 0         # ticks the controller has had

    def feed(until: int) -> None:
        nonlocal fed
        for tick in range(fed, until):
            controller.tick(keys[tick], inputs[tick])
        fed = max(fed, until)
        controller.sink.found.clear()       # compared from here on only: copies stay small

    def matches(trial: OfflineController, low: int, high: int) -> bool:
        for key in keys[low:high]:
            want = recorded_at.get(key)
            if want is None:
                continue
            got = trial.sink.found.get(key)
            if got is None or want[columns].tobytes() != got.tobytes():
                return False
        return True

    for index, change in enumerate(schedule):
        following = schedule[index + 1].tick if index + 1 < len(schedule) else len(keys)
        if not change.applied:
            resolved.append(change)
            continue
        if change.confirmed:
            feed(change.tick)
            controller.apply(change.values)
            resolved.append(change)
            continue
        start = max(fed, change.tick - window)
        feed(start)
        origin = faithful_copy(controller)
        # Without the change the offline run gives the recorded commands up to the tick the
        # change took effect at: where it first does not, the change came (at most a few
        # ticks before, if its first ticks happened to give the same numbers).
        limit = min(change.tick + window, following, len(keys))
        diverged = None
        for tick in range(start, limit):
            controller.tick(keys[tick], inputs[tick])
            if not matches(controller, tick, tick + 1):
                diverged = tick
                break
        fed = limit if diverged is None else diverged + 1
        if diverged is None:
            trial = faithful_copy(origin)
            trial.apply(change.values)
            for tick in range(start, limit):
                trial.tick(keys[tick], inputs[tick])
                if not matches(trial, tick, tick + 1):
                    # It would have shown: it never reached this controller.
                    resolved.append(dataclasses.replace(
                        change, applied=False, how=f'left out: the recorded commands are '
                        f'those without it from tick {start} to {limit}, and with it they '
                        f'are not (from tick {tick}): the event of another node of that name '
                        '(another run on the same ROS domain?)'))
                    break
            else:
                # No effect on the commands so far: where it goes makes no difference here.
                resolved.append(dataclasses.replace(
                    change, how=change.how + '; the recorded commands show no effect of it '
                    f'up to tick {limit}'))
                controller.apply(change.values)
            continue
        low = max(start, diverged - _BEFORE_DIVERGED)
        controller, fed = origin, start
        feed(low)
        states = {}
        for tick in range(low, diverged + 1):
            states[tick] = faithful_copy(controller)
            controller.tick(keys[tick], inputs[tick])
        chosen = None
        for candidate in range(diverged, low - 1, -1):
            trial = faithful_copy(states[candidate])
            trial.apply(change.values)
            end = min(len(keys), max(candidate + 1, min(following, candidate + span)))
            for tick in range(candidate, end):
                trial.tick(keys[tick], inputs[tick])
                if not matches(trial, tick, tick + 1):
                    break
            else:
                chosen = candidate
                break
        if chosen is None:
            resolved.append(dataclasses.replace(
                change, how=change.how + f'; the recorded commands leave the offline run at '
                f'tick {diverged}, and no tick up to it with the change gives them'))
            # The offline run no longer follows the recording: the later ones stay as they
            # are (their search would start from a controller that has left the run).
            return resolved + list(schedule[index + 1:])
        resolved.append(dataclasses.replace(
            change, tick=chosen, confirmed=True,
            how=f'the recorded inputs through sea_core\'s supervisor offline give the '
            f'recorded commands with it at this tick (log time: tick {change.tick})'))
        controller, fed = states[chosen], chosen
        feed(chosen)
        controller.apply(change.values)
    return resolved


def schedule_references(ticks: np.ndarray, references: Sequence[tuple],
                        state: Mapping[str, Mapping[str, np.ndarray]],
                        joints: Sequence[str]) -> list[tuple[int, bool]]:
    """Before which tick each recorded reference goes, and whether the state confirms it.

    Parameters
    ----------
    ticks : ndarray of int64, shape (samples,)
        The samples' stamps [ns], increasing.
    references : sequence of (int, int, tuple of str, array_like)
        Each recorded reference in arrival order: stamp [ns] (0: at once), log time [ns],
        its names (empty: the controller's joints in order) and positions [rad].
    state : mapping
        Per joint, the recorded controller_state's ``time`` [ns] and ``reference_position``.
    joints : sequence of str
        The controller's joints.

    Returns
    -------
    list of (int, bool)
        Per reference: the tick, and True when the recorded state shows it there (or it
        was published ahead, when the tick does not matter: it waits for its stamp).

    Notes
    -----
    References that come together (the same log-time tick) are placed together, at the
    switch of the recorded reference position to what the last due of them sets.
    """
    result: list[tuple[int, bool]] = [(0, True)] * len(references)
    groups: dict[int, list[int]] = {}
    for index, (stamp, log_time, _, _) in enumerate(references):
        if stamp <= log_time:
            groups.setdefault(int(np.searchsorted(ticks, log_time)), []).append(index)
    for estimate, members in groups.items():
        # What the group leaves in force: applied in stamp order (arrival order for ties),
        # as the controller's queue does.
        final: dict[str, float] = {}
        for index in sorted(members, key=lambda i: (references[i][0], i)):
            names = references[index][2] or tuple(joints)
            final.update(zip(names, np.ravel(np.asarray(references[index][3], dtype=float))))
        tick, confirmed = estimate, False
        joint = next((name for name in final if name in state), None)
        if joint is not None:
            series = state[joint]
            at = int(np.searchsorted(series['time'], int(ticks[min(estimate, len(ticks) - 1)])))
            found = _shown_at(series['time'], np.asarray(series['reference_position'], float),
                              final[joint], at)
            if found is not None:
                tick, confirmed = int(np.searchsorted(ticks, int(series['time'][found]))), True
        for index in members:
            result[index] = (min(tick, len(ticks)), confirmed)
    return result


def _value(value: float) -> str:
    return f'{value:.6g}'


def verdict(diffs: Sequence[SignalDiff], ticks: int, reasons: Sequence[str] = (),
            answered: int | None = None) -> str:
    """The one line of the report.

    Parameters
    ----------
    diffs : sequence of SignalDiff
    ticks : int
        Samples fed.
    reasons : sequence of str
        Why the commands may differ (overrides given, unconfirmed change ticks, ...), in
        order of weight; the first goes into the line.
    answered : int, optional
        Samples the controller answered (default: all).
    """
    answered = ticks if answered is None else answered
    differing = [d for d in diffs if d.differing]
    if not differing and all(d.identical for d in diffs) and answered == ticks:
        return f'bit for bit identical over {ticks} ticks'
    if not differing:
        missing = max((d.missing for d in diffs), default=0)
        return (f'the values compared are identical, but {ticks - answered} of {ticks} samples '
                f'got no command and {missing} tick(s) are in one run only')
    first = min(differing, key=lambda d: (d.first_tick, SIGNALS.index(d.signal)
                                          if d.signal in SIGNALS else len(SIGNALS)))
    several = len({d.joint for d in diffs}) > 1
    where = f' of joint {first.joint}' if several else ''
    command = [d for d in differing if d.signal == 'current_command']
    largest = max(command or differing, key=lambda d: d.max_abs)
    line = (f'differs from tick {first.first_tick} (t = {first.first_stamp * 1e-9:.4f} s) on '
            f'{first.signal}{where} by '
            f'{_value(abs(first.first_replayed - first.first_recorded))} '
            f'(recorded {_value(first.first_recorded)}, replayed {_value(first.first_replayed)})'
            f'; largest {largest.signal} difference {_value(largest.max_abs)} at tick '
            f'{largest.max_tick} (t = {largest.max_stamp * 1e-9:.4f} s)')
    if reasons:
        line += f'; why: {reasons[0]}'
    return f'{line}; {OPEN_LOOP}'


_UNITS = {'current_command': 'A', 'torque_command': 'N*m', 'disturbance_estimate': 'N*m'}


def report_dict(bag: str, output: str, diffs: Sequence[SignalDiff], ticks: np.ndarray,
                answered: int, schedule: Sequence[ScheduledChange], overrides: Sequence[str],
                reasons: Sequence[str], seconds: float, extra: Mapping[str, Any] | None = None
                ) -> dict[str, Any]:
    """What ``report.json`` holds (the verdict, each signal's difference, the schedule)."""
    return {
        'bag': bag, 'output': output,
        'verdict': verdict(diffs, len(ticks), reasons, answered),
        'identical': all(d.identical for d in diffs) and answered == len(ticks),
        'ticks': int(len(ticks)), 'answered': int(answered),
        'first_time_s': float(ticks[0] * 1e-9) if len(ticks) else None,
        'last_time_s': float(ticks[-1] * 1e-9) if len(ticks) else None,
        'overrides': list(overrides), 'reasons': list(reasons),
        'open_loop': OPEN_LOOP,
        'signals': [d.as_dict() for d in diffs],
        'parameter_changes': [change.as_dict(ticks) for change in schedule],
        'seconds': seconds,
        **dict(extra or {}),
    }


def report_markdown(report: Mapping[str, Any]) -> str:
    """``report.md``: the verdict, a table of the signals, the parameter changes applied."""
    lines = ['# Replay of a recorded run through a fresh sea_control_node', '',
             f'Bag: `{report["bag"]}`; replay: `{report["output"]}`.', '',
             f'**{report["verdict"]}**', '',
             f'{report["ticks"]} samples fed one at a time (t = '
             f'{report["first_time_s"] or 0.0:.4f} to {report["last_time_s"] or 0.0:.4f} s), '
             f'{report["answered"]} answered, in {report["seconds"]:.1f} s.',
             'Each sample is the recorded joint_states and spring_torque, as recorded; the '
             'controller\'s commands go nowhere: the recorded plant answered the recorded '
             'commands, so after a first difference every later tick is ' + OPEN_LOOP + '.', '']
    if report['overrides']:
        lines += ['Overrides on the recorded parameters: '
                  + ', '.join(f'`{text}`' for text in report['overrides']) + '.', '']
    widened = report.get('wall_clock_supervision')
    if widened:
        lines += ['The supervision on the wall clock widened for the replay (its own stalls '
                  'are no sensor fault; the recorded run\'s faults are in its /rosout): '
                  + ', '.join(f'`{name}` = {value:g} s' for name, value in widened.items())
                  + '.', '']
    if report['reasons']:
        lines += ['Why the commands may differ:', ''] + \
            [f'- {reason}' for reason in report['reasons']] + ['']
    lines += ['| joint | signal | ticks | differing | first tick | first t [s] | '
              'max abs difference | at t [s] |',
              '|---|---|---|---|---|---|---|---|']
    for row in report['signals']:
        unit = _UNITS.get(row['signal'], '')
        first = '-' if row['first_tick'] is None else str(row['first_tick'])
        first_t = '-' if row['first_time_s'] is None else f'{row["first_time_s"]:.4f}'
        max_abs = row['max_abs_difference']
        size = (f'{max_abs:.6g} {unit}' if isinstance(max_abs, float) else
                f'{max_abs} {unit}' if max_abs else '0')
        at = '-' if row['max_time_s'] is None else f'{row["max_time_s"]:.4f}'
        lines.append(f'| {row["joint"]} | {row["signal"]} | {row["ticks"]} | '
                     f'{row["differing_ticks"]} | {first} | {first_t} | {size} | {at} |')
    lines.append('')
    if report['parameter_changes']:
        lines += ['Recorded parameter changes, applied before the tick (confirmed: the '
                  'recorded controller_state or commands show it there):', '',
                  '| values | log time [s] | tick | t [s] | confirmed | how |',
                  '|---|---|---|---|---|---|']
        for change in report['parameter_changes']:
            values = ', '.join(f'{k} = {v!r}' for k, v in change['values'].items())
            at = '-' if change['time_s'] is None else f'{change["time_s"]:.4f}'
            status = ('left out' if not change.get('applied', True)
                      else 'yes' if change['confirmed'] else 'no')
            lines.append(f'| {values} | {change["log_time_s"]:.4f} | {change["tick"]} | {at} | '
                         f'{status} | {change["how"]} |')
        lines.append('')
    return '\n'.join(lines)
