"""sea_core.supervisor without ROS: numbers and stamps in, commands and states out.

A fake steady clock and a sink that keeps what it is given drive :class:`ControlSupervisor`
sample by sample: pairing by stamp, the pair timeout, invalid and out-of-range measurements,
the sensor timeout and the primed resume, stamped references, re-sent and older samples, the
float lane against the general path, and the report.
"""

import math

import numpy as np
import pytest

from sea_core.checks import check_controller_values
from sea_core.controller import DobImpedanceController
from sea_core.params import ControllerConfig, SeaParameterError
from sea_core.supervisor import (LIMITS_TABLE, MAX_PENDING_REFERENCES, PAIR_DEPTH,
                                 ControlSupervisor, JointLimits, NameMapping, NameMappings,
                                 ReferenceQueue, SamplePairing, reaction_report)

PERIOD_NS = 200_000
START_NS = 10_000_000_000


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class Sink:
    def __init__(self):
        self.commands, self.states = [], []

    def command(self, current, key):
        self.commands.append((key, np.array(current, dtype=float).ravel().tolist()))

    def state(self, key, inputs, out, current, saturated, dob_enabled):
        self.states.append((key, [np.ravel(v).tolist() for v in inputs],
                            np.ravel(out.torque_command).tolist(),
                            np.ravel(current).tolist(), np.ravel(saturated).tolist(),
                            np.ravel(dob_enabled).tolist()))


class Log:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(('info', text))

    def warning(self, text):
        self.lines.append(('warning', text))

    def error(self, text):
        self.lines.append(('error', text))


def _supervisor(joints=('j',), configs=None, limits=None, sensor_timeout=0.1,
                pair_timeout=0.02, decimation=1):
    configs = configs or [ControllerConfig()] * len(joints)
    limits = limits or [{}] * len(joints)
    clock, sink, log = Clock(), Sink(), Log()
    supervisor = ControlSupervisor(joints, configs, limits, sensor_timeout, pair_timeout,
                                   decimation, sink, log, clock=clock)
    return supervisor, clock, sink, log


def _key(k):
    return START_NS + k * PERIOD_NS


def _sample(s, k, position, torque, velocity=None, names=()):
    position = np.atleast_1d(np.asarray(position, dtype=float))
    velocity = np.zeros_like(position) if velocity is None else np.atleast_1d(velocity)
    s.joint_state(_key(k), list(names), position, velocity)
    s.spring_torque(_key(k), list(names), np.atleast_1d(np.asarray(torque, dtype=float)))


def test_a_paired_sample_ticks_the_control_law_primed():
    s, _, sink, _ = _supervisor()
    reference = DobImpedanceController(ControllerConfig())
    for k in range(1, 50):
        theta, tau = 0.01 * math.sin(0.1 * k), 2.0 * math.cos(0.1 * k)
        _sample(s, k, theta, tau)
        if k == 1:
            reference.prime(theta, tau)
        want = reference.step(theta, tau).current
        assert sink.commands[-1] == (_key(k), [want]), k
    assert s.counters['ticks'] == 49 and s.counters['late_samples'] == 0
    assert len(sink.states) == 49 and not s.any_fault


def test_the_float_lane_gives_the_general_path_bit_for_bit():
    runs = []
    for lane in (True, False):
        s, clock, sink, _ = _supervisor(sensor_timeout=10.0)
        s.float_lane = lane
        for k in range(1, 200):
            clock.now += 2e-4
            if k == 30:
                s.reference(0, [], [0.05], [0.1], [1.0])
            if k == 80:
                s.joint_state(_key(k), [], [math.nan], [0.0])    # held, counted
                s.spring_torque(_key(k), [], [1.0])
                continue
            if k == 120:
                s.enter_fault(0, 'test')                           # re-primed after
            _sample(s, k, 0.02 * math.sin(0.05 * k), 3.0 * math.cos(0.03 * k),
                    [0.1 * math.cos(0.05 * k)])
        runs.append((sink.commands, sink.states, s.counters))
    assert runs[0] == runs[1]
    assert runs[0][2]['invalid_samples'] == 1 and runs[0][2]['sensor_timeouts'] == 1


def test_halves_pair_by_stamp_and_a_lost_half_is_a_counted_miss():
    s, clock, sink, _ = _supervisor()
    _sample(s, 1, 0.0, 1.0)
    # The joint states a sample ahead of the torques: each still pairs with its own.
    s.joint_state(_key(2), [], [0.002], [0.0])
    for k in range(2, 6):
        s.joint_state(_key(k + 1), [], [0.001 * (k + 1)], [0.0])
        s.spring_torque(_key(k), [], [1.0 + k])
    assert s.counters['late_samples'] == 0 and len(sink.commands) == 5
    assert [st[1][4] for st in sink.states] == [[1.0], [3.0], [4.0], [5.0], [6.0]]
    # Torque 6 lost: the waiting joint state ticks alone with the last valid torque once
    # the pair timeout passed.
    s.pair_timeout_check()
    assert len(sink.commands) == 5           # not waited long enough yet
    clock.now += 0.03
    s.pair_timeout_check()
    assert len(sink.commands) == 6 and s.counters['late_samples'] == 1
    assert (sink.states[-1][1][2], sink.states[-1][1][4]) == ([0.006], [6.0])


