"""sea_core.simulator: the simulator node's logic without ROS (tables, factory, amplifiers'
fail-safe, lockstep schedule), and one amplifier for the offline path and the node."""

import math

import numpy as np
import pytest

from sea_core.actuator import (NonIdealities, SimulatedActuator, environment_from_mapping,
                               nonidealities_from_mapping)
from sea_core.params import JointNamesSpec, SeaParameterError, plant_from_mapping
from sea_core.simulator import (FAULT_KINDS, JOINTS, SIMULATOR_DEFAULTS, SIMULATOR_TABLE,
                                AmplifierFailSafe, CommandMap, LockstepSchedule,
                                actuator_bank_from_mapping, simulator_table)

LIMIT = 30.0                                     # [A] nonideal.amplifier_current_limit
#: A command sequence [A] with a command beyond the limit, a NaN and infinities among valid ones.
COMMANDS = [1.0, 2.5, 1.0e3, -0.5, math.nan, 3.0, -1.0e6, math.inf, 0.7, -math.inf, -2.0,
            31.0, -29.0] + [0.1 * k for k in range(20)]
PHYSICS = {'nonideal.amplifier_current_limit': LIMIT, 'nonideal.motor_coulomb': 0.0535,
           'nonideal.torque_noise_std': 0.02, 'nonideal.amplifier_bandwidth_hz': 2000.0,
           'environment.hand_enabled': True, 'seed': 3}


def _offline(values, commands):
    """What sea_bringup.offline steps: the SimulatedActuator of the simulator's parameters,
    each tick's current straight to it (run_closed_loop's plant.step)."""
    actuator = SimulatedActuator(plant_from_mapping(values), 1.0 / 5000.0, 10,
                                 nonidealities_from_mapping(values),
                                 environment_from_mapping(values), seed=values.get('seed', 0))
    out = []
    for command in commands:
        actuator.step(command)
        out.append((actuator.ground_truth(), actuator.measurement()))
    return out


def _node(values, commands, float_lane=True, names=('sea_joint',)):
    """What the simulator node steps: its bank, fed by its amplifiers' fail-safe."""
    bank = actuator_bank_from_mapping(values)
    amplifier = AmplifierFailSafe(names, [ni.amplifier_current_limit for ni in bank.nonideals],
                                  0.05, float_lane=float_lane)
    out = []
    for k, command in enumerate(commands):
        bank.step(amplifier.command(list(names), [command], now=1e-3 * k))
        single = bank.single if bank.single is not None else None
        out.append((single.ground_truth(), single.measurement()) if single else
                   (bank.ground_truth(), bank.measurement()))
    return out, amplifier


@pytest.mark.parametrize('float_lane', [True, False])
def test_an_offline_run_and_the_node_apply_the_same_currents(float_lane):
    """The same commands, one beyond the limit, NaN and infinities among them: the offline
    actuator and the node's bank (behind its fail-safe) give the same samples, bit for bit:
    the limit beyond it, zero for what is not finite."""
    offline = _offline(PHYSICS, COMMANDS)
    node, amplifier = _node(PHYSICS, COMMANDS, float_lane)
    assert node == offline
    # An ideal amplifier (no bandwidth) shows the applied current as commanded.
    ideal = {**PHYSICS, 'nonideal.amplifier_bandwidth_hz': 0.0}
    applied = [truth.applied_current for truth, _ in _node(ideal, COMMANDS, float_lane)[0]]
    assert applied[:13] == [1.0, 2.5, LIMIT, -0.5, 0.0, 3.0, -LIMIT, 0.0, 0.7, 0.0, -2.0,
                            LIMIT, -29.0]
    assert applied == [truth.applied_current for truth, _ in _offline(ideal, COMMANDS)]
    assert amplifier.fault_kinds == {**dict.fromkeys(FAULT_KINDS, 0), 'value': 3}
    assert amplifier.saturations == 3 and amplifier.faults == 3


