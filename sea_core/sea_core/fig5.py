"""The paper's Fig. 5 study: a 0.05 rad reference step with four torque-loop settings.

For each case (:func:`fig5_cases`) the rise time (10-90 %) is given three ways: the paper's,
the analytic model (15) as the paper writes it, and the discrete controller of Fig. 4 at the
configured rate closed around the plant (:func:`run_study`).

Run as ``sea_fig5 --params-file config/valkyrie_hip.yaml --output-dir bags``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
from dataclasses import dataclass

import control
import numpy as np

from .model import (ClosedLoopModel, desired_reference_response, kdt_for_damping, step_metrics,
                    torque_loop_damping)
from .params import (ControllerConfig, PlantParameters, SeaParameterError, controller_from_mapping,
                     load_parameter_file, plant_from_mapping)
from .closed_loop import simulate

__all__ = ['PAPER_RISE_TIMES', 'Fig5Case', 'fig5_cases', 'run_study', 'main']

STEP = 0.05                 # reference step [rad], Fig. 5
KPI, KDI = 100.0, 7.36      # Fig. 5 impedance gains [N*m/rad], [N*m*s/rad]
KPT_HIGH = 5.0              # the "factor of five" torque gain [A/(N*m)]
DURATION = 1.5              # simulated time [s]: the no-DOB response settles by ~0.8 s
IDEAL_CURRENT_LIMIT = 1.0e5  # [A]: effectively none, as in the paper's linear simulation

#: Rise times read in the paper's Section III-A [s].
PAPER_RISE_TIMES = {'desired': 0.029, 'no DOB': 0.42, 'DOB': 0.042, 'no DOB, Kpt = 5': 0.080}


@dataclass(frozen=True)
class Fig5Case:
    """One curve of Fig. 5: a name and the controller configuration (None: desired (13))."""

    name: str
    config: ControllerConfig | None
    dob: bool = False


def fig5_cases(base: ControllerConfig) -> list[Fig5Case]:
    """The four configurations of Fig. 5, derived from ``base`` (torque gains of Table I).

    Cases (Kpi = 100 N*m/rad, Kdi = 7.36 N*m*s/rad): the desired response (13), no DOB, DOB,
    and no DOB with Kpt = 5 A/(N*m) and Kdt raised to keep the torque loop's damping ratio.
    The paper's simulation is linear: its 0.05 rad step asks for a derivative kick of about
    10 kA for a few ticks. The cases therefore lift the current limit
    (``IDEAL_CURRENT_LIMIT``); :func:`run_study` adds one row with the limit from the
    parameter file, to show what a real amplifier does.
    """
    ideal = base.replace(Kpi=KPI, Kdi=KDI, current_limit=IDEAL_CURRENT_LIMIT)
    zeta = torque_loop_damping(ideal.nominal, ideal.Kpt, ideal.Kdt)
    high = ideal.replace(Kpt=KPT_HIGH, Kdt=kdt_for_damping(ideal.nominal, KPT_HIGH, zeta))
    return [
        Fig5Case('desired', None),
        Fig5Case('no DOB', ideal.replace(dob_enabled=False), False),
        Fig5Case('DOB', ideal.replace(dob_enabled=True), True),
        Fig5Case('no DOB, Kpt = 5', high.replace(dob_enabled=False), False),
    ]


def _rise_time(time: np.ndarray, y: np.ndarray) -> float:
    """10-90 % rise time of sampled step response ``y`` (python-control's definition)."""
    info = control.step_info(y, timepts=time)
    return float(info['RiseTime'])


def run_study(plant: PlantParameters, base: ControllerConfig) -> dict:
    """Compute every curve and rise time of the Fig. 5 study.

    Beside the paper's rise times, the analytic model (15) and the discrete loop, the model
    with the controller's derivative filters is listed too, as it is the one the discrete
    loop must match sample by sample.

    Returns
    -------
    dict
        ``time`` [s], ``curves`` (name -> dict of sampled theta_L [rad] per method) and
        ``rows`` (one dict per case with the rise times [s] and notes).
    """
    time = np.arange(int(round(DURATION * base.control_rate_hz)) + 1) * base.period
    rows, curves = [], {}
    for case in fig5_cases(base):
        row = {'case': case.name, 'paper': PAPER_RISE_TIMES[case.name]}
        if case.config is None:
            tf = desired_reference_response(plant.JL, KPI, KDI)
            _, y = control.step_response(tf, time)
            curves[case.name] = {'model': STEP * y}
            row.update(model=step_metrics(tf, STEP, time).rise_time,
                       model_filtered=None, discrete=None, kdt=None)
        else:
            cfg = case.config
            model = ClosedLoopModel(plant, cfg, dob=case.dob)
            filtered = ClosedLoopModel(plant, cfg, dob=case.dob, derivative_filters=True)
            run = simulate(plant, cfg, DURATION, theta_ref=STEP)
            _, y = control.step_response(model.reference_response(), time)
            _, yf = control.step_response(filtered.reference_response(), time)
            curves[case.name] = {'model': STEP * y, 'discrete': run.theta_L}
            row.update(model=step_metrics(model.reference_response(), STEP, time).rise_time,
                       model_filtered=step_metrics(filtered.reference_response(), STEP,
                                                   time).rise_time,
                       discrete=_rise_time(run.time, run.theta_L),
                       kdt=cfg.Kdt,
                       max_error_vs_filtered_model=float(
                           np.max(np.abs(run.theta_L - STEP * yf)) / STEP),
                       peak_current=float(np.max(np.abs(run.current))))
        rows.append(row)
    # The DOB case again with the parameter file's current limit: what hardware would do.
    limited = base.replace(Kpi=KPI, Kdi=KDI, dob_enabled=True)
    run = simulate(plant, limited, DURATION, theta_ref=STEP)
    name = f'DOB, {limited.current_limit:g} A limit'
    curves[name] = {'discrete': run.theta_L}
    rows.append({'case': name, 'paper': None, 'model': None, 'model_filtered': None,
                 'discrete': _rise_time(run.time, run.theta_L), 'kdt': limited.Kdt,
                 'peak_current': float(np.max(np.abs(run.current))),
                 'saturated_ticks': int(np.sum(run.saturated))})
    return {'time': time, 'curves': curves, 'rows': rows}


def _ms(value) -> str:
    return '-' if value is None else f'{1000.0 * value:.1f}'


def format_table(rows: list[dict]) -> str:
    """Plain-text table of the rise times [ms], paper beside model beside simulation."""
    head = ('case', 'paper', 'model (15)', '(15) + 250 Hz filters', 'discrete 5 kHz',
            'vs paper')
    lines = [head]
    for row in rows:
        ratio = ('-' if row['paper'] is None or row['model'] is None
                 else f'{100.0 * (row["model"] / row["paper"] - 1.0):+.1f} %')
        lines.append((row['case'], _ms(row['paper']), _ms(row['model']),
                      _ms(row['model_filtered']), _ms(row['discrete']), ratio))
    widths = [max(len(line[i]) for line in lines) for i in range(len(head))]
    text = ['  '.join(cell.ljust(w) if i == 0 else cell.rjust(w)
                      for i, (cell, w) in enumerate(zip(line, widths))) for line in lines]
    text.insert(1, '  '.join('-' * w for w in widths))
    return 'Rise time 10-90 % [ms] of a 0.05 rad reference step (Fig. 5)\n' + '\n'.join(text)


def plot(study: dict, path: str) -> None:
    """Write a PNG laid out like the paper's Fig. 5: theta_L [rad] against time [s]."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    time = study['time']
    styles = {'desired': ('k', '--'), 'no DOB': ('tab:blue', '-'), 'DOB': ('tab:red', '-'),
              'no DOB, Kpt = 5': ('tab:green', '-')}
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=120)
    for name, curve in study['curves'].items():
        color, style = styles.get(name, ('tab:gray', ':'))
        if 'model' in curve:
            ax.plot(time, curve['model'], color=color, linestyle=style, linewidth=1.6,
                    label=f'{name} (model)')
        if 'discrete' in curve:
            ax.plot(time, curve['discrete'], color=color, linestyle=':' if 'model' in curve
                    else '-.', linewidth=1.2, label=f'{name} (discrete 5 kHz)')
    ax.set_xlim(0.0, 0.8)
    ax.set_xlabel('time [s]')
    ax.set_ylabel(r'output position $\theta_L$ [rad]')
    ax.set_title('Response to a 0.05 rad reference step, Kpi = 100 N m/rad, Kdi = 7.36 N m s/rad',
                 fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc='lower right')
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _json_ready(study: dict) -> dict:
    return {'rows': study['rows'], 'step_rad': STEP, 'Kpi': KPI, 'Kdi': KDI}


def main(argv=None) -> int:
    """Command line: run the study, print the table, write the plot and metrics."""
    parser = argparse.ArgumentParser(
        prog='sea_fig5', description='Re-make the paper\'s Fig. 5 (simulated 0.05 rad step).')
    parser.add_argument('--params-file', required=True,
                        help='ROS 2 parameter file with sea_control_node and sea_plant_sim_node '
                             'sections (e.g. config/valkyrie_hip.yaml)')
    parser.add_argument('--output-dir', default='bags',
                        help='folder in which a run folder fig5_<time> is created '
                             '(default: %(default)s)')
    args = parser.parse_args(argv)
    try:
        plant = plant_from_mapping(load_parameter_file(args.params_file, 'sea_plant_sim_node'))
        base = controller_from_mapping(load_parameter_file(args.params_file, 'sea_control_node'))
    except SeaParameterError as error:
        print(f'sea_fig5: error: {error}', file=sys.stderr)
        return 2
    study = run_study(plant, base)
    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    run_dir = os.path.join(args.output_dir, f'fig5_{stamp}')
    try:
        os.makedirs(run_dir, exist_ok=False)
    except OSError as error:
        print(f'sea_fig5: error: cannot create {run_dir!r}: {error.strerror}', file=sys.stderr)
        return 2
    table = format_table(study['rows'])
    print(table)
    with open(os.path.join(run_dir, 'rise_times.txt'), 'w', encoding='utf-8') as stream:
        stream.write(table + '\n')
    with open(os.path.join(run_dir, 'metrics.json'), 'w', encoding='utf-8') as stream:
        json.dump(_json_ready(study), stream, indent=2)
    plot(study, os.path.join(run_dir, 'fig5.png'))
    limited = study['rows'][-1]
    print(f'\nWith the {base.current_limit:g} A limit the DOB step saturates for '
          f'{limited["saturated_ticks"]} ticks and rises in {_ms(limited["discrete"])} ms.')
    print(f'Wrote {run_dir}/fig5.png, rise_times.txt and metrics.json')
    return 0


if __name__ == '__main__':
    sys.exit(main())
