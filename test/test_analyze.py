"""sea_analyze (package sea_analysis): the analysis of a recorded run, read from the bag alone.

Two kinds of bags:

- one real run, recorded once per test session: ``sea_experiment`` plays
  config/experiments/fig5.yaml in lockstep (both nodes and sea_record as processes, about a
  minute), and ``sea_analyze`` runs on it as a user runs it, found where ``ros2 run`` looks
  (``SEA_TEST_FIG5_RUN=<run folder>`` takes a copy of an earlier recording instead);
- small synthetic bags written here (sea_bagfile's writer, messages serialized by rclpy) from the
  discrete closed loop of sea_core.closed_loop.simulate: a reference step, an external-torque
  step and a DOB switch in one run, and the malformed bags of the error cases.

The Fig. 5 rise times are checked against the paper's values (sea_core.fig5.PAPER_RISE_TIMES)
within 3 % (the issue's acceptance). fig5.yaml runs the derivative filters at 500 Hz, nearer
the paper's filter-free equations than the 250 Hz default: with the DOB the loop then rises
in 40.8 ms (2.9 % below the paper's 42 ms; at 250 Hz 40.2 ms, 4.3 % below), the model (15)
with the same filters predicts the same, and the paper's filter-free (15) gives 41.6 ms.
"""

from __future__ import annotations

import ast
import glob
import json
import math
import os
import pathlib
import shutil
import subprocess
import warnings

import numpy as np
import pytest
import yaml

from ros_harness import ROOT
from sea_bringup.processes import executable
from sea_core.fig5 import PAPER_RISE_TIMES
from synthetic_bags import OTHER_JOINT, PERIOD, SYNTHETIC, old_layout_bag, \
    synthetic_bag as _synthetic_bag
FIG5_LABELS = ['no DOB', 'DOB', 'no DOB, Kpt = 5']
# Measured rise time against the paper's (the acceptance: 3 %).
PAPER_TOLERANCE = {'no DOB': 0.03, 'DOB': 0.03, 'no DOB, Kpt = 5': 0.03}
TABLE_HEADER = ('| experiment | metric | paper | ours without DOB | ours with DOB | '
                'model prediction |')