def test_the_vectorized_bank_applies_what_each_joint_would():
    """Three joints of the node's bank (numpy), each its own commands with the faulty ones:
    each joint's applied current is the single actuator's for its commands."""
    joints = ['hip', 'knee', 'ankle']
    values = {'joints': joints, 'knee.nonideal.amplifier_current_limit': 5.0,
              'ankle.nonideal.amplifier_current_limit': LIMIT}
    bank = actuator_bank_from_mapping(values)
    assert bank.single is None and list(bank.seeds) != [0, 0, 0]
    amplifier = AmplifierFailSafe(joints, [1e5, 5.0, LIMIT], 0.0)
    singles = [SimulatedActuator(plant_from_mapping({}), 2e-4, 10, NonIdealities(
        amplifier_current_limit=limit)) for limit in (1e5, 5.0, LIMIT)]
    for k in range(len(COMMANDS) - 2):
        command = COMMANDS[k:k + 3]
        bank.step(amplifier.command(joints, command, now=0.0))
        for single, value in zip(singles, command):
            single.step(value)
        assert list(bank.ground_truth().applied_current) == [
            s.ground_truth().applied_current for s in singles], k


def test_factory_names_the_joints_parameter_and_takes_the_table_defaults():
    bank = actuator_bank_from_mapping({})
    assert len(bank) == 1 and bank.single is not None
    assert bank.period == 1.0 / SIMULATOR_DEFAULTS['rate_hz'] and bank.substeps == 10
    assert bank.seeds == (SIMULATOR_DEFAULTS['seed'],)
    assert actuator_bank_from_mapping({'rate_hz': 1000.0, 'substeps': 3}).period == 1e-3
    with pytest.raises(SeaParameterError, match=r'^knee\.plant\.k = -1 is out of range'):
        actuator_bank_from_mapping({'joints': ['hip', 'knee'], 'knee.plant.k': -1})
    with pytest.raises(SeaParameterError, match=r'^plant\.k = -1 is out of range'):
        actuator_bank_from_mapping({'plant.k': -1})
    with pytest.raises(SeaParameterError, match=r'^hip\.nonideal\.friction_smoothing_velocity'):
        actuator_bank_from_mapping({'joints': ['hip', 'knee'], 'hip.nonideal.motor_coulomb': 50.0})
    with pytest.raises(SeaParameterError, match=r"^joints: joint 'knee' is named more than once"):
        actuator_bank_from_mapping({'joints': ['knee', 'knee']})
    with pytest.raises(SeaParameterError, match=r'^substeps = 0 is out of range \[1, 1000\]'):
        actuator_bank_from_mapping({'substeps': 0})


def test_the_table_puts_the_thread_rows_where_the_node_declares_them():
    thread = ('priority', 'core')
    names = [getattr(spec, 'name', spec) for spec in simulator_table(thread)]
    assert names[names.index('monitor_decimation') + 1:][:3] == ['priority', 'core', 'duration']
    assert SIMULATOR_TABLE[0] is JOINTS and isinstance(JOINTS, JointNamesSpec)
    assert JOINTS.default == ['sea_joint'] and 'simulated joints' in JOINTS.description
    assert SIMULATOR_DEFAULTS['substeps'] == 10 and SIMULATOR_DEFAULTS['rate_hz'] == 5000.0


def test_command_map_finds_each_joints_entry_and_the_faults():
    joints = ('hip', 'knee', 'ankle')
    plan = CommandMap(joints).plan
    assert plan(joints, 3) == (None, None) and plan((), 3) == (None, None)
    entry, faults = plan(('ankle', 'hip', 'elbow'), 3)
    assert list(entry) == [1, -1, 0]
    assert set(faults) == {'unknown', 'missing'} and faults['unknown'][0] == 1
    entry, faults = plan(('hip', 'hip', 'knee', 'ankle'), 3)
    assert list(entry) == [-1, 2, -1] and set(faults) == {'duplicate', 'length'}
    entry, faults = plan((), 2)
    assert list(entry) == [0, 1, -1] and faults['length'][1].startswith('2 currents for the 3')