def test_more_than_pair_depth_halves_of_one_topic_flush_the_oldest():
    s, _, sink, _ = _supervisor()
    _sample(s, 1, 0.0, 1.0)
    for k in range(2, 3 + PAIR_DEPTH):
        s.joint_state(_key(k), [], [0.0], [0.0])
    assert len(sink.commands) == 2 and s.counters['late_samples'] == 1
    assert len(s.pairing.joints) == PAIR_DEPTH


@pytest.mark.parametrize('position, velocity, torque, line', [
    (math.nan, 0.0, 1.0, 'non-finite joint state'),
    (4.0, 0.0, 1.0, 'outside the joint limits'),
    (0.0, 200.0, 1.0, 'beyond velocity_limit'),
    (0.0, 0.0, 2000.0, 'beyond torque_sensor_range'),
    (0.0, 0.0, math.inf, 'non-finite spring torque')])
def test_an_invalid_measurement_is_held_counted_and_warned_once(position, velocity, torque,
                                                                 line):
    s, _, sink, log = _supervisor()
    _sample(s, 1, 0.01, 1.0)
    for k in (2, 3):
        _sample(s, k, position, torque, [velocity])
    assert s.counters['invalid_samples'] == 2
    held = sink.states[-1][1]
    assert held[2] == [0.01] or held[4] == [1.0]
    assert all(math.isfinite(c) for _, current in sink.commands for c in current)
    assert sum(line in text for _, text in log.lines) == 1


def test_no_valid_sample_for_sensor_timeout_zeroes_the_joint_then_resumes_primed():
    s, clock, sink, log = _supervisor(sensor_timeout=0.1)
    _sample(s, 1, 0.01, 1.0)
    for _ in range(3):               # two runs a period apart with no sample: tripped
        clock.now += 0.1
        s.watchdog()
    assert s.any_fault and s.counters['sensor_timeouts'] == 1
    assert sink.commands[-1] == (None, [0.0])
    assert any(level == 'error' and 'sensor_timeout' in text for level, text in log.lines)
    assert s.report()[0] == 'error'
    # Valid samples again, a new start (not the next stamp): primed, no derivative kick.
    _sample(s, 1000, 0.02, 1.5)
    fresh = DobImpedanceController(ControllerConfig())
    fresh.prime(0.02, 1.5)
    assert sink.commands[-1] == (_key(1000), [fresh.step(0.02, 1.5).current])
    assert not s.any_fault


def test_a_resent_sample_repeats_its_command_and_an_older_one_is_dropped():
    s, _, sink, _ = _supervisor()
    for k in (1, 2, 3):
        _sample(s, k, 0.001 * k, 1.0)
    last = sink.commands[-1]
    _sample(s, 3, 0.5, 9.0)                    # the same stamp again
    assert sink.commands[-1] == last and s.counters['ticks'] == 3
    count = len(sink.commands)
    _sample(s, 2, 0.5, 9.0)                    # older: dropped
    assert len(sink.commands) == count and s.counters['ticks'] == 3


def test_references_apply_from_their_stamp_and_bad_entries_are_dropped():
    s, _, sink, log = _supervisor(joints=('a', 'b'))
    s.reference(_key(5), ['b'], [0.1], [], [])
    s.reference(_key(3), [], [0.2, 0.3], [0.0, 0.0], [0.0, 0.0])
    s.reference(0, ['a', 'c'], [9.0, 0.0], [], [])      # a beyond its limit, c unknown
    assert s.counters['invalid_references'] == 2
    for k in range(1, 7):
        _sample(s, k, [0.0, 0.0], [1.0, 1.0])
    theta_ref = [st[1][0] for st in sink.states]
    assert theta_ref == [[0.0, 0.0]] * 2 + [[0.2, 0.3]] * 2 + [[0.2, 0.1]] * 2
    assert any('position outside the joint limits' in text for _, text in log.lines)
    assert any("joint 'c'" in text for _, text in log.lines)


def test_the_reference_queue_keeps_at_most_its_depth_dropping_the_one_due_last():
    queue = ReferenceQueue(1)
    for k in range(MAX_PENDING_REFERENCES):
        assert queue.add(k + 1, slice(None), np.array([0.0]), np.zeros(1), np.zeros(1)) is None
    dropped = queue.add(10 ** 12, slice(None), np.array([1.0]), np.zeros(1), np.zeros(1))
    assert dropped[0] == 10 ** 12
    queue.take(5)
    assert len(queue.pending) == MAX_PENDING_REFERENCES - 5


