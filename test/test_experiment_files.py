"""Experiment files: every shipped one loads; malformed ones get one-line errors."""

import glob
import os

import pytest

from ros_harness import ROOT
from sea_bringup.experiment import ExperimentError, load_experiment, ros_arguments

SHIPPED = sorted(glob.glob(os.path.join(ROOT, 'config', 'experiments', '*.yaml')))


@pytest.mark.parametrize('path', SHIPPED, ids=os.path.basename)
def test_shipped_experiments_load(path):
    experiment = load_experiment(path)
    assert experiment.name == os.path.splitext(os.path.basename(path))[0]
    assert all(os.path.isfile(path) for path in experiment.params_files)
    assert all(0.0 <= e.at <= experiment.duration for e in experiment.events)
    labels = {e.label for e in experiment.events if e.label}
    # Every shipped experiment says what the study's table compares, by segment label.
    assert experiment.report
    assert all(row[side] in labels for row in experiment.report for side in ('without', 'with')
               if row[side] is not None)


def test_fig5_file_is_the_papers_study():
    experiment = load_experiment(os.path.join(ROOT, 'config', 'experiments', 'fig5.yaml'))
    assert [e.label for e in experiment.references] == ['no DOB', 'DOB', 'no DOB, Kpt = 5']
    assert [abs(e.reference[0]) for e in experiment.references] == [0.05, 0.0, 0.05]
    assert experiment.parameter_changes[0].parameters == {'dob_enabled': True}


GOOD = """experiment:
  name: t
  params_file: {params}
  duration: 1.0
  events:
    - {{at: 0.1, reference: 0.05}}
"""


@pytest.mark.parametrize('edit, match', [
    (lambda t: t.replace('name: t', 'name: "a b"'), r"experiment.name = 'a b' must be"),
    (lambda t: t.replace('duration: 1.0', 'duration: -1'), r'experiment.duration = -1 must be'),
    (lambda t: t.replace('duration: 1.0', 'duration: 1.0\n  colour: red'),
     r'unknown key\(s\) colour'),
    (lambda t: t.replace('at: 0.1', 'at: 2.0'), r'events\[0\].at = 2.0 must be'),
    (lambda t: t.replace('reference: 0.05', 'reference: .nan'), r'events\[0\].reference = nan'),
    (lambda t: t.replace('reference: 0.05', 'set: {}'), r'events\[0\].set is empty'),
    (lambda t: t.replace('{at: 0.1, reference: 0.05}', '{at: 0.1}'),
     'must have "reference", "set" or "label"'),
    (lambda t: t.replace('reference: 0.05', 'reference: 0.05, set: {Kpi: 1.0}'), 'not both'),
    (lambda t: t.replace('params_file: ', 'params_file: []\n  title: '), 'non-empty list of paths'),
    (lambda t: t + '  report:\n    - {metric: rise_time_s, without: nope}\n',
     r"report\[0\].without = 'nope' is not the label of an event"),
    (lambda t: t + '  report:\n    - {metric: rise_time_s}\n', 'needs "without" or "with"'),
    (lambda t: t.replace('reference: 0.05}', 'reference: 0.05, label: a}') +
     '  report:\n    - {metric: rise_time_s, without: a, paper: {without: [1]}}\n',
     r'report\[0\].paper = .* must map'),
    (lambda t: t.replace('reference: 0.05', 'reference: {pos: 1}'), r'unknown key\(s\) pos'),
    (lambda t: t.replace('params_file: ', 'params_file: missing/'), 'does not exist'),
    (lambda t: 'experiment: [1, 2]\n', 'must hold a map "experiment:"'),
    (lambda t: 'experiment: {name: [\n', 'is not valid YAML'),
])
def test_bad_experiment_files(tmp_path, edit, match):
    path = tmp_path / 't.yaml'
    path.write_text(edit(GOOD.format(params=os.path.join(ROOT, 'config', 'valkyrie_hip.yaml'))))
    with pytest.raises(ExperimentError, match=match) as info:
        load_experiment(str(path))
    assert '\n' not in str(info.value)


def test_parameter_files_apply_in_order(tmp_path):
    from sea_bringup.experiment import merged_parameters
    extra = tmp_path / 'extra.yaml'
    extra.write_text('sea_plant_sim_node:\n  ros__parameters:\n    nonideal:\n'
                     '      motor_coulomb: 0.05\n')
    base = os.path.join(ROOT, 'config', 'valkyrie_hip.yaml')
    path = tmp_path / 't.yaml'
    path.write_text(GOOD.format(params=f'[{base}, {extra}]'))
    experiment = load_experiment(str(path))
    assert experiment.params_files == (base, str(extra))
    sim = merged_parameters(experiment.params_files, 'sea_plant_sim_node')
    assert sim['nonideal.motor_coulomb'] == 0.05 and sim['plant.N'] == 120.0
    # The extra file has no controller section: the base file's values stand.
    assert merged_parameters(experiment.params_files, 'sea_control_node')['Kpi'] == 100.0


def test_missing_experiment_file(tmp_path):
    with pytest.raises(ExperimentError, match="experiment file '.*nope.yaml' does not exist"):
        load_experiment(str(tmp_path / 'nope.yaml'))


def test_ros_arguments_are_typed_as_rcl_reads_them():
    assert ros_arguments({'Kpi': 100.0, 'dob_enabled': False, 'seed': 3, 'x': 1e-05}) == [
        '-p', 'Kpi:=100.0', '-p', 'dob_enabled:=false', '-p', 'seed:=3', '-p', 'x:=1.0e-05']