def test_fail_safe_zeroes_a_faulty_joint_only_and_reports_each_kind_once():
    log = []
    amplifier = AmplifierFailSafe(['hip', 'knee'], [5.0, 5.0], 0.0,
                                  lambda level, text: log.append((level, text)))
    assert list(amplifier.command(['hip'], [1.0], 0.0)) == [1.0, 0.0]
    assert list(amplifier.command(['hip'], [2.0], 0.0)) == [2.0, 0.0]
    assert list(amplifier.command([], [math.nan, 7.0], 0.0)) == [0.0, 7.0]   # bank saturates
    assert list(amplifier.command([], [1.0, 1.0], 0.0)) == [1.0, 1.0]
    assert amplifier.faults == 3 and list(amplifier.joint_faults) == [1, 2]
    assert amplifier.fault_kinds['missing'] == 2 and amplifier.fault_kinds['value'] == 1
    assert amplifier.saturations == 1
    warned = [text for level, text in log if level == 'warning']
    assert len(warned) == 3
    assert "amplifier fault (joint not in the command): joint(s) ['knee']" in warned[0]
    assert "'knee': current 7 A is beyond knee.nonideal.amplifier_current_limit = 5 A" \
        in warned[1]
    assert "'hip': current nan A is not finite" in warned[2]


def test_watchdog_trips_a_silent_joint_and_the_next_valid_command_untrips_it():
    log = []
    amplifier = AmplifierFailSafe(['hip', 'knee'], [5.0, 5.0], 0.05,
                                  lambda level, text: log.append((level, text)))
    current = np.array([1.0, 2.0])
    assert amplifier.check_watchdog(current, 10.0) is current     # never valid: never stale
    amplifier.command([], [1.0, 2.0], 10.0)
    amplifier.command(['knee'], [2.0], 10.04)                    # hip faulted, knee valid
    assert list(amplifier.check_watchdog(current, 10.06)) == [0.0, 2.0]
    assert amplifier.any_tripped and amplifier.watchdog_trips == 1
    assert log[-1] == ('error', "no valid command for 0.05 s (command_watchdog) for joint "
                                "'hip': zero current")
    assert list(amplifier.check_watchdog(current, 10.2)) == [0.0, 0.0]
    assert amplifier.watchdog_trips == 2
    amplifier.command([], [1.0, 2.0], 10.3)
    assert not amplifier.any_tripped and log[-1][0] == 'info'
    assert amplifier.check_watchdog(current, 10.31) is current


def test_one_joints_float_lane_is_the_array_path():
    lane = AmplifierFailSafe(['sea_joint'], [5.0], 0.0)
    arrays = AmplifierFailSafe(['sea_joint'], [5.0], 0.0, float_lane=False)
    for names, current in ((['sea_joint'], [1.5]), ([], [-2.0]), (['sea_joint'], [9.0]),
                           (['sea_joint'], [math.nan]), (['knee'], [1.0])):
        fast, general = lane.command(names, current, 0.0), arrays.command(names, current, 0.0)
        assert np.array_equal(np.ravel(fast), general), (names, current)
    assert isinstance(lane.command([], [1.0], 0.0), float)
    assert lane.fault_kinds == arrays.fault_kinds and lane.saturations == arrays.saturations == 1


def test_lockstep_schedule_retries_paces_and_times_out():
    schedule = LockstepSchedule(period=1e-3, command_timeout=2.0, start_retry=0.1)
    assert schedule.due(0.0) == ('retry', 0.1)
    assert schedule.due(0.05) == (None, 0.1)
    assert schedule.due(0.1) == ('retry', pytest.approx(0.2))
    assert schedule.answer(0, 0.15)                    # no pace: taken at once
    schedule.taken(0.15)
    assert schedule.due(1.0) == (None, 2.15)
    assert schedule.due(2.2) == ('late', 4.15)         # the next deadline from this one
    assert schedule.due(10.0) == ('late', 11.0)        # after a stall: at most twice as fast
    # real_time_factor 0.5: a step of 1 ms sim time takes 2 ms of wall time.
    schedule.set_real_time_factor(0.5, 10, 20.0)
    assert not schedule.answer(10, 20.0) and schedule.held == pytest.approx(20.002)
    assert schedule.due(20.001) == (None, pytest.approx(20.002))
    assert schedule.due(20.002) == ('held', pytest.approx(22.002))
    assert schedule.held is None
    assert schedule.answer(11, 20.005)                 # behind the pace: at once
    # A new factor while a step is held: re-paced from the present step, no catch-up.
    assert not schedule.answer(12, 20.0041)            # step 13 due at 20.006
    schedule.set_real_time_factor(0.25, 12, 20.0042)
    assert schedule.held == pytest.approx(20.0042 + 0.004)
