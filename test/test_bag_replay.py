"""``sea_bag replay``: a recorded run fed through a fresh controller, compared bit for bit.

Fast (no ROS processes): the comparison, the schedule of recorded parameter changes, the
verdict and the report (sea_bag.replay_report), and what a bag must hold to be replayed
(sea_bag.replay.load_recording). Process: the Fig. 5 experiment recorded, shortened to 2 s
(its events at the same fractions of the run), replays bit for bit; with ``-p Kpi:=300.0``
the report says where and by how much the commands differ and that the replay is open-loop;
bad input is a one-line error and exit code 2.
"""

import dataclasses
import json
import os
import subprocess

import numpy as np
import pytest

from ros_harness import ROOT
from sea_bag.replay import ReplayError, load_recording
from sea_bag.replay_report import (OPEN_LOOP, OfflineController, ScheduledChange, Series,
                                   TickInputs, compare, report_dict, report_markdown,
                                   resolve_unconfirmed, schedule_changes, schedule_references,
                                   series_from_columns, verdict)
from sea_bagfile.reader import BagError

FIG5 = os.path.join(ROOT, 'config', 'experiments', 'fig5.yaml')
CONFIG = os.path.join(ROOT, 'config', 'valkyrie_hip.yaml')
TICKS = np.arange(10, dtype=np.int64) * 200_000       # 5 kHz stamps [ns]


def _series(values, stamps=TICKS, joints=('sea_joint',)):
    return Series(np.asarray(stamps, dtype=np.int64),
                  np.asarray(values, dtype=float).reshape(len(stamps), -1), tuple(joints))


# -- the comparison (fast) ---------------------------------------------------------------------

def test_identical_series_are_bit_for_bit_identical():
    values = np.linspace(-1.0, 1.0, 10)
    (diff,) = compare(_series(values), _series(values.copy()), 'current_command', TICKS)
    assert diff.identical and diff.ticks == 10 and diff.first_tick is None
    assert verdict([diff], 10) == 'bit for bit identical over 10 ticks'


def test_first_difference_largest_difference_and_count():
    recorded = np.zeros(10)
    replayed = recorded.copy()
    replayed[4], replayed[7] = 0.5, -2.0
    (diff,) = compare(_series(recorded), _series(replayed), 'current_command', TICKS)
    assert (diff.first_tick, diff.first_stamp, diff.differing) == (4, 800_000, 2)
    assert (diff.first_recorded, diff.first_replayed) == (0.0, 0.5)
    assert (diff.max_abs, diff.max_tick, diff.max_stamp) == (2.0, 7, 1_400_000)
    line = verdict([diff], 10)
    assert line.startswith('differs from tick 4 (t = 0.0008 s) on current_command by 0.5')
    assert 'largest current_command difference 2 at tick 7' in line
    assert line.endswith(OPEN_LOOP)


def test_bits_compared_not_values():
    """-0.0 == 0.0 as floats, but not bit for bit; the same NaN is the same bits."""
    recorded = np.zeros(10)
    recorded[2] = np.nan
    replayed = recorded.copy()
    replayed[5] = -0.0
    (diff,) = compare(_series(recorded), _series(replayed), 'torque_command', TICKS)
    assert (diff.differing, diff.first_tick, diff.max_abs) == (1, 5, 0.0)
    replayed[2] = 1.0
    (diff,) = compare(_series(recorded), _series(replayed), 'torque_command', TICKS)
    assert diff.first_tick == 2 and diff.max_abs == np.inf and diff.max_tick == 2


def test_ticks_of_one_run_only_are_counted_missing():
    (diff,) = compare(_series(np.zeros(10)), _series(np.zeros(8), TICKS[:8]),
                      'current_command', TICKS)
    assert (diff.ticks, diff.missing, diff.differing) == (8, 2, 0)
    assert not diff.identical
    assert 'identical, but 2 of 10 samples got no command' in verdict([diff], 10, answered=8)


def test_joints_matched_by_name():
    recorded = _series(np.column_stack([np.zeros(10), np.ones(10)]), joints=('hip', 'knee'))
    replayed = _series(np.column_stack([np.ones(10), np.zeros(10)]), joints=('knee', 'hip'))
    diffs = compare(recorded, replayed, 'current_command', TICKS)
    assert [d.joint for d in diffs] == ['knee', 'hip'] and all(d.identical for d in diffs)
    with pytest.raises(ValueError, match="joint 'ankle' of the replay is not in the recording"):
        compare(recorded, _series(np.zeros(10), joints=('ankle',)), 'current_command', TICKS)