@pytest.mark.process
@pytest.mark.parametrize('args, match', [
    (['nope.yaml'], "experiment file 'nope.yaml' does not exist"),
    ([os.path.join(ROOT, 'config', 'experiments', 'fig5.yaml')] * 2, 'experiment names repeat'),
])
def test_study_refuses_bad_files_before_running_anything(tmp_path, args, match):
    import subprocess
    from sea_bringup.processes import executable
    done = subprocess.run([executable('sea_bringup', 'sea_study'), '--output-dir',
                           str(tmp_path), *args], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.count('\n') == 1 and match in done.stderr, done.stderr
    assert os.listdir(tmp_path) == []          # no study folder half made


TWO_JOINTS = """sea_control_node:
  ros__parameters:
    joints: [hip, knee]
    knee: {Kpi: 300.0}
sea_plant_sim_node:
  ros__parameters:
    joints: [hip, knee]
"""


def _two_joint_file(tmp_path, events, params=TWO_JOINTS):
    params_file = tmp_path / 'legs.yaml'
    params_file.write_text(params)
    path = tmp_path / 'legs_experiment.yaml'
    path.write_text(f'experiment:\n  name: legs\n  params_file: {params_file}\n'
                    f'  duration: 1.0\n  events:\n' + ''.join(f'    - {e}\n' for e in events))
    return str(path)


def test_an_event_can_address_one_joint(tmp_path):
    experiment = load_experiment(_two_joint_file(tmp_path, [
        '{at: 0.1, reference: 0.05, joint: knee, label: knee up}',
        '{at: 0.2, reference: -0.02}',
        '{at: 0.3, set: {Kpi: 250.0, dob_enabled: false}, joint: hip}',
        '{at: 0.4, set: {knee.Kdi: 5.0}}',
        '{at: 0.5, set: {control_rate_hz: 2000.0}}']))
    assert experiment.joints == ('hip', 'knee')
    up, down, hip_set, knee_set, shared = experiment.events
    assert (up.joint, up.reference, up.label) == ('knee', (0.05, 0.0, 0.0), 'knee up')
    assert down.joint is None
    # The joint's own parameters on a controller of several joints: <joint>.<name>.
    assert (hip_set.joint, hip_set.parameters) == ('hip', {'hip.Kpi': 250.0,
                                                           'hip.dob_enabled': False})
    assert (knee_set.joint, knee_set.parameters) == ('knee', {'knee.Kdi': 5.0})
    assert (shared.joint, shared.parameters) == (None, {'control_rate_hz': 2000.0})


def test_play_offline_refuses_several_joints_in_one_line(tmp_path):
    from sea_bringup.offline import play_offline
    experiment = load_experiment(_two_joint_file(tmp_path, ['{at: 0.1, reference: 0.05}']))
    with pytest.raises(ExperimentError, match=r'play_offline runs one joint; this experiment '
                       r'runs 2 \(hip, knee\): run it on the nodes') as info:
        play_offline(experiment)
    assert '\n' not in str(info.value)


def test_one_joint_files_keep_the_plain_names(tmp_path):
    one = TWO_JOINTS.replace('joints: [hip, knee]', 'joints: [knee]').replace(
        '    knee: {Kpi: 300.0}\n', '')
    experiment = load_experiment(_two_joint_file(tmp_path, [
        '{at: 0.1, set: {Kpi: 250.0}, joint: knee}', '{at: 0.2, reference: 0.05}'], one))
    assert experiment.joints == ('knee',)
    assert experiment.events[0].parameters == {'Kpi': 250.0}
    shipped = load_experiment(os.path.join(ROOT, 'config', 'experiments', 'fig5.yaml'))
    assert shipped.joints == ('sea_joint',)
    assert all(event.joint is None for event in shipped.events)


@pytest.mark.parametrize('event, match', [
    ('{at: 0.1, reference: 0.05, joint: ankle}',
     r"events\[0\].joint = 'ankle' is not a joint of the controller \(joints: hip, knee\)"),
    ('{at: 0.1, set: {Kpi: 1.0}, joint: [hip]}', r"events\[0\].joint = \['hip'\] is not a joint"),
])
def test_a_joint_the_controller_lacks_is_a_one_line_error(tmp_path, event, match):
    with pytest.raises(ExperimentError, match=match) as info:
        load_experiment(_two_joint_file(tmp_path, [event]))
    assert '\n' not in str(info.value)


def test_bad_joints_in_the_parameter_file_are_a_one_line_error(tmp_path):
    bad = TWO_JOINTS.replace('joints: [hip, knee]', 'joints: [hip, hip]', 1)
    with pytest.raises(ExperimentError, match=r"params_file: joints: joint 'hip' is named more "
                                              'than once'):
        load_experiment(_two_joint_file(tmp_path, ['{at: 0.1, reference: 0.05}'], bad))


def test_the_run_info_keeps_each_events_joint(tmp_path):
    import yaml

    from sea_analysis.runinfo import load_run_info
    from sea_bringup.experiment import _write_run_info
    experiment = load_experiment(_two_joint_file(tmp_path, [
        '{at: 0.1, reference: 0.05, joint: knee, label: knee up}',
        '{at: 0.2, reference: 0.0, label: all down}']))
    run_dir = tmp_path / 'legs_20000101_000000'
    (run_dir / 'bag').mkdir(parents=True)
    _write_run_info(experiment, str(run_dir))
    written = yaml.safe_load((run_dir / 'experiment.yaml').read_text())
    assert written['experiment']['events'][0]['joint'] == 'knee'
    assert written['resolved']['sea_control_node']['knee.Kpi'] == 300.0
    info = load_run_info(str(run_dir / 'bag'), str(run_dir / 'bag' / 'bag_0.mcap'))
    assert info.labels_for('knee') == {0.1: 'knee up', 0.2: 'all down'}
    assert info.labels_for('hip') == {0.2: 'all down'}
