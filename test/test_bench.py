"""sea_bench's command line without a node process: its sections, a failing section reported
while the others run, the names other code imports from ``sea_bringup.bench``, the one place
of its defaults and the messages of its synthesized bag."""

import json
import signal

import numpy as np
import pytest

from ros_harness import CONFIG

from sea_bringup import bench
from sea_bringup.bench import cli
from sea_core.controller import DobImpedanceController
from sea_core.params import ControllerConfig
from sea_ros_common.runner import StopSignals
from std_msgs.msg import Header

#: The names of the single sea_bringup.bench module before it became a package.
MODULE_NAMES = ('main', 'compute_times', 'many_joints', 'joints_params_file',
                'many_joints_loops', 'pingpong_rate', 'lockstep_run', 'lockstep_line',
                'realtime_run', 'realtime_line', '_reaction_reports', 'synthesize_bag',
                'analysis_speed', 'analysis_references', 'recorder_lockstep',
                'recorder_realtime', 'late_per_minute', 'soak', 'fuzz_campaign',
                'fault_campaign', 'map_speed', 'SECTIONS', 'SECTIONS_HELP', 'REALTIME_RATES',
                'PER_JOINT', 'JOINT_COUNTS', 'COMMAND_WATCHDOG', 'SOAK_SAMPLE_PERIOD',
                'GROUND_TRUTH_TOPIC', 'STEP_TOPICS', 'SIM_TOPICS')


@pytest.mark.parametrize('name', MODULE_NAMES)
def test_the_package_keeps_the_module_names(name):
    assert hasattr(bench, name), name


def test_every_section_has_its_function_in_the_order_they_run():
    assert tuple(cli.RUNNERS) == cli.SECTIONS
    assert cli.SECTIONS[0] == 'pingpong'


def test_a_failing_section_is_one_line_in_the_failures():
    failed = []

    def broken():
        raise RuntimeError('sea_pingpong --role pong: exit code -11:\n  last | lines')
    assert not cli.run_section('pingpong', broken, failed)
    assert cli.run_section('compute', lambda: None, failed)
    assert failed == [{'section': 'pingpong', 'error':
                       'RuntimeError: sea_pingpong --role pong: exit code -11: last | lines'}]


def test_ctrl_c_still_ends_the_whole_run():
    def interrupted():
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        cli.run_section('soak', interrupted, [])


@pytest.fixture
def no_uname(monkeypatch):
    """The printout's first line without ``platform.processor()`` (it runs ``uname -p``)."""
    monkeypatch.setattr(cli.platform, 'processor', lambda: 'cpu')


def test_the_other_sections_run_after_a_failure_and_the_run_exits_1(monkeypatch, tmp_path,
                                                                   capsys, no_uname):
    ran = []

    def broken(run):
        ran.append('compute')
        raise TimeoutError('no answer\nwithin 5 s')

    def fine(run):
        ran.append('map')
        run.numbers['map_gain_sets_per_s'] = 1.0
        print('map line', flush=True)
    monkeypatch.setitem(cli.RUNNERS, 'compute', broken)
    monkeypatch.setitem(cli.RUNNERS, 'map', fine)
    path = tmp_path / 'bench.json'
    code = cli.main(['--params-file', CONFIG, '--sections', 'map,compute', '--json', str(path)])
    out = capsys.readouterr().out
    assert code == 1
    assert ran == ['compute', 'map']        # in the sections' order, the second one too
    numbers = json.loads(path.read_text())
    assert numbers == {'map_gain_sets_per_s': 1.0, 'failed_sections': [
        {'section': 'compute', 'error': 'TimeoutError: no answer within 5 s'}]}
    assert 'sea_bench: section compute FAILED: TimeoutError: no answer within 5 s\n' in out
    assert 'map line\n' in out
    assert 'sea_bench: 1 section failed: compute\n' in out


def test_a_run_without_a_failure_has_no_failure_key_and_exits_0(monkeypatch, tmp_path,
                                                               no_uname):
    monkeypatch.setitem(cli.RUNNERS, 'map', lambda run: run.numbers.update(map={}))
    path = tmp_path / 'bench.json'
    assert cli.main(['--params-file', CONFIG, '--sections', 'map', '--json', str(path)]) == 0
    assert json.loads(path.read_text()) == {'map': {}}


def test_the_help_documents_the_failure_key():
    assert 'failed_sections' in cli.SECTIONS_HELP
    assert 'exits 1' in cli.SECTIONS_HELP


@pytest.mark.parametrize('argv, message', [
    (['--params-file', 'no/such.yaml'], "parameter file 'no/such.yaml' does not exist"),
    (['--params-file', CONFIG, '--sections', 'pingpong,nope'], 'unknown section(s) nope'),
    (['--params-file', CONFIG, '--soak-seconds', '0'], '--soak-seconds must be > 0'),
])
def test_bad_options_are_one_line_and_exit_2(argv, message, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('sea_bench: error: ') and message in err and err.count('\n') == 1


def test_the_defaults_come_from_the_simulators_table():
    from sea_plant_sim_node.node import NODE_TABLE
    table = {spec.name: spec.default for spec in NODE_TABLE}
    for name in ('rate_hz', 'substeps', 'seed', 'joints', 'command_watchdog'):
        assert bench.sim_default(name) == table[name]
    assert bench.COMMAND_WATCHDOG == table['command_watchdog']
    with pytest.raises(KeyError, match="no parameter 'nope'"):
        bench.sim_default('nope')


def test_the_synthesized_messages_carry_the_controller_tick():
    config = ControllerConfig()
    controller = DobImpedanceController(config)
    out = controller.step(0.01, 0.5, 0.05)
    sample = type('Sample', (), {'position': 0.01, 'velocity': 0.2, 'spring_torque': 0.5})()
    header = Header()
    header.stamp.sec = 3
    state = bench.controller_state(header, 'hip', config, (0.05, 0.1, 0.0), sample, out)
    assert state.header.stamp.sec == 3 and list(state.name) == ['hip']
    assert state.time_step == config.period
    np.testing.assert_array_equal(state.reference_position, [0.05])
    np.testing.assert_array_equal(state.reference_velocity, [0.1])
    np.testing.assert_array_equal(state.position, [0.01])
    np.testing.assert_array_equal(state.current_command, [out.current])
    np.testing.assert_array_equal(state.torque_command, [out.torque_command])
    assert list(state.kpi) == [config.Kpi] and list(state.kdi) == [config.Kdi]
    command = bench.current_command(header, 'hip', out)
    assert list(command.name) == ['hip'] and list(command.current) == [float(out.current)]


def test_stop_signals_count_and_restore():
    before = signal.getsignal(signal.SIGINT)
    with StopSignals() as signals:
        assert signals() == 0
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGTERM)
        assert signals() == 2
    assert signal.getsignal(signal.SIGINT) is before