def test_series_keeps_the_first_message_of_a_stamp():
    """A re-sent sample answered twice, and the node's last zero command at another stamp."""
    series = series_from_columns([0, 0, 200_000, 100], [[1.0], [9.0], [2.0], [0.0]], ['j'])
    assert series.stamps.tolist() == [0, 100, 200_000]
    assert series.values[:, 0].tolist() == [1.0, 0.0, 2.0]


# -- the schedule of recorded parameter changes (fast) -----------------------------------------

def _state(dob_from: int, kpi_from: int = 10**9):
    dob = (np.arange(len(TICKS)) >= dob_from).astype(float)
    kpi = np.where(np.arange(len(TICKS)) >= kpi_from, 300.0, 100.0)
    return {'sea_joint': {'time': TICKS, 'dob_enabled': dob, 'kpi': kpi,
                          'kdi': np.full(len(TICKS), 7.36)}}


def test_a_change_the_state_shows_is_placed_where_it_shows():
    # Logged at tick 3's stamp; the state shows the DOB on from tick 4.
    (change,) = schedule_changes(TICKS, [(600_000, {'dob_enabled': True})], _state(4),
                                 ['sea_joint'])
    assert (change.tick, change.confirmed) == (4, True)


def test_a_change_the_state_cannot_show_follows_the_confirmed_shift():
    changes = [(600_000, {'dob_enabled': True}), (1_000_000, {'Kpt': 5.0})]
    first, second = schedule_changes(TICKS, changes, _state(4), ['sea_joint'])
    assert first.confirmed and not second.confirmed
    assert second.tick == 6           # logged at tick 5, shifted +1 as the DOB switch was
    assert 'shifted +1' in second.how


def test_a_shown_change_not_seen_is_unconfirmed_at_its_log_time():
    (change,) = schedule_changes(TICKS, [(600_000, {'Kpi': 250.0})], _state(4, kpi_from=5),
                                 ['sea_joint'])
    assert (change.tick, change.confirmed) == (3, False)
    assert 'Kpi = 250.0 not seen switching' in change.how


def test_per_joint_names_with_several_joints():
    state = {'knee': _state(10**9, kpi_from=7)['sea_joint']}
    (change,) = schedule_changes(TICKS, [(1_000_000, {'knee.Kpi': 300.0})], state,
                                 ['hip', 'knee'])
    assert (change.tick, change.confirmed) == (7, True)


def test_references_go_where_the_recorded_state_shows_them():
    position = np.where(np.arange(len(TICKS)) >= 5, 0.05, 0.0)
    state = {'sea_joint': {'time': TICKS, 'reference_position': position}}
    references = [(200_000, 0, (), [0.05]),                       # published ahead
                  (0, 1_600_000, ('sea_joint',), [0.02]),          # at once, logged at tick 8
                  (400_000, 1_600_000, (), [0.05])]                # late, the same burst
    assert schedule_references(TICKS, references, state, ['sea_joint']) == [
        (0, True), (5, True), (5, True)]
    # No switch to what the burst leaves in force: at the log time, unconfirmed.
    assert schedule_references(TICKS, references[1:2], state, ['sea_joint']) == [(8, False)]


def _offline_run(change_at=None, ticks=400):
    """(controller at start, stamps, inputs, commands) of an offline run with Kpt := 2.0
    before tick ``change_at``: a 0.05 rad reference at once, a slow swing measured."""
    from sea_core.params import load_parameter_file
    values = load_parameter_file(CONFIG, 'sea_control_node')
    stamps = np.arange(ticks, dtype=np.int64) * 200_000
    t = stamps * 1e-9
    position, torque = 0.02 * np.sin(20.0 * t), 3.0 * np.cos(15.0 * t)
    inputs = [TickInputs([], (('sea_joint',), [p], [0.4 * np.cos(20.0 * s)], [q]),
                         (('sea_joint',), [q])) for p, q, s in zip(position, torque, t)]
    inputs[0].references.append((0, ('sea_joint',), [0.05], [0.0], [0.0]))
    start = OfflineController(['sea_joint'], values)
    controller = OfflineController(['sea_joint'], values)
    for tick, key in enumerate(stamps.tolist()):
        if tick == change_at:
            controller.apply({'Kpt': 2.0})
        controller.tick(key, inputs[tick])
    found = controller.sink.found
    commands = series_from_columns(list(found), [found[k] for k in found], ['sea_joint'])
    return start, stamps, inputs, commands


def test_offline_controller_finds_the_tick_a_hidden_change_took_effect_at():
    start, stamps, inputs, recorded = _offline_run(change_at=203)
    assert recorded.stamps.size == 400
    estimate = ScheduledChange({'Kpt': 2.0}, 0, 201, False, 'not shown by controller_state')
    (change,) = resolve_unconfirmed(start, stamps, inputs, [estimate], recorded)
    assert (change.tick, change.confirmed) == (203, True)
    assert 'offline' in change.how and 'tick 201' in change.how


