"""The calibration in config/testbed_calibration.yaml still gives the paper's no-DOB numbers.

tools/calibrate_testbed.py solved for the stored values; played offline with them (the
loop the nodes run, sea_bringup.offline), Fig. 9's loop without the DOB is 11 N*m wide and
Fig. 8's person feels 4.8 N*m without it. A change to the plant, the controller, the
friction model or the experiment files that moves these numbers shows here, and
``make calibrate`` gives the new values.
"""

import importlib.util
import os

import pytest

from ros_harness import ROOT
from sea_bringup.experiment import load_experiment, merged_parameters


def _tool():
    spec = importlib.util.spec_from_file_location(
        'calibrate_testbed', os.path.join(ROOT, 'tools', 'calibrate_testbed.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_stored_calibration_gives_the_papers_no_dob_numbers():
    tool = _tool()
    experiments = os.path.join(ROOT, 'config', 'experiments')
    fig9 = load_experiment(os.path.join(experiments, 'fig9.yaml'))
    fig8 = load_experiment(os.path.join(experiments, 'fig8.yaml'))
    coulomb = merged_parameters(fig9.params_files, 'sea_plant_sim_node')['nonideal.motor_coulomb']
    amplitude = fig8.simulator['environment.hand_amplitude']
    assert tool.fig9_width(fig9, coulomb) == pytest.approx(tool.PAPER_WIDTH_NO_DOB, abs=0.05)
    assert tool.fig8_peak(fig8, coulomb, amplitude) == pytest.approx(tool.PAPER_PEAK_NO_DOB,
                                                                    abs=0.05)
    # Without the friction the loop is narrower: the calibration has something to fit.
    assert tool.fig9_width(fig9, 0.0) < tool.PAPER_WIDTH_NO_DOB - 1.0