def _analyze(*args, timeout=300.0) -> subprocess.CompletedProcess:
    return subprocess.run([executable('sea_analysis', 'sea_analyze'), *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def _lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


def _squeezed(line: str) -> str:
    return ' '.join(line.split())


# -- the recorded Fig. 5 run -------------------------------------------------------------------

@pytest.fixture(scope='session')
def fig5_run(tmp_path_factory) -> pathlib.Path:
    """Run folder of one recorded fig5.yaml run (the bag in ``<run>/bag``).

    ``SEA_TEST_FIG5_RUN=<run folder>`` analyses a copy of an earlier recording instead (a
    ``fig5_<time>`` folder of ``sea_experiment config/experiments/fig5.yaml``).
    """
    earlier = os.environ.get('SEA_TEST_FIG5_RUN')
    if earlier:
        out = tmp_path_factory.mktemp('fig5_recorded')
        run = out / os.path.basename(os.path.normpath(earlier))
        shutil.copytree(os.path.join(earlier, 'bag'), run / 'bag')
        if os.path.isfile(os.path.join(earlier, 'experiment.yaml')):
            shutil.copy(os.path.join(earlier, 'experiment.yaml'), run / 'experiment.yaml')
        return run
    # The recording is the fixture, not the subject: a run the runner itself fails (seen on a
    # 2-core machine under a load of 8: a timeout waiting for the joint states, a division by
    # a zero sample period in sea_bringup.session) is run once more, and said so.
    for attempt in (1, 2):
        out = tmp_path_factory.mktemp('fig5_recorded')
        done = subprocess.run(
            [executable('sea_bringup', 'sea_experiment'),
             os.path.join(ROOT, 'config', 'experiments', 'fig5.yaml'), '--output-dir',
             str(out)], capture_output=True, text=True, timeout=600.0)
        if done.returncode == 0 or attempt == 2:
            break
        last = (_lines(done.stderr) or ['no output'])[-1]
        warnings.warn(f'sea_experiment failed (exit code {done.returncode}: {last}); '
                      'recording once more')
    assert done.returncode == 0, done.stdout + done.stderr
    runs = glob.glob(str(out / 'fig5_*'))
    assert len(runs) == 1, runs
    run = pathlib.Path(runs[0])
    assert (run / 'bag' / 'metadata.yaml').is_file()
    return run


@pytest.fixture(scope='session')
def fig5_analysis(fig5_run):
    """``sea_analyze <run>/bag`` with the default output folder: (process, metrics)."""
    done = _analyze(fig5_run / 'bag')
    assert done.returncode == 0, done.stdout + done.stderr
    with open(fig5_run / 'metrics.json', encoding='utf-8') as stream:
        metrics = json.load(stream)
    return done, metrics


def _segment(metrics, label):
    found = [s for s in metrics['segments'] if s['label'] == label]
    assert len(found) == 1, [s['label'] for s in metrics['segments']]
    return found[0]


@pytest.mark.process
def test_fig5_segments_are_found_with_their_parameters(fig5_analysis):
    _, metrics = fig5_analysis
    assert metrics['experiment'] == 'fig5'
    assert [s['label'] for s in metrics['segments']] == FIG5_LABELS
    assert [s['reference_step_rad'] for s in metrics['segments']] == \
        pytest.approx([0.05, -0.05, 0.05])
    assert [s['step_time_s'] for s in metrics['segments']] == pytest.approx([0.1, 1.6, 3.1])
    # Each ends at the parameter change after it (the run's last at the end of the data).
    assert [s['ended_by'] for s in metrics['segments']] == ['parameters', 'parameters',
                                                            'end of data']
    assert [s['parameters']['dob_enabled'] for s in metrics['segments']] == [False, True, False]
    last = metrics['segments'][2]
    assert last['parameters']['Kpt'] == 5.0 and last['parameters']['Kdt'] == 0.0355
    assert last['parameter_sources']['Kpt'] == '/parameter_events'
    assert last['parameter_sources']['dob_enabled'] == 'controller_state'
    # The run lifts the current limit at start: not in the bag; the runner's experiment.yaml
    # beside it says so.
    assert last['parameter_sources']['current_limit'] == 'experiment.yaml'
    assert last['parameters']['current_limit'] == 100000.0
    assert all(s['saturated_ticks'] == 0 for s in metrics['segments'])


@pytest.mark.process
@pytest.mark.parametrize('label', FIG5_LABELS)
def test_fig5_measured_rise_time_matches_the_paper(fig5_analysis, label):
    segment = _segment(fig5_analysis[1], label)
    paper = PAPER_RISE_TIMES[label]
    assert segment['paper_rise_time_s'] == paper
    assert segment['rise_time_s'] == pytest.approx(paper, rel=PAPER_TOLERANCE[label])


@pytest.mark.process
@pytest.mark.parametrize('label', FIG5_LABELS)
def test_fig5_model_prediction_beside_the_measurement(fig5_analysis, label):
    segment = _segment(fig5_analysis[1], label)
    # The model with the controller's filters, for the segment's parameters: the measurement.
    assert segment['model_rise_time_s'] == pytest.approx(segment['rise_time_s'], rel=0.03)
    # The paper's filter-free model (15): the paper's number.
    assert segment['model_no_filters_rise_time_s'] == \
        pytest.approx(PAPER_RISE_TIMES[label], rel=0.03)
    # The measured output follows the model closely: within 1 % of the step, RMS.
    assert segment['model_rms_error_rad'] < 0.01 * abs(segment['reference_step_rad'])


@pytest.mark.process
def test_fig5_desired_rise_time_comes_from_eq_13(fig5_analysis):
    for segment in fig5_analysis[1]['segments']:
        assert segment['desired_rise_time_s'] == pytest.approx(PAPER_RISE_TIMES['desired'],
                                                               rel=0.03)
        assert segment['paper_desired_rise_time_s'] == PAPER_RISE_TIMES['desired']


@pytest.mark.process
def test_fig5_outputs_are_written_and_the_table_printed(fig5_run, fig5_analysis):
    done, metrics = fig5_analysis
    report = (fig5_run / 'report.md').read_text(encoding='utf-8')
    assert any(_squeezed(line).startswith(TABLE_HEADER) for line in report.splitlines())
    with open(fig5_run / 'analysis.png', 'rb') as stream:
        assert stream.read(8) == b'\x89PNG\r\n\x1a\n'
    assert metrics['table']['header'][:6] == ['experiment', 'metric', 'paper',
                                              'ours without DOB', 'ours with DOB',
                                              'model prediction']
    # The table comes last on stdout: header, rule, and one row per metric.
    out = _lines(done.stdout)
    rows = len(metrics['table']['rows'])
    assert _squeezed(out[-rows - 2]).startswith(TABLE_HEADER)
    assert all(line.startswith('|') for line in out[-rows - 2:])
    # Warnings (the controller's sensor timeouts of a loaded machine, say) are one line each.
    assert all(line.startswith('sea_analyze: warning: ') for line in _lines(done.stderr))
    with open(fig5_run / 'bag' / 'metadata.yaml', encoding='utf-8') as stream:
        count = yaml.safe_load(stream)['rosbag2_bagfile_information']['message_count']
    assert metrics['reading']['messages_in_bag'] == count
    assert metrics['cut_short'] is False


@pytest.mark.process
def test_fig5_a_file_cut_at_60_percent_gives_the_first_segments(fig5_run, fig5_analysis,
                                                                tmp_path):
    # What kill -9 of the recorder leaves: no metadata.yaml, the .mcap without its end.
    source = fig5_run / 'bag' / 'bag_0.mcap'
    data = source.read_bytes()
    bag = tmp_path / 'fig5_20000101_000000' / 'bag'
    bag.mkdir(parents=True)
    (bag / 'bag_0.mcap').write_bytes(data[:int(0.6 * len(data))])
    # No experiment.yaml: the start parameters no topic carries (fig5.yaml's 500 Hz
    # derivative filters) come from the recorder's snapshot in the bag, which the cut keeps.
    done = _analyze(bag, '--output-dir', tmp_path / 'out')
    assert done.returncode == 0, done.stderr
    warnings = _lines(done.stderr)
    assert any('was cut short' in line for line in warnings), warnings
    assert all(line.startswith('sea_analyze: warning: ') for line in warnings), warnings
    with open(tmp_path / 'out' / 'metrics.json', encoding='utf-8') as stream:
        cut = json.load(stream)
    full = fig5_analysis[1]
    assert cut['cut_short'] is True
    assert 0.4 * full['end_time_s'] < cut['end_time_s'] < 0.8 * full['end_time_s']
    assert [s['label'] for s in cut['segments']] == FIG5_LABELS[:len(cut['segments'])]
    assert len(cut['segments']) >= 2
    # The first segment lies whole in the readable part: the same numbers as the full bag's.
    first, whole = cut['segments'][0], full['segments'][0]
    for key in ('rise_time_s', 'overshoot_percent', 'settling_time_s',
                'steady_state_error_rad', 'rms_error_vs_desired_rad', 'model_rise_time_s'):
        assert first[key] == whole[key], key
    # The last one ends with the data.
    assert cut['segments'][-1]['ended_by'] == 'end of data'
    assert (tmp_path / 'out' / 'report.md').is_file()


@pytest.mark.process
def test_reading_speed_over_the_whole_bag(fig5_run, capsys):
    """Messages per second over the recorded bag, printed (a speed is not asserted)."""
    from sea_analysis.analyze import analyse
    summary = analyse(str(fig5_run / 'bag'))
    reading = summary['reading']
    assert reading['messages_in_bag'] > reading['messages_decoded'] > 0
    line = (f'sea_analyze read {reading["messages_in_bag"]} messages '
            f'({reading["messages_decoded"]} decoded, {reading["bytes"] / 1e6:.1f} MB) in '
            f'{reading["seconds"]:.2f} s: {reading["messages_per_second"]:.0f} messages/s, '
            f'{reading["decoded_per_second"]:.0f} decoded/s')
    with capsys.disabled():
        print('\n' + line)


# -- a recorded run of several joints ------------------------------------------------------------

LEG_EXPERIMENT = """experiment:
  name: leg
  params_file: {params}
  duration: 0.8
  events:
    - {{at: 0.1, reference: 0.05, joint: knee, label: knee up}}
    - {{at: 0.4, set: {{Kpi: 150.0}}, joint: hip_pitch}}
    - {{at: 0.5, reference: -0.02, joint: hip_pitch, label: hip down}}
"""


@pytest.mark.process
def test_a_recorded_leg_run_addresses_its_joints_and_is_analysed_per_joint(tmp_path):
    """config/valkyrie_leg.yaml (six joints) played by sea_experiment with events that address
    one joint each, recorded, then sea_analyze: each joint's segments, by name."""
    path = tmp_path / 'leg.yaml'
    path.write_text(LEG_EXPERIMENT.format(params=os.path.join(ROOT, 'config',
                                                              'valkyrie_leg.yaml')))
    done = subprocess.run([executable('sea_bringup', 'sea_experiment'), str(path),
                           '--output-dir', str(tmp_path)], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    (run,) = glob.glob(str(tmp_path / 'leg_*'))
    analysed = _analyze(os.path.join(run, 'bag'))
    assert analysed.returncode == 0, analysed.stderr
    with open(os.path.join(run, 'metrics.json'), encoding='utf-8') as stream:
        metrics = json.load(stream)
    assert metrics['joints'] == ['hip_yaw', 'hip_roll', 'hip_pitch', 'knee', 'ankle_pitch',
                                 'ankle_roll']
    steps = {(s['joint'], s['label'], s['kind']) for s in metrics['segments']}
    assert steps == {('knee', 'knee up', 'reference'), ('hip_pitch', 'hip down', 'reference')}
    knee = next(s for s in metrics['segments'] if s['joint'] == 'knee')
    hip = next(s for s in metrics['segments'] if s['joint'] == 'hip_pitch')
    assert knee['reference_step_rad'] == pytest.approx(0.05)
    assert hip['reference_step_rad'] == pytest.approx(-0.02)
    # hip_pitch.Kpi set through the parameter service before its step, as controller_state
    # reports it; knee's own Kpi from the file (valkyrie_leg.yaml).
    assert hip['parameters']['Kpi'] == 150.0 and hip['parameter_sources']['Kpi'] == \
        'controller_state'
    leg = yaml.safe_load(open(os.path.join(ROOT, 'config', 'valkyrie_leg.yaml')))
    knee_file = leg['sea_control_node']['ros__parameters']['knee']
    assert knee['parameters']['Kpi'] == knee_file['Kpi']
    assert knee['parameters']['nominal.k'] == knee_file['nominal']['k']
    assert metrics['per_joint']['knee']['plant']['k'] == knee_file['nominal']['k']
    # Each joint settles at its own reference (the DOB on, no external torque).
    for segment in (knee, hip):
        assert abs(segment['steady_state_error_rad']) < 0.05 * abs(segment['reference_step_rad'])
    for joint in metrics['joints']:
        assert os.path.isfile(os.path.join(run, f'analysis_{joint}.png'))
    assert os.path.getsize(os.path.join(run, 'analysis_knee.png')) > 10_000


# -- synthetic bags ----------------------------------------------------------------------------

@pytest.fixture(scope='module')
def synthetic(tmp_path_factory) -> pathlib.Path:
    return _synthetic_bag(tmp_path_factory.mktemp('synthetic') / 'steps_20000101_000000'
                          / 'bag')


def test_synthetic_run_reference_and_torque_steps(synthetic):
    from sea_analysis.analyze import analyse
    summary = analyse(str(synthetic))
    assert summary['experiment'] == 'steps'
    segments = summary['segments']
    assert [(s['kind'], s['label'], s['ended_by']) for s in segments] == [
        ('reference', 'DOB', 'external_torque'),
        ('external_torque', 'DOB', 'parameters'),
        ('reference', 'no DOB', 'end of data')]
    ref, push, back = segments
    assert ref['reference_step_rad'] == pytest.approx(0.05)
    assert push['torque_step_N_m'] == pytest.approx(2.0)
    assert back['reference_step_rad'] == pytest.approx(-0.05)
    # The torque step's target is the desired impedance's deflection tau / Kpi (eq. 12).
    assert push['target_rad'] == pytest.approx(0.05 + 2.0 / 100.0)
    assert push['end_s'] == pytest.approx(SYNTHETIC['dob_off'])
    # The current limit declared at start came through /parameter_events.
    assert ref['parameters']['current_limit'] == 1.0e5
    assert ref['parameter_sources']['current_limit'] == '/parameter_events (declared)'
    # The discrete loop follows the model with the controller's filters (README: 0.3 % of
    # the step), so the rise times agree closely; with the DOB the 2 N*m push is rejected
    # toward the desired compliance.
    for segment in (ref, push):
        assert segment['rise_time_s'] == pytest.approx(segment['model_rise_time_s'], rel=0.01)
        assert segment['model_rms_error_rad'] < 0.005 * abs(segment['target_rad'] -
                                                             segment['base_rad'])
    assert ref['rise_time_s'] == pytest.approx(0.0402, rel=0.02)
    assert back['rise_time_s'] is None      # the no-DOB step does not reach 90 % in 0.4 s
    assert any('did not reach 90 %' in note for note in back['notes'])
    assert back['model_rms_error_rad'] < 0.005 * 0.05


def test_synthetic_run_labels_and_start_parameters_from_experiment_yaml(synthetic, tmp_path):
    from sea_analysis.analyze import analyse
    copy = tmp_path / 'run' / 'bag'
    shutil.copytree(synthetic, copy)
    (tmp_path / 'run' / 'experiment.yaml').write_text(yaml.safe_dump({
        'experiment': {'name': 'pushes', 'events': [
            {'at': 0.05, 'reference': 0.05, 'label': 'up'},
            {'at': 1.1, 'reference': 0.0, 'label': 'down'}]},
        'resolved': {'sea_control_node': {'Kpi': 100.0, 'wq': 188.5,
                                          'nominal': {'JL': 0.15}},
                     'sea_plant_sim_node': {'plant': {'JL': 0.15}}}}))
    summary = analyse(str(copy))
    assert summary['experiment'] == 'pushes'
    assert [s['label'] for s in summary['segments']] == ['up', 'DOB', 'down']
    first = summary['segments'][0]
    assert first['parameter_sources']['wq'] == 'experiment.yaml'
    assert first['parameter_sources']['nominal.JL'] == 'experiment.yaml'
    assert summary['plant_source'] == 'experiment.yaml'


@pytest.mark.process
def test_synthetic_bag_plot_and_report_for_any_bag(synthetic, tmp_path):
    done = _analyze(synthetic, '--output-dir', tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ''
    report = (tmp_path / 'report.md').read_text(encoding='utf-8')
    assert 'external torque' in report or '+2 N*m torque' in report
    assert (tmp_path / 'analysis.png').stat().st_size > 10_000
    with open(tmp_path / 'metrics.json', encoding='utf-8') as stream:
        json.load(stream)      # strict JSON: no NaN


@pytest.mark.process
def test_two_joints_give_a_plot_each_and_the_joint_in_the_table(two_joints, tmp_path):
    done = _analyze(two_joints, '--output-dir', tmp_path)
    assert done.returncode == 0, done.stderr
    for joint in JOINTS:
        assert (tmp_path / f'analysis_{joint}.png').stat().st_size > 10_000
        assert f'| legs ({joint}): DOB (+' in done.stdout
    assert not (tmp_path / 'analysis.png').exists()
    report = (tmp_path / 'report.md').read_text(encoding='utf-8')
    assert '## Joint hip' in report and '](analysis_knee.png)' in report
    with open(tmp_path / 'metrics.json', encoding='utf-8') as stream:
        metrics = json.load(stream)
    assert metrics['joints'] == list(JOINTS)
    assert {s['joint'] for s in metrics['segments']} == set(JOINTS)
    assert all(row[0].startswith(('legs (hip)', 'legs (knee)'))
               for row in metrics['table']['rows'])


def test_the_study_report_shows_each_joints_plot(two_joints, tmp_path):
    from sea_analysis.analyze import analyse, write_outputs
    from sea_bringup.study import study_markdown
    summary = analyse(str(two_joints))
    paths = write_outputs(summary, str(tmp_path / 'legs'))
    text = study_markdown([{'name': 'legs', 'title': 'Legs', 'run_dir': str(tmp_path / 'legs'),
                            'seconds': 1.0, 'summary': summary, 'paths': paths}], str(tmp_path))
    assert '](legs/analysis_hip.png)' in text and '](legs/analysis_knee.png)' in text
    assert '](legs/analysis.png)' not in text


def test_a_torque_that_changes_every_sample_is_no_step():
    from sea_analysis.recorded_run import RecordedRun
    from sea_analysis.segments import find_steps
    t = np.arange(5000) * PERIOD
    empty = {'time': np.array([]), 'position': np.array([])}
    run = RecordedRun(
        joint_states={'time': t, 'position': np.zeros_like(t)},
        controller_state={'time': t, 'reference_position': np.zeros_like(t),
                          'kpi': np.full_like(t, 100.0), 'kdi': np.full_like(t, 7.36),
                          'dob_enabled': np.ones_like(t, dtype=bool),
                          'saturated': np.zeros_like(t, dtype=bool)},
        impedance_reference=empty,
        external_torque={'time': t, 'torque': np.sin(2 * math.pi * 3.0 * t)},
        parameter_changes=[], log=[], topics={}, joint_name='j', cut_short=False, warnings=[],
        messages_read=0, messages_decoded=0, bytes_read=0, seconds=1.0)
    assert find_steps(run) == []
    run.external_torque['torque'] = np.where(t >= 0.5, 1.5, 0.0)
    steps = find_steps(run)
    assert [(s.kind, s.time, s.size) for s in steps] == [('external_torque',
                                                          pytest.approx(0.5), 1.5)]


# -- several joints -----------------------------------------------------------------------------

JOINTS = ('hip', 'knee')


@pytest.fixture(scope='module')
def two_joints(tmp_path_factory) -> pathlib.Path:
    return _synthetic_bag(tmp_path_factory.mktemp('joints') / 'legs_20000101_000000' / 'bag',
                          joints=JOINTS)


def test_every_joint_is_analysed_on_its_own_by_name(two_joints, synthetic):
    from sea_analysis.analyze import analyse
    summary = analyse(str(two_joints))
    assert summary['joints'] == list(JOINTS) and 'joint' not in summary
    assert set(summary['per_joint']) == set(JOINTS)
    assert summary['per_joint']['knee']['plant_source'] == \
        analyse(str(synthetic))['plant_source']
    by_joint = {joint: [s for s in summary['segments'] if s['joint'] == joint]
                for joint in JOINTS}
    # hip runs SYNTHETIC (its DOB switched off by hip.dob_enabled at 1.0 s); knee steps twice
    # as far with Kpi = 200 and keeps its DOB: hip's parameter change does not cut knee's
    # segments, and controller_state (in the reverse order) is read by name.
    assert [(s['kind'], s['label'], s['ended_by']) for s in by_joint['hip']] == [
        ('reference', 'DOB', 'external_torque'),
        ('external_torque', 'DOB', 'parameters'),
        ('reference', 'no DOB', 'end of data')]
    assert [(s['kind'], s['label'], s['ended_by']) for s in by_joint['knee']] == [
        ('reference', 'DOB', 'external_torque'),
        ('external_torque', 'DOB', 'reference'),
        ('reference', 'DOB', 'end of data')]
    knee_up = by_joint['knee'][0]
    assert knee_up['reference_step_rad'] == pytest.approx(0.05 * OTHER_JOINT['scale'])
    assert by_joint['knee'][2]['reference_step_rad'] == pytest.approx(
        -0.05 * OTHER_JOINT['scale'])
    assert knee_up['parameters']['Kpi'] == OTHER_JOINT['Kpi']
    # knee.current_limit declared at start reached knee's segments as current_limit.
    assert knee_up['parameters']['current_limit'] == 1.0e5
    assert knee_up['parameter_sources']['current_limit'] == '/parameter_events (declared)'
    # The closed loop is the one of a single joint: the same numbers as the one-joint bag.
    one = analyse(str(synthetic))['segments']
    for mine, alone in zip(by_joint['hip'], one):
        assert mine['rise_time_s'] == alone['rise_time_s']
        assert mine['model_rms_error_rad'] == alone['model_rms_error_rad']
    assert knee_up['rise_time_s'] == pytest.approx(knee_up['model_rise_time_s'], rel=0.01)
    assert {row[0].split(':')[0] for row in summary['_rows']} == {'legs (hip)', 'legs (knee)'}


def test_one_joint_asked_for_keeps_the_one_joint_keys(two_joints, synthetic):
    from sea_analysis.analyze import analyse
    alone = analyse(str(synthetic))
    knee = analyse(str(two_joints), joint='knee')
    assert list(knee) == list(alone)
    assert knee['joint'] == 'knee' and alone['joint'] == 'sea_joint'
    both = [s for s in analyse(str(two_joints))['segments'] if s['joint'] == 'knee']
    assert [s['rise_time_s'] for s in knee['segments']] == [s['rise_time_s'] for s in both]
    assert all('joint' not in s for s in knee['segments'])


def test_labels_and_start_parameters_of_one_joint_from_experiment_yaml(two_joints, tmp_path):
    from sea_analysis.analyze import analyse
    copy = tmp_path / 'legs_20000101_000000' / 'bag'
    shutil.copytree(two_joints, copy)
    (copy.parent / 'experiment.yaml').write_text(yaml.safe_dump({
        'experiment': {'name': 'legs', 'events': [
            {'at': 0.05, 'reference': 0.1, 'label': 'knee up', 'joint': 'knee'},
            {'at': 1.1, 'reference': 0.0, 'label': 'down'}],
            'report': [{'metric': 'rise_time_s', 'with': 'knee up', 'joint': 'knee'}]},
        'resolved': {'sea_control_node': {'joints': ['hip', 'knee'], 'knee': {'wq': 150.0},
                                          'hip': {'wq': 188.5}},
                     'sea_plant_sim_node': {'knee': {'plant': {'JL': 0.15}}}}}))
    summary = analyse(str(copy))
    labels = {joint: [s['label'] for s in summary['segments'] if s['joint'] == joint]
              for joint in JOINTS}
    assert labels == {'hip': ['DOB', 'DOB', 'down'], 'knee': ['knee up', 'DOB', 'down']}
    knee = next(s for s in summary['segments'] if s['joint'] == 'knee')
    assert knee['parameters']['wq'] == 150.0
    assert knee['parameter_sources']['wq'] == 'experiment.yaml'
    assert summary['per_joint']['knee']['plant_source'] == 'experiment.yaml'
    # The report row is knee's only: one row, named by the joint.
    assert [row[0] for row in summary['paper_table']['rows']] == ['legs (knee)']
    assert not any('no segment labelled' in w for w in summary['warnings'])


def test_joint_arrays_equal_mcap_ros2_message_by_message(two_joints):
    """The per-joint columns against the independent reader, decoded message by message."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from sea_analysis.recorded_run import locate_bag, read_run
    run = read_run(locate_bag(str(two_joints)))
    expected = {joint: {'js': [], 'cs': [], 'ext': []} for joint in JOINTS}
    with open(two_joints / 'bag_0.mcap', 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(
                topics=['/joint_states', '/controller_state', '/external_torque']):
            for n, joint in enumerate(msg.name):
                if channel.topic == '/joint_states':
                    expected[joint]['js'].append((msg.position[n], msg.effort[n]))
                elif channel.topic == '/controller_state':
                    expected[joint]['cs'].append((msg.current_command[n], msg.kpi[n],
                                                  msg.dob_enabled[n]))
                else:
                    expected[joint]['ext'].append(msg.torque[n])
    for joint in JOINTS:
        view = run.for_joint(joint)
        js, cs = view.joint_states, view.controller_state
        assert np.array_equal(np.column_stack([js['position'], js['effort']]),
                              np.array(expected[joint]['js']))
        assert np.array_equal(np.column_stack([cs['current_command'], cs['kpi'],
                                               cs['dob_enabled']]),
                              np.array(expected[joint]['cs'], dtype=float))
        assert cs['dob_enabled'].dtype == bool
        assert np.array_equal(view.external_torque['torque'], np.array(expected[joint]['ext']))
    # The references: the first without names (the controller's joints, knee then hip).
    assert run.for_joint('knee').impedance_reference['position'].tolist() == \
        pytest.approx([0.05 * OTHER_JOINT['scale'], 0.0])
    assert run.for_joint('hip').impedance_reference['position'].tolist() == \
        pytest.approx([0.05, 0.0])


def test_parameters_seen_per_joint():
    from sea_analysis.recorded_run import joint_parameters
    values = {'knee.Kpi': 300.0, 'hip.Kpi': 50.0, 'knee.nominal.k': 5000.0,
              'control_rate_hz': 1000.0, 'joints': ['hip', 'knee']}
    assert joint_parameters(values, 'knee', ['hip', 'knee']) == {
        'Kpi': 300.0, 'nominal.k': 5000.0, 'control_rate_hz': 1000.0,
        'joints': ['hip', 'knee']}
    assert joint_parameters({'Kpi': 1.0}, 'sea_joint', ['sea_joint']) == {'Kpi': 1.0}


def test_a_reference_naming_one_joint_leaves_the_others(tmp_path):
    from rclpy.serialization import serialize_message

    from sea_analysis.recorded_run import locate_bag, read_run
    from sea_msgs.msg import ImpedanceReference
    folder = _synthetic_bag(tmp_path / 'run' / 'bag', duration=0.05, joints=JOINTS,
                            topics=['/joint_states', '/controller_state'])
    from synthetic_bags import _writer
    extra = tmp_path / 'refs'
    writer = _writer(extra, ['/impedance_reference'])
    for n, msg in enumerate([
            ImpedanceReference(name=['knee'], position=[0.2]),
            ImpedanceReference(name=['hip', 'elbow'], position=[0.3, 0.1]),
            ImpedanceReference(name=['hip', 'knee'], position=[float('nan'), 0.4]),
            ImpedanceReference(name=['hip', 'knee'], position=[0.5]),          # too short
            ImpedanceReference(position=[0.6, 0.7], feedforward_torque=[1.0, 2.0])]):
        msg.header.stamp.nanosec = 1_000_000 * (n + 1)
        writer.write('/impedance_reference', 0, 0, serialize_message(msg))
    writer.close()
    shutil.copy(extra / 'refs_0.mcap', folder / 'refs_0.mcap')
    os.remove(folder / 'metadata.yaml')
    run = read_run(locate_bag(str(folder)))
    hip, knee = (run.for_joint(j).impedance_reference for j in JOINTS)
    # The controller's joints are knee, hip (controller_state's order).
    assert hip['position'].tolist() == [0.3, 0.7]
    assert hip['feedforward_torque'].tolist() == [0.0, 2.0]
    assert knee['position'].tolist() == [0.2, 0.4, 0.6]
    assert knee['time'].tolist() == pytest.approx([1e-3, 3e-3, 5e-3])
    assert any("joint(s) elbow" in w for w in run.warnings)


def test_joints_that_differ_between_topics_or_are_missing_are_one_line_errors(tmp_path):
    from sea_analysis.analyze import analyse
    from sea_analysis.recorded_run import BagError
    other = _synthetic_bag(tmp_path / 'a' / 'bag', duration=0.02, joints=JOINTS,
                           state_names=('hip', 'ankle'))
    with pytest.raises(BagError) as error:
        analyse(str(other))
    assert str(error.value) == ('/controller_state names the joints hip, ankle but '
                                '/joint_states hip, knee: the topics must name the same joints')
    fine = _synthetic_bag(tmp_path / 'b' / 'bag', duration=0.02, joints=JOINTS)
    with pytest.raises(BagError, match=r"^the bag has no joint 'ankle' \(joints of "
                                       r"/joint_states: hip, knee\)$"):
        analyse(str(fine), joint='ankle')


@pytest.mark.parametrize('topic, expected', [
    ('/spring_torque', "/spring_torque in '.*' has type sea_msgs/msg/SpringTorque, expected "
                       'sea_msgs/msg/JointTorque: the bag was recorded before the joint arrays'),
    ('/controller_state', "/controller_state in '.*' has the one-joint layout of "
                          r'sea_msgs/msg/ControllerState \(no name\[\]\): the bag was recorded '
                          'before the joint arrays')])
def test_a_bag_of_before_the_joint_arrays_is_a_one_line_error(tmp_path, topic, expected):
    from sea_analysis.analyze import analyse
    from sea_analysis.recorded_run import BagError
    with pytest.raises(BagError, match='^' + expected) as error:
        analyse(old_layout_bag(tmp_path / 'old' / 'bag', topic))
    assert '\n' not in str(error.value)


# -- a user's mistakes: one line, exit code 2 --------------------------------------------------

def _only(tmp_path, topic):
    return _synthetic_bag(tmp_path / 'only' / 'bag', topics=[topic], duration=0.1)


@pytest.mark.process
@pytest.mark.parametrize('case', ['missing folder', 'folder without a bag', 'empty file',
                                  'not MCAP', 'metadata lists a missing file',
                                  'no controller_state', 'no joint_states', 'no such joint',
                                  'recorded before the joint arrays'])
def test_bad_bag_is_one_line_error_exit_2(tmp_path, case):
    options = []
    if case == 'missing folder':
        path, expected = tmp_path / 'nope', 'does not exist'
    elif case == 'folder without a bag':
        path, expected = tmp_path / 'empty_folder', 'neither metadata.yaml nor an .mcap'
        path.mkdir()
    elif case == 'empty file':
        path, expected = tmp_path / 'bag_0.mcap', 'is empty (0 bytes)'
        path.write_bytes(b'')
    elif case == 'not MCAP':
        path, expected = tmp_path / 'bag_0.mcap', 'is not an MCAP file'
        path.write_text('rosbag2_bagfile_information: {}\n' * 20)
    elif case == 'metadata lists a missing file':
        path = tmp_path / 'bag'
        path.mkdir()
        (path / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': {
            'storage_identifier': 'mcap', 'relative_file_paths': ['bag_0.mcap']}}))
        expected = "lists 'bag_0.mcap', which is not in"
    elif case == 'no controller_state':
        path, expected = _only(tmp_path, '/joint_states'), 'has no topic /controller_state'
    elif case == 'no joint_states':
        path, expected = _only(tmp_path, '/controller_state'), 'has no topic /joint_states'
    elif case == 'no such joint':
        path = _synthetic_bag(tmp_path / 'two' / 'bag', duration=0.02, joints=('hip', 'knee'))
        options, expected = ['--joint', 'ankle'], "the bag has no joint 'ankle'"
    else:
        path = old_layout_bag(tmp_path / 'old' / 'bag', '/spring_torque')
        expected = 'has type sea_msgs/msg/SpringTorque, expected sea_msgs/msg/JointTorque'
    done = _analyze(path, *options)
    lines = _lines(done.stderr)
    assert done.returncode == 2, done.stdout + done.stderr
    assert len(lines) == 1, lines
    assert lines[0].startswith('sea_analyze: error: ') and expected in lines[0], lines
    assert 'Traceback' not in done.stderr and done.stdout == ''


@pytest.mark.process
def test_bad_output_dir_is_one_line_error_exit_2(synthetic, tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('')
    done = _analyze(synthetic, '--output-dir', blocker / 'out')
    lines = _lines(done.stderr)
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith('sea_analyze: error: cannot write into ')


#: Run in a fresh interpreter where ``import rclpy`` fails (``sys.modules['rclpy'] = None``):
#: the bag library and the analysis import, analyse a bag, and load no message package.
_WITHOUT_RCLPY = '''
import json, sys
sys.modules['rclpy'] = None
import sea_bagfile.reader, sea_bagfile.columnar, sea_bagfile.writer
from sea_analysis.analyze import analyse
summary = analyse(sys.argv[1])
loaded = sorted(m for m in sys.modules if m.split('.')[0].endswith('_msgs')
                or m.split('.')[0] == 'rclpy' and sys.modules[m] is not None)
print(json.dumps({'segments': [s['label'] for s in summary['segments']], 'loaded': loaded}))
'''


@pytest.mark.process
def test_analysis_runs_without_rclpy(synthetic):
    import sys
    from sea_analysis.analyze import analyse
    expected = [s['label'] for s in analyse(str(synthetic))['segments']]
    done = subprocess.run([sys.executable, '-c', _WITHOUT_RCLPY, str(synthetic)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result == {'segments': expected, 'loaded': []}
    assert len(expected) >= 2


def test_sea_analysis_imports_no_rclpy():
    sources = sorted((pathlib.Path(ROOT) / 'sea_analysis').rglob('*.py')) + \
        sorted((pathlib.Path(ROOT) / 'sea_bagfile').rglob('*.py'))
    assert sources
    offending = []
    for path in sources:
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ''] if isinstance(node, ast.ImportFrom) else []
            offending += [f'{path.name}: {name}' for name in names
                          if name.split('.')[0] == 'rclpy' or name.endswith('_msgs')
                          or '_msgs.' in name]
    assert not offending, offending