def test_offline_controller_keeps_the_estimate_when_no_tick_reproduces_the_run():
    # A change to the value in force changes nothing: it stays at its estimate.
    start, stamps, inputs, recorded = _offline_run(change_at=None)
    same = ScheduledChange({'Kpt': start.values['Kpt']}, 0, 201, False, 'not shown')
    (change,) = resolve_unconfirmed(start, stamps, inputs, [same], recorded, window=3)
    assert (change.tick, change.confirmed, change.applied) == (201, False, True)
    assert 'the recorded commands show no effect of it up to tick 204' in change.how
    estimate = ScheduledChange({'Kpt': 2.0}, 0, 201, False, 'not shown by controller_state')
    # A change that never reached the recorded controller (its commands are those without
    # it, and with it they would not be): left out of the replay.
    start, stamps, inputs, recorded = _offline_run(change_at=None)
    (change,) = resolve_unconfirmed(start, stamps, inputs, [estimate], recorded)
    assert not change.confirmed and not change.applied
    assert change.how.startswith('left out: the recorded commands are those without it')
    # The recording leaves the offline run at tick 203, but not for this change: it stays.
    start, stamps, inputs, recorded = _offline_run(change_at=203)
    other = ScheduledChange({'Kpt': 3.0}, 0, 201, False, 'not shown by controller_state')
    (change,) = resolve_unconfirmed(start, stamps, inputs, [other], recorded)
    assert (change.tick, change.confirmed) == (201, False)
    assert 'leave the offline run at tick 203' in change.how


def test_faithful_copy_keeps_a_bank_of_several_joints_running_as_the_original():
    """deepcopy copies the bank's views apart from its state matrix; the copy must not."""
    import copy
    from sea_bag.replay_report import faithful_copy
    from sea_core.params import load_parameter_file
    leg = os.path.join(ROOT, 'config', 'valkyrie_leg.yaml')
    values = load_parameter_file(leg, 'sea_control_node')
    joints = values['joints']
    n = len(joints)
    stamps = np.arange(300, dtype=np.int64) * 200_000
    inputs = [TickInputs([], (tuple(joints), 0.01 * np.sin(np.arange(n) + 30.0 * s) * np.ones(n),
                              np.zeros(n), np.zeros(n)),
                         (tuple(joints), 2.0 * np.cos(20.0 * s) * np.ones(n)))
              for s in stamps * 1e-9]
    inputs[0].references.append((0, (), [0.05] * n, [0.0] * n, [0.0] * n))
    original = OfflineController(joints, values)
    for tick in range(100):
        original.tick(int(stamps[tick]), inputs[tick])
    copied, deep = faithful_copy(original), copy.deepcopy(original)
    for tick in range(100, 300):
        for controller in (original, copied, deep):
            controller.tick(int(stamps[tick]), inputs[tick])
    later = [int(stamp) for stamp in stamps[100:]]
    assert all(copied.sink.found[k].tobytes() == original.sink.found[k].tobytes()
               for k in later)
    # What the copy is for: a plain deepcopy drifts from the original.
    assert any(deep.sink.found[k].tobytes() != original.sink.found[k].tobytes() for k in later)


def test_report_files_hold_the_verdict_and_the_table():
    replayed = np.zeros(10)
    replayed[3] = 1e-3
    diffs = compare(_series(np.zeros(10)), _series(replayed), 'current_command', TICKS)
    schedule = schedule_changes(TICKS, [(600_000, {'dob_enabled': True})], _state(4),
                                ['sea_joint'])
    report = report_dict('bag', 'out', diffs, TICKS, 10, schedule, ['Kpi:=300.0'],
                         ['the replay ran with other parameters'], 1.0)
    assert report['identical'] is False and report['signals'][0]['first_tick'] == 3
    assert 'why: the replay ran with other parameters' in report['verdict']
    json.dumps(report)
    text = report_markdown(report)
    assert report['verdict'] in text and '| sea_joint | current_command | 10 | 1 | 3 |' in text
    assert '| dob_enabled = True | 0.0006 | 4 | 0.0008 | yes |' in text


# -- what a bag must hold (fast) -----------------------------------------------------------------