def test_one_joint_missing_from_a_message_holds_while_the_others_tick():
    s, _, sink, log = _supervisor(joints=('a', 'b'))
    _sample(s, 1, [0.01, 0.02], [1.0, 2.0])
    s.joint_state(_key(2), ['b'], [0.03], [0.0])
    s.spring_torque(_key(2), ['b', 'a'], [2.5, 1.5])
    assert sink.states[-1][1][2] == [0.01, 0.03]      # a held, b new
    assert sink.states[-1][1][4] == [1.5, 2.5]        # by name
    assert s.counters['invalid_samples'] == 1
    assert any("without joint 'a'" in text for _, text in log.lines)


def test_arrays_that_do_not_match_their_names_hold_every_joint():
    s, _, sink, log = _supervisor(joints=('a', 'b'))
    _sample(s, 1, [0.01, 0.02], [1.0, 2.0])
    s.joint_state(_key(2), ['a', 'b'], [0.5], [0.0])
    s.spring_torque(_key(2), [], [1.0, 2.0])
    assert sink.states[-1][1][2] == [0.01, 0.02]
    assert s.counters['invalid_samples'] == 2
    assert any('joint_states with 2 names, 1 positions' in text for _, text in log.lines)


def test_state_decimation_and_a_gain_change_between_ticks():
    s, _, sink, _ = _supervisor(decimation=3)
    for k in range(1, 10):
        _sample(s, k, 0.01, 1.0)
    assert len(sink.commands) == 9 and len(sink.states) == 3
    before = s.bank.designs[0]
    assert s.reconfigure([ControllerConfig(Kpi=10.0)], [{}])
    assert s.bank.designs[0].observer is before.observer     # no filter rebuilt
    assert not s.reconfigure([ControllerConfig(Kpi=10.0)], [{}])


def test_the_report_counts_and_levels():
    s, clock, _, _ = _supervisor(joints=('a', 'b'))
    level, message, values, window = s.report()
    assert level == 'error' and 'waiting for measurements' in message
    _sample(s, 1, [0.0, 0.0], [1.0, 1.0])
    clock.now += 1.0
    level, message, values, window = s.report()
    assert (level, message) == ('ok', 'running')
    assert values['ticks'] == 1 and values['a.watchdog'] == 'ok' and len(window) == 1
    s.joint_state(_key(2), [], [math.nan, 0.0], [0.0, 0.0])
    assert s.report()[0] == 'warn'
    assert reaction_report(np.array([]))['reaction_time_samples'] == 0
    assert reaction_report(np.array([1.0, 3.0]))['reaction_time_max_us'] == '3.0'


def test_name_mappings():
    joints = ['a', 'b']
    in_order = NameMapping(('a', 'b'), joints)
    assert in_order.index is None and in_order.size == 2
    swapped = NameMapping(('b', 'x', 'a'), joints)
    assert swapped.index.tolist() == [2, 0] and swapped.unknown == ('x',)
    assert swapped.targets.tolist() == [1, -1, 0]
    cache = NameMappings(joints)
    assert cache(['b', 'a']) is cache(('b', 'a'))
    assert NameMapping((), joints).size == 2


def test_limits_default_to_the_table():
    limits = JointLimits([{}, {'position_max': 1.0}])
    defaults = {spec.name: spec.default for spec in LIMITS_TABLE}
    assert limits.position_min.tolist() == [defaults['position_min']] * 2
    assert limits.position_max.tolist() == [defaults['position_max'], 1.0]
    assert limits.joint_state_valid(np.array([0.0, 2.0]), np.zeros(2)).tolist() == [True, False]
    # The stability check reads the same defaults: a lower limit above the default upper one.
    with pytest.raises(SeaParameterError, match='position_min = 4 rad must be < position_max'):
        check_controller_values({'position_min': 4.0})


def test_sample_pairing_on_its_own():
    pairs, alone = [], []
    clock = Clock()
    pairing = SamplePairing(lambda j, t: pairs.append((j[0], t[0])),
                            lambda j: alone.append(('joint', j[0])),
                            lambda t: alone.append(('torque', t[0])), clock)
    pairing.arrive(pairing.torques, (2, 1.0, True))
    pairing.arrive(pairing.joints, (1, 0.0, 0.0, True))
    # Joint state 1 is older than torque 2: its partner will not come.
    assert alone == [('joint', 1)] and pairing.misses == 1
    pairing.arrive(pairing.joints, (2, 0.0, 0.0, True))
    assert pairs == [(2, 2)] and pairing.pending_since is None
