"""Calibrate the testbed's non-idealities on the paper's numbers WITHOUT the DOB.

Plays config/experiments/fig9.yaml and fig8.yaml offline (sea_bringup.offline: the nodes'
loop in one process, no ROS) with the DOB kept off, and solves with scipy's brentq:

1. nonideal.motor_coulomb so that Fig. 9's loop is 11 N*m wide at zero position;
2. then Fig. 8's environment.hand_amplitude so that the peak felt torque is 4.8 N*m.

It prints the values to put into config/testbed_calibration.yaml and fig8.yaml. Only DOB-off
runs are played: what the DOB gives is a prediction, measured by the study (make demo), never
solved for. Run from the workspace (make calibrate).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from scipy.optimize import brentq

from sea_analysis.interaction import felt_torque_metrics, loop_width_at_zero
from sea_bringup.experiment import load_experiment
from sea_bringup.offline import play_offline

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXPERIMENTS = os.path.join(ROOT, 'config', 'experiments')

PAPER_WIDTH_NO_DOB = 11.0   # [N*m] Fig. 9, at zero position
PAPER_PEAK_NO_DOB = 4.8     # [N*m] Fig. 8


def _window(run, start: float, end: float) -> np.ndarray:
    # Metrics skip the first 0.25 s of a window, like sea_analyze (the grip, the switch).
    return (run.time >= start + 0.25) & (run.time < end)


def _first_window_end(experiment) -> float:
    changes = [e.at for e in experiment.parameter_changes]
    return min(changes) if changes else experiment.duration


def fig9_width(experiment, coulomb: float) -> float:
    """Loop width at zero [N*m] of Fig. 9's first (DOB off) window."""
    end = _first_window_end(experiment)
    run = play_offline(experiment, {'nonideal.motor_coulomb': coulomb}, duration=end)
    inside = _window(run, 0.0, end)
    width = loop_width_at_zero(run.theta_L[inside], run.tau_ext[inside])['width_N_m']
    return float('nan') if width is None else float(width)


def fig8_peak(experiment, coulomb: float, amplitude: float) -> float:
    """Peak felt torque [N*m] of Fig. 8's first (DOB off) window."""
    end = _first_window_end(experiment)
    run = play_offline(experiment, {'nonideal.motor_coulomb': coulomb,
                                    'environment.hand_amplitude': amplitude}, duration=end)
    inside = _window(run, 0.0, end)
    return felt_torque_metrics(run.time[inside], run.theta_L[inside],
                               run.tau_ext[inside])['peak_abs_torque_N_m']


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='calibrate_testbed', description=__doc__.split('\n')[0])
    parser.add_argument('--xtol', type=float, default=1e-4,
                        help='brentq tolerance on the solved values (default: %(default)g)')
    args = parser.parse_args(argv)
    fig9 = load_experiment(os.path.join(EXPERIMENTS, 'fig9.yaml'))
    fig8 = load_experiment(os.path.join(EXPERIMENTS, 'fig8.yaml'))

    print('1. motor_coulomb from Fig. 9 without the DOB (target width '
          f'{PAPER_WIDTH_NO_DOB:g} N*m)')
    viscous_only = fig9_width(fig9, 0.0)
    print(f'   without friction the loop is {viscous_only:.2f} N*m wide (reflected motor '
          'damping and Kdi)')
    if viscous_only >= PAPER_WIDTH_NO_DOB:
        print('   already wider than the paper\'s: no Coulomb friction fits', file=sys.stderr)
        return 1
    coulomb = brentq(lambda fc: fig9_width(fig9, fc) - PAPER_WIDTH_NO_DOB, 0.0, 0.12,
                     xtol=args.xtol)
    print(f'   nonideal.motor_coulomb = {coulomb:.4f} N*m '
          f'(width {fig9_width(fig9, coulomb):.2f} N*m)')

    print(f'2. Fig. 8 hand amplitude without the DOB (target peak {PAPER_PEAK_NO_DOB:g} N*m)')
    amplitude = brentq(lambda a: fig8_peak(fig8, coulomb, a) - PAPER_PEAK_NO_DOB, 1e-3, 0.5,
                       xtol=args.xtol)
    print(f'   environment.hand_amplitude = {amplitude:.4f} rad '
          f'(peak {fig8_peak(fig8, coulomb, amplitude):.2f} N*m)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