def test_bad_bags_are_one_line_errors(tmp_path):
    from synthetic_bags import synthetic_bag
    with pytest.raises(BagError, match='does not exist'):
        load_recording(str(tmp_path / 'missing'))
    # The analysis' synthetic run: joint_states and controller_state, no spring_torque.
    folder = synthetic_bag(str(tmp_path / 'analysis'), duration=0.01)
    with pytest.raises(ReplayError, match=r'has no /spring_torque message .*not a run of '
                                          'sea_control_node'):
        load_recording(folder)
    mcap = os.path.join(folder, next(name for name in os.listdir(folder)
                                     if name.endswith('.mcap')))
    with open(mcap, 'rb') as stream:
        data = stream.read()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError, match='cut short'):
        load_recording(str(cut))


# -- the replay of a recorded run (process) ------------------------------------------------------

@pytest.fixture(scope='module')
def fig5_bag(tmp_path_factory):
    """The Fig. 5 experiment recorded, 2 s instead of 4.5 (events at the same fractions)."""
    from sea_bringup.experiment import load_experiment, run_experiment
    experiment = load_experiment(FIG5)
    scale = 2.0 / experiment.duration
    experiment = dataclasses.replace(
        experiment, duration=2.0,
        events=tuple(dataclasses.replace(e, at=round(e.at * scale, 4))
                     for e in experiment.events))
    run_dir = tmp_path_factory.mktemp('fig5_replay')
    return run_experiment(experiment, str(run_dir), log=lambda text: None)['bag']


def _replay(*args, timeout=600.0):
    return subprocess.run([os.path.join(ROOT, 'install', 'sea_bag', 'lib', 'sea_bag',
                                        'sea_bag'), 'replay', *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.process
def test_fig5_replays_bit_for_bit(fig5_bag, tmp_path):
    out = tmp_path / 'replay'
    done = _replay(fig5_bag, '-o', str(out))
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    report = json.loads((out / 'report.json').read_text())
    assert report['identical'], report['verdict']
    assert report['verdict'] == f'bit for bit identical over {report["ticks"]} ticks'
    assert report['ticks'] == report['answered'] == 10_000
    assert {row['signal'] for row in report['signals']} == {
        'current_command', 'torque_command', 'disturbance_estimate'}
    # The experiment's two parameter sets: the DOB on, then off with Kpt and Kdt in one
    # atomic change: each where the recorded controller_state shows its DOB switch (a change
    # the state cannot show is placed offline: test_offline_controller_* without ROS).
    changes = report['parameter_changes']
    assert [list(c['values']) for c in changes] == [['dob_enabled'],
                                                    ['dob_enabled', 'Kpt', 'Kdt']]
    assert all(c['confirmed'] for c in changes), changes
    assert 'controller_state shows it' in changes[1]['how']
    assert report['verdict'] in done.stdout
    assert os.path.isfile(out / 'metadata.yaml') and os.path.isfile(out / 'report.md')


@pytest.mark.process
def test_other_gains_differ_open_loop(fig5_bag, tmp_path):
    out = tmp_path / 'kpi300'
    done = _replay(fig5_bag, '-o', str(out), '-p', 'Kpi:=300.0')
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    report = json.loads((out / 'report.json').read_text())
    assert not report['identical']
    command = next(row for row in report['signals'] if row['signal'] == 'current_command')
    # The first reference step (at 0.1 / 4.5 of the run) is where the gain shows first.
    assert command['differing_ticks'] > 1000 and command['max_abs_difference'] > 1.0
    assert 0.04 <= command['first_time_s'] <= 0.05
    assert report['verdict'].startswith(f'differs from tick {command["first_tick"]} ')
    assert report['verdict'].endswith(OPEN_LOOP)
    assert '-p Kpi:=300.0' in report['verdict']
    text = (out / 'report.md').read_text()
    assert OPEN_LOOP in text and 'Kpi:=300.0' in text


@pytest.mark.process
def test_bad_input_exits_2_with_one_line(fig5_bag, tmp_path):
    cut = tmp_path / 'cut.mcap'
    mcap = [name for name in os.listdir(fig5_bag) if name.endswith('.mcap')][0]
    cut.write_bytes((open(os.path.join(fig5_bag, mcap), 'rb').read())[:200_000])
    from synthetic_bags import synthetic_bag
    other = synthetic_bag(str(tmp_path / 'other'), duration=0.01)
    for args, match in (([str(tmp_path / 'missing')], 'does not exist'),
                        ([str(cut)], 'cut short'),
                        ([other], 'has no /spring_torque message'),
                        ([fig5_bag, '-p', 'Kpi'], 'is not NAME:=VALUE'),
                        ([fig5_bag, '-o', str(tmp_path / 'bad'), '-p', 'Kpi:=-5.0'],
                         'Kpi = -5.0 is out of range')):
        done = _replay(*args, timeout=120.0)
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 2, (args, done.stderr)
        assert len(lines) == 1 and lines[0].startswith('sea_bag replay: error: '), lines
        assert match in lines[0], lines
