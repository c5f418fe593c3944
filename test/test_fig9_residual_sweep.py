"""tools/fig9_residual_sweep.py: the time scaling, the plane fit and split, the CLI's errors,
and one small sweep whose split, run again, gives the paper's two widths."""

import csv
import importlib.util
import os

import pytest

from ros_harness import ROOT
from sea_bringup.experiment import load_experiment


@pytest.fixture(scope='module')
def tool():
    spec = importlib.util.spec_from_file_location(
        'fig9_residual_sweep', os.path.join(ROOT, 'tools', 'fig9_residual_sweep.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_scaled_experiment_keeps_the_cycles_and_the_switch_phase(tool):
    fig9 = load_experiment(tool.FIG9)
    slow = tool.scaled_experiment(fig9, 0.05)
    base = fig9.simulator['environment.hand_frequency_hz']
    assert slow.simulator['environment.hand_frequency_hz'] == 0.05
    assert slow.duration * 0.05 == pytest.approx(fig9.duration * base)
    assert [e.at * 0.05 for e in slow.events] == pytest.approx([e.at * base for e in fig9.events])
    assert slow.controller == fig9.controller
    with pytest.raises(tool.SweepError, match=r'hand frequency = 0.0 Hz must be > 0'):
        tool.scaled_experiment(fig9, 0.0)


def _rows(off, on, coulombs=(0.0, 0.1), magnitudes=(0.0, 2.0, 4.0)):
    return [{'motor_coulomb_N_m': c, 'magnitude': m, 'width_no_dob_N_m': off(c, m),
             'width_dob_N_m': on(c, m)} for c in coulombs for m in magnitudes]


def test_fit_split_solves_a_plane_for_the_papers_widths(tool):
    # Made-up planes: 11 = 5 + 30 c + 0.9 m and 5 = 0.3 + 1.0 m.
    fit = tool.fit_split(_rows(lambda c, m: 5.0 + 30.0 * c + 0.9 * m,
                               lambda c, m: 0.3 + m))
    assert fit['magnitude'] == pytest.approx(4.7)
    assert fit['motor_coulomb'] == pytest.approx((11.0 - 5.0 - 0.9 * 4.7) / 30.0)
    assert fit['max_residual_N_m'] == pytest.approx(0.0, abs=1e-12)
    curved = tool.fit_split(_rows(lambda c, m: 5.0 + 30.0 * c + 0.1 * m * m,
                                  lambda c, m: 0.3 + m))
    assert curved['max_residual_N_m'] > 0.1   # not a plane: the residual says so
    with pytest.raises(tool.SweepError, match='two friction values and two source'):
        tool.fit_split(_rows(lambda c, m: m, lambda c, m: m, coulombs=(0.05,)))


def test_fastest_hand_interpolates_where_the_friction_needed_turns_negative(tool):
    splits = [{'hand_frequency_hz': f, 'motor_coulomb': c}
              for f, c in ((0.15, -0.06), (0.05, 0.10), (0.1, 0.02))]
    assert tool.fastest_hand(splits) == pytest.approx(0.1 + 0.05 * 0.02 / 0.08)
    assert tool.fastest_hand(splits[1:]) is None


@pytest.mark.parametrize('argv, message', [
    (['--friction-scales', '0,x'], "'0,x' is not a comma-separated list of numbers"),
    (['--magnitudes', '-1'], "'-1' must list numbers >= 0"),
    (['--output-dir', '/nonexistent/dir'], "--output-dir '/nonexistent/dir' is not a directory"),
])
def test_bad_arguments_name_the_value_and_exit_2(tool, capsys, argv, message):
    try:
        code = tool.main(argv)
    except SystemExit as exit_info:   # argparse's own exit for a bad argument
        code = exit_info.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err


@pytest.mark.slow
def test_small_sweep_finds_a_split_that_gives_11_and_5(tool, tmp_path):
    # One hand speed where a split exists and a 2 x 2 grid; the check run is the tool's own.
    assert tool.main(['--source', 'torque_hysteresis', '--hand-frequencies', '0.1',
                      '--friction-scales', '0,1', '--magnitudes', '0,5',
                      '--output-dir', str(tmp_path)]) == 0
    text = (tmp_path / 'fig9_residual.md').read_text()
    with open(tmp_path / 'fig9_residual.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert [row['kind'] for row in rows] == ['grid'] * 4 + ['split']
    split = rows[-1]
    assert float(split['width_no_dob_N_m']) == pytest.approx(11.0, abs=0.1)
    assert float(split['width_dob_N_m']) == pytest.approx(5.0, abs=0.1)
    # Without motor friction and the band, the DOB leaves almost no loop.
    assert float(rows[0]['width_dob_N_m']) < 0.5
    assert '| `nonideal.torque_hysteresis` | 0.1 |' in text


@pytest.mark.slow
def test_hunting_is_flagged_and_left_out_of_the_fit(tool):
    # The band with motor friction and the DOB at a slow hand: a limit cycle, left out of the fit.
    fig9 = tool.scaled_experiment(load_experiment(tool.FIG9), 0.05)
    calm = tool.widths(fig9, {'nonideal.torque_hysteresis': 5.0, 'nonideal.motor_coulomb': 0.0})
    hunting = tool.widths(fig9, {'nonideal.torque_hysteresis': 5.0,
                                 'nonideal.motor_coulomb': 0.0535})
    assert not tool.hunts(calm) and tool.hunts(hunting)
    assert hunting['hunting_dob_N_m'] > 5.0 * calm['hunting_dob_N_m']
