"""sea_demo: the Fig. 5 step over ROS 2, DOB switched on through the parameter service.

Both nodes run as separate processes in lockstep with the ideal plant. A 0.05 rad reference
step with the DOB off; once it has settled, ``dob_enabled`` is set to true through the
parameter services (what ``ros2 param set /sea_control_node dob_enabled true`` calls); then a
second 0.05 rad step. The measured rise times are printed beside the model's (eq. 15, with the
controller's 250 Hz derivative filters and without) and the paper's.

The paper's simulation is linear: like ``sea_fig5`` this run lifts the current limit (a step
through the derivative filters asks for ~10 kA during a few ticks) and says so.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time

import control
import numpy as np

from sea_core.fig5 import PAPER_RISE_TIMES
from sea_core.model import ClosedLoopModel, step_metrics
from sea_core.params import (SeaParameterError, controller_from_mapping, load_parameter_file,
                             plant_from_mapping)

from .session import LockstepSession

__all__ = ['main', 'run_demo']

STEP = 0.05              # [rad]
FIRST_STEP = 0.1         # [s] sim time of the first step
SETTLE = 1.2             # [s] after a step before the next change (no DOB: ~0.8 s to 2 %)
NO_LIMIT = 1.0e5         # [A]


def _measured_rise(time, position, start, end, base, size) -> float:
    window = (time >= start - 1e-9) & (time < end - 1e-9)
    response = (position[window] - base) / size
    # The ideal plant settles on the reference: final value 1, not the last sample.
    return float(control.step_info(response, timepts=time[window] - start,
                                   final_output=1.0)['RiseTime'])


def run_demo(params_file: str, run_dir: str, log=print) -> dict:
    """Run the demo; return the rows of its table and the samples."""
    plant = plant_from_mapping(load_parameter_file(params_file, 'sea_plant_sim_node'))
    base = controller_from_mapping(load_parameter_file(params_file, 'sea_control_node'))
    second_step = FIRST_STEP + SETTLE + 0.3
    duration = second_step + SETTLE * 0.6
    log(f'Starting sea_control_node and sea_plant_sim_node (lockstep, ideal plant, '
        f'{duration:g} s of sim time at {base.control_rate_hz:g} Hz) ...')
    wall = {}
    with LockstepSession(params_file, duration, run_dir, tag='demo',
                         controller_args=['-p', 'dob_enabled:=false',
                                          '-p', f'current_limit:={NO_LIMIT}']) as run:
        run.publish_reference(FIRST_STEP, STEP)
        run.start_simulator()
        wall['start'] = time.monotonic()
        run.wait_until(FIRST_STEP)
        log(f'  t = {FIRST_STEP:.2f} s: 0.05 rad reference step, DOB off')
        run.wait_until(FIRST_STEP + SETTLE)
        switch_time = run.sim_time()
        result = run.parameters.set(dob_enabled=True)[0]
        if not result.successful:
            raise RuntimeError(f'dob_enabled refused: {result.reason}')
        log(f'  t = {switch_time:.2f} s: ros2 param set /sea_control_node dob_enabled true '
            '-> successful')
        if run.sim_time() >= second_step:
            raise RuntimeError('the simulation outran the demo; the second step came too late')
        run.publish_reference(second_step, 2 * STEP)
        run.wait_until(second_step)
        log(f'  t = {second_step:.2f} s: second 0.05 rad step, DOB on')
        codes = run.wait_done()
        wall['end'] = time.monotonic()
        if codes != {'sim': 0, 'controller': 0}:
            raise RuntimeError(f'node exit codes {codes}:\n{run.output()}')
        t, position, torque = run.samples()
    steps_per_second = len(t) / (wall['end'] - wall['start'])

    rows = []
    segments = [('no DOB', False, FIRST_STEP, switch_time, 0.0),
                ('DOB', True, second_step, t[-1] + 1e-6, STEP)]
    for name, dob, start, end, base_position in segments:
        cfg = base.replace(dob_enabled=dob, current_limit=NO_LIMIT)
        horizon = np.arange(0.0, end - start, cfg.period)
        model = ClosedLoopModel(plant, cfg).reference_response()
        filtered = ClosedLoopModel(plant, cfg, derivative_filters=True).reference_response()
        measured = _measured_rise(t, position, start, end, base_position, STEP)
        rows.append({
            'case': name, 'paper': PAPER_RISE_TIMES[name],
            'model': step_metrics(model, STEP, horizon).rise_time,
            'model_filtered': step_metrics(filtered, STEP, horizon).rise_time,
            'measured': measured, 'start': start})
    return {'rows': rows, 'time': t, 'position': position, 'spring_torque': torque,
            'switch_time': switch_time, 'steps_per_second': steps_per_second}


def format_table(rows) -> str:
    """Rise times [ms]: measured over ROS beside the model's and the paper's."""
    lines = ['Rise time 10-90 % [ms] of 0.05 rad steps, measured over ROS 2 (lockstep, 5 kHz)',
             f'{"case":8s}  {"paper":>6s}  {"model (15)":>10s}  {"(15) + filters":>14s}  '
             f'{"measured":>8s}',
             '-' * 54]
    for row in rows:
        lines.append(f'{row["case"]:8s}  {1e3 * row["paper"]:6.1f}  {1e3 * row["model"]:10.1f}  '
                     f'{1e3 * row["model_filtered"]:14.1f}  {1e3 * row["measured"]:8.1f}')
    return '\n'.join(lines)


def _plot(demo: dict, path: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.0, 3.6), dpi=120)
    ax.plot(demo['time'], demo['position'], color='tab:purple', linewidth=1.4,
            label=r'$\theta_L$ (joint_states)')
    reference = np.where(demo['time'] >= demo['rows'][1]['start'], 2 * STEP,
                         np.where(demo['time'] >= FIRST_STEP, STEP, 0.0))
    ax.step(demo['time'], reference, where='post', color='k', linestyle='--', linewidth=1.0,
            label=r'$\theta_{ref}$')
    ax.axvline(demo['switch_time'], color='tab:red', linewidth=0.8)
    ax.text(demo['switch_time'], 0.02, '  dob_enabled := true', color='tab:red', fontsize=8)
    ax.set_xlabel('sim time [s]')
    ax.set_ylabel('output position [rad]')
    ax.set_title('sea_control_node + sea_plant_sim_node, lockstep: DOB off, then on', fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc='lower right')
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    """Command line of ``sea_demo``."""
    parser = argparse.ArgumentParser(
        prog='sea_demo', description='Fig. 5 step over ROS 2 in lockstep, DOB off then on '
        'through the parameter service.')
    parser.add_argument('--params-file', required=True,
                        help='parameter file for both nodes (e.g. config/valkyrie_hip.yaml)')
    parser.add_argument('--output-dir', default='bags',
                        help='folder in which a run folder demo_<time> is created '
                             '(default: %(default)s)')
    args = parser.parse_args(argv)
    if not os.path.isfile(args.params_file):
        print(f'sea_demo: error: parameter file {args.params_file!r} does not exist',
              file=sys.stderr)
        return 2
    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    run_dir = os.path.join(args.output_dir, f'demo_{stamp}')
    try:
        os.makedirs(run_dir, exist_ok=False)
    except OSError as error:
        print(f'sea_demo: error: cannot create {run_dir!r}: {error.strerror}', file=sys.stderr)
        return 2
    try:
        demo = run_demo(args.params_file, run_dir)
    except SeaParameterError as error:
        print(f'sea_demo: error: {error}', file=sys.stderr)
        return 2
    except (RuntimeError, AssertionError) as error:
        print(f'sea_demo: error: {error} (node logs in {run_dir})', file=sys.stderr)
        return 1
    table = format_table(demo['rows'])
    print()
    print(table)
    print(f'\n{len(demo["time"])} lockstep steps at {demo["steps_per_second"]:.0f} steps/s '
          '(two processes over DDS); the current limit was lifted as in the paper\'s linear '
          'simulation.')
    with open(os.path.join(run_dir, 'rise_times.txt'), 'w', encoding='utf-8') as stream:
        stream.write(table + '\n')
    with open(os.path.join(run_dir, 'metrics.json'), 'w', encoding='utf-8') as stream:
        json.dump({'rows': demo['rows'], 'steps_per_second': demo['steps_per_second'],
                   'dob_switch_time': demo['switch_time']}, stream, indent=2)
    np.savez_compressed(os.path.join(run_dir, 'joint_states.npz'), time=demo['time'],
                        position=demo['position'], spring_torque=demo['spring_torque'])
    _plot(demo, os.path.join(run_dir, 'demo.png'))
    print(f'Wrote {run_dir}/demo.png, rise_times.txt, metrics.json, joint_states.npz and the '
          'node logs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
