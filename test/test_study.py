"""The paper's Figs. 6-9 end to end: ``sea_study`` runs, records and analyses each experiment.

One study per test session (``sea_study`` on config/experiments/fig6-9.yaml, about 60,000
lockstep steps: several minutes on 2 cores), then:

- Figs. 6 and 7: the DOB removes at least 80 % of the steady-state error the run without it
  has (the friction of config/testbed_calibration.yaml);
- Figs. 8 and 9: the felt-torque peak and the loop width are reported for both DOB states
  beside the paper's, and the no-DOB numbers land on the paper's (what the calibration aimed
  at, now over ROS and from the bag);
- the study's report.md holds the table of every experiment, each run folder its files;
- a recorded lockstep run equals the offline player (sea_bringup.offline) sample for sample
  up to the first parameter change: both are the same loop.

``SEA_TEST_STUDY=<study folder>`` checks an earlier study instead of running one.
"""

import glob
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

from ros_harness import ROOT
from sea_bringup.processes import executable

pytestmark = pytest.mark.process  # every test here starts ROS nodes (not in make test-fast)

EXPERIMENTS = [os.path.join(ROOT, 'config', 'experiments', f'fig{n}.yaml') for n in (6, 7, 8, 9)]


@pytest.fixture(scope='session')
def study(tmp_path_factory) -> tuple[pathlib.Path, str]:
    """(study folder, printed output) of one ``sea_study`` over Figs. 6-9."""
    earlier = os.environ.get('SEA_TEST_STUDY')
    if earlier:
        return pathlib.Path(earlier), ''
    out = tmp_path_factory.mktemp('study')
    done = subprocess.run([executable('sea_bringup', 'sea_study'), '--output-dir', str(out),
                           *EXPERIMENTS], capture_output=True, text=True, timeout=2400.0)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    folders = glob.glob(str(out / 'study_*'))
    assert len(folders) == 1, folders
    return pathlib.Path(folders[0]), done.stdout


def _metrics(study, name: str) -> dict:
    with open(study[0] / name / 'metrics.json', encoding='utf-8') as stream:
        return json.load(stream)


def _labelled(metrics: dict, label: str) -> dict:
    found = [s for s in metrics['segments'] if s['label'] == label]
    assert found, [s['label'] for s in metrics['segments']]
    return found[0]


def _paper_row(metrics: dict, starts: str) -> list:
    rows = [row for row in metrics['paper_table']['rows'] if row[1].startswith(starts)]
    assert len(rows) == 1, metrics['paper_table']['rows']
    return rows[0]


@pytest.mark.parametrize('name, step', [('fig6', 0.05), ('fig7', 4.4145 / 1000.0)])
def test_dob_removes_most_of_the_steady_state_error(study, name, step):
    metrics = _metrics(study, name)
    without = _labelled(metrics, 'no DOB')['steady_state_error_rad']
    with_dob = _labelled(metrics, 'DOB')['steady_state_error_rad']
    # The friction leaves a large error without the DOB (> 5 % of the step)...
    assert abs(without) > 0.05 * step, without
    # ...of which the DOB removes at least 80 % (the acceptance).
    assert abs(with_dob) <= 0.2 * abs(without), (without, with_dob)
    # The linear, friction-free model has (almost) none either way.
    assert abs(_labelled(metrics, 'DOB')['model_steady_state_error_rad']) < 0.01 * step


def test_fig7_steps_are_the_dropped_mass(study):
    metrics = _metrics(study, 'fig7')
    drops = [s for s in metrics['segments'] if s['kind'] == 'external_torque']
    assert [s['label'] for s in drops] == ['no DOB', 'lifted, no DOB', 'DOB', 'lifted, DOB']
    for segment, sign in zip(drops, (1, -1, 1, -1)):
        # m g L cos(theta) with theta of a few mrad: 4.4145 N*m.
        assert segment['torque_step_N_m'] == pytest.approx(sign * 1.8 * 9.81 * 0.25, rel=1e-3)
    assert [s['parameters']['dob_enabled'] for s in drops] == [False, False, True, True]


@pytest.mark.parametrize('name, metric, paper, starts', [
    ('fig8', 'peak_felt_torque_N_m', (4.8, 1.0), 'peak torque felt'),
    ('fig9', 'loop_width_at_zero_N_m', (11.0, 5.0), 'hysteresis'),
])
def test_interaction_metrics_reported_beside_the_papers(study, name, metric, paper, starts):
    metrics = _metrics(study, name)
    windows = [s for s in metrics['segments'] if s['kind'] == 'interaction']
    assert [(w['label'], w['parameters']['dob_enabled']) for w in windows] == \
        [('no DOB', False), ('DOB', True)]
    without, with_dob = (w[metric] for w in windows)
    # The calibration (offline) aimed the no-DOB run at the paper's number.
    assert without == pytest.approx(paper[0], rel=0.1)
    assert abs(with_dob) < 0.5 * abs(without)
    row = _paper_row(metrics, starts)
    assert row[2] == f'{paper[0]:.2f} / {paper[1]:.2f}'
    assert row[3] == f'{without:.2f}' and row[4] == f'{with_dob:.2f}'
    # The linear model with the same hand is beside them.
    assert all(w['model_' + metric] is not None for w in windows)
    assert all(w['desired_' + metric] is not None for w in windows)


def test_fig9_fitted_stiffness_near_kpi(study):
    windows = [s for s in _metrics(study, 'fig9')['segments'] if s['kind'] == 'interaction']
    for window in windows:
        assert window['stiffness_N_m_per_rad'] == pytest.approx(100.0, rel=0.1)
        assert window['peak_felt_torque_N_m'] == pytest.approx(30.0, rel=0.15)


def test_study_report_and_run_folders(study):
    folder, printed = study
    report = (folder / 'report.md').read_text(encoding='utf-8')
    for name in ('fig6', 'fig7', 'fig8', 'fig9'):
        run = folder / name
        for item in ('experiment.yaml', 'bag/metadata.yaml', 'metrics.json', 'report.md'):
            assert (run / item).exists(), run / item
        assert (run / 'analysis.png').stat().st_size > 10_000
        assert f'{name}/analysis.png' in report
        assert f'| {name} ' in report
    assert 'FAILED' not in report
    if printed:
        assert 'paper: no DOB / DOB' in printed
        assert f'Study report: {folder / "report.md"}' in printed


def test_recorded_run_equals_the_offline_player(study):
    """Lockstep over ROS and sea_bringup.offline are the same loop: equal up to a change."""
    from sea_analysis.recorded_run import locate_bag, read_run
    from sea_bringup.experiment import load_experiment
    from sea_bringup.offline import play_offline
    experiment = load_experiment(EXPERIMENTS[2])            # fig8: hand, noise, friction
    switch = min(e.at for e in experiment.parameter_changes)
    offline = play_offline(experiment, duration=switch)
    run = read_run(locate_bag(str(study[0] / 'fig8' / 'bag')))
    js = run.joint_states
    count = offline.time.size
    assert js['time'][:count] == pytest.approx(offline.time, abs=1e-9)
    np.testing.assert_allclose(js['position'][:count], offline.theta_L, rtol=0, atol=1e-9)
    np.testing.assert_allclose(js['effort'][:count], offline.tau_k, rtol=0, atol=1e-6)
