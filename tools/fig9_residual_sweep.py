#!/usr/bin/env python3
"""Fig. 9's residual: which split between a source the DOB cancels and one it cannot see
gives both of the paper's loop widths (11 N*m without the DOB, 5 N*m with it)?

Plays config/experiments/fig9.yaml offline over a grid of motor friction and one
DOB-invisible source (:func:`sweep`), measures each window's loop width at zero as
sea_analyze does (:func:`widths`), and solves a plane fit for the split (:func:`fit_split`),
at several hand frequencies. What comes out is a finding about what the paper's actuator
must contain, not a calibration: no default and no parameter file changes.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import sys
import time

import numpy as np
from scipy.signal import butter, sosfiltfilt

from sea_analysis.interaction import loop_width_at_zero
from sea_bringup.experiment import ExperimentError, load_experiment, merged_parameters
from sea_bringup.offline import play_offline
from sea_core.params import SeaParameterError, plant_from_mapping

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIG9 = os.path.join(ROOT, 'config', 'experiments', 'fig9.yaml')

PAPER_NO_DOB = 11.0   # [N*m] Fig. 9's width at zero position without the DOB
PAPER_DOB = 5.0       # [N*m] with it
SETTLE = 0.25         # [s] skipped at a window's start, as sea_analyze does (the grip, the switch)
HUNTING_CUTOFF_HZ = 2.0   # [Hz] above the hand's motion and its first harmonics
HUNTING_N_M = 0.3     # [N*m] RMS above the cutoff that counts as hunting (calm runs: < 0.2)

#: The DOB-invisible sources the sweep can vary: parameter, unit, default grid.
SOURCES = {
    'torque_hysteresis': ('nonideal.torque_hysteresis', 'N*m', (0.0, 2.5, 5.0)),
    'output_coulomb': ('nonideal.output_coulomb', 'N*m', (0.0, 1.25, 2.5)),
}


class SweepError(ValueError):
    """A sweep that cannot run (bad grid, a window without a loop); the message says which."""


def scaled_experiment(experiment, hand_frequency_hz: float):
    """``experiment`` with the hand at ``hand_frequency_hz`` [Hz], all its times scaled.

    Duration and event times scale with the hand's period, so the run has as many cycles and
    the DOB switches at the same phase of the motion (still after 1.25 cycles, at a turning
    point). The paper does not say how fast the person flexed the joint, and the part of the
    loop that the reflected motor damping makes grows with that speed; hence the sweep's
    several hand frequencies.
    """
    base = float(experiment.simulator['environment.hand_frequency_hz'])
    if not hand_frequency_hz > 0.0:
        raise SweepError(f'hand frequency = {hand_frequency_hz!r} Hz must be > 0')
    scale = base / hand_frequency_hz
    return dataclasses.replace(
        experiment, duration=experiment.duration * scale,
        events=tuple(dataclasses.replace(e, at=e.at * scale) for e in experiment.events),
        simulator={**experiment.simulator, 'environment.hand_frequency_hz': hand_frequency_hz})


def widths(experiment, overrides: dict) -> dict:
    """Loop widths at zero and hunting [N*m] of the DOB-off and DOB-on windows of one run.

    The run plays the experiment offline (sea_bringup.offline: the nodes' loop without ROS),
    DOB off then on as the experiment switches it. Each window's width is measured as
    sea_analyze does: sea_analysis.interaction.loop_width_at_zero on position and load-cell
    torque, the first :data:`SETTLE` (0.25 s) of a window skipped. The hunting figure is the
    RMS of the load-cell torque above 2 Hz (the hand moves at 0.15 Hz or slower): a limit
    cycle shows there (see :func:`hunts`).

    Returns
    -------
    dict
        ``width_no_dob_N_m``, ``width_dob_N_m``: loop width at zero position;
        ``hunting_no_dob_N_m``, ``hunting_dob_N_m``: RMS of the load-cell torque above
        :data:`HUNTING_CUTOFF_HZ`.

    Raises
    ------
    SweepError
        If a window has no crossing of zero in each direction.
    SeaParameterError
        If an override is refused by the simulated actuator (the message names it).
    """
    switch = experiment.parameter_changes[0].at
    run = play_offline(experiment, overrides)
    rate = 1.0 / (run.time[1] - run.time[0])
    sos = butter(4, HUNTING_CUTOFF_HZ, 'highpass', fs=rate, output='sos')
    out = {}
    for name, key, start, end in (('DOB off', 'no_dob', 0.0, switch),
                                  ('DOB on', 'dob', switch, experiment.duration)):
        inside = (run.time >= start + SETTLE) & (run.time < end)
        position, torque = run.theta_L[inside], run.tau_ext[inside]
        width = loop_width_at_zero(position, torque)['width_N_m']
        if width is None:
            raise SweepError(f'{name} window [{start:g}, {end:g}) s with {overrides}: the '
                             'position does not cross zero both ways')
        out[f'width_{key}_N_m'] = float(width)
        out[f'hunting_{key}_N_m'] = float(np.std(sosfiltfilt(sos, torque)))
    return out


def hunts(row: dict) -> bool:
    """A limit cycle in either window (RMS above the cutoff > :data:`HUNTING_N_M`).

    In this simulation the torque sensor's play together with motor friction makes one once
    the DOB is on (a play and a friction in one loop with the observer's integral-like
    action); points that hunt are left out of the fit, as their loop width is not the
    paper's measure.
    """
    return max(row['hunting_no_dob_N_m'], row['hunting_dob_N_m']) > HUNTING_N_M


def fit_split(rows: list[dict]) -> dict:
    """Plane fit of both widths over ``rows`` and the (motor_coulomb, magnitude) for (11, 5).

    The widths are close to linear in both magnitudes (the fit's largest residual is
    printed): a plane through the grid gives the split for (11, 5) N*m.

    Returns
    -------
    dict
        ``coefficients_no_dob``, ``coefficients_dob``: (width at 0 [N*m], per N*m of
        motor_coulomb, per unit of the source); ``max_residual_N_m``; ``motor_coulomb`` [N*m]
        and ``magnitude`` solved (may be negative: then no split exists).
    """
    design = np.array([[1.0, r['motor_coulomb_N_m'], r['magnitude']] for r in rows])
    if np.linalg.matrix_rank(design) < 3:
        raise SweepError('the fit needs at least two friction values and two source '
                         'magnitudes (that do not hunt)')
    off = np.array([r['width_no_dob_N_m'] for r in rows])
    on = np.array([r['width_dob_N_m'] for r in rows])
    c_off = np.linalg.lstsq(design, off, rcond=None)[0]
    c_on = np.linalg.lstsq(design, on, rcond=None)[0]
    residual = max(np.max(np.abs(design @ c_off - off)), np.max(np.abs(design @ c_on - on)))
    matrix = np.array([c_off[1:], c_on[1:]])
    target = np.array([PAPER_NO_DOB - c_off[0], PAPER_DOB - c_on[0]])
    coulomb, magnitude = np.linalg.solve(matrix, target)
    return {'coefficients_no_dob': tuple(c_off), 'coefficients_dob': tuple(c_on),
            'max_residual_N_m': float(residual), 'motor_coulomb': float(coulomb),
            'magnitude': float(magnitude)}


def sweep(source: str, frequencies, friction_scales, magnitudes, log=print) -> dict:
    """The grid at each hand frequency, the fitted split and its check run.

    The grid is (nonideal.motor_coulomb, the calibration's value scaled by
    ``friction_scales``) x (the DOB-invisible ``source``: nonideal.torque_hysteresis, the
    torque sensor's band, or nonideal.output_coulomb, the output bearing's friction, at
    ``magnitudes``), repeated at each hand frequency with the experiment's times scaled
    (:func:`scaled_experiment`). One more run checks each fitted split.

    Returns
    -------
    dict
        ``rows``: one dict per run (``kind`` 'grid' or 'split'); ``splits``: one per
        frequency; ``calibrated_motor_coulomb`` [N*m]; ``source``, ``parameter``, ``unit``.
    """
    parameter, unit, _ = SOURCES[source]
    fig9 = load_experiment(FIG9)
    simulator = merged_parameters(fig9.params_files, 'sea_plant_sim_node')
    calibrated = float(simulator['nonideal.motor_coulomb'])
    rows, splits = [], []
    for frequency in frequencies:
        experiment = scaled_experiment(fig9, frequency)
        grid = []
        for scale in friction_scales:
            for magnitude in magnitudes:
                coulomb = calibrated * scale
                began = time.monotonic()
                measured = widths(experiment, {'nonideal.motor_coulomb': coulomb,
                                               parameter: magnitude})
                row = {'source': source, 'hand_frequency_hz': frequency, 'kind': 'grid',
                       'motor_coulomb_N_m': coulomb, 'motor_coulomb_scale': scale,
                       'magnitude': magnitude, 'unit': unit, **measured}
                grid.append(row)
                log(f'  {frequency:g} Hz  motor_coulomb {coulomb:.4f} N*m  {parameter} '
                    f'{magnitude:g} {unit}: {measured["width_no_dob_N_m"]:.2f} / '
                    f'{measured["width_dob_N_m"]:.2f} N*m'
                    + (f', hunting {measured["hunting_dob_N_m"]:.2f} N*m' if hunts(row) else '')
                    + f'  ({time.monotonic() - began:.1f} s)')
        rows.extend(grid)
        calm = [row for row in grid if not hunts(row)]
        split = {'source': source, 'hand_frequency_hz': frequency, 'fitted_points': len(calm),
                 'grid_points': len(grid), 'width_no_dob_N_m': None, 'width_dob_N_m': None,
                 'hunting_dob_N_m': None, 'note': ''}
        try:
            fit = fit_split(calm)
        except SweepError as error:
            split.update(coefficients_no_dob=None, coefficients_dob=None, max_residual_N_m=None,
                         motor_coulomb=None, magnitude=None, note=f'no fit: {error}')
            log(f'  {frequency:g} Hz: {split["note"]}')
            splits.append(split)
            continue
        split.update(fit)
        if fit['motor_coulomb'] < 0.0 or fit['magnitude'] < 0.0:
            split['note'] = ('no split: needs negative '
                             + ('motor friction' if fit['motor_coulomb'] < 0.0 else source))
        else:
            try:
                measured = widths(experiment, {'nonideal.motor_coulomb': fit['motor_coulomb'],
                                               parameter: fit['magnitude']})
            except SeaParameterError as error:
                split['note'] = f'not runnable: {error}'
            else:
                split.update(measured)
                row = {'source': source, 'hand_frequency_hz': frequency, 'kind': 'split',
                       'motor_coulomb_N_m': fit['motor_coulomb'],
                       'motor_coulomb_scale': fit['motor_coulomb'] / calibrated,
                       'magnitude': fit['magnitude'], 'unit': unit, **measured}
                rows.append(row)
                if hunts(row):
                    split['note'] = 'hunts'
        log(f'  {frequency:g} Hz: split motor_coulomb {fit["motor_coulomb"]:.4f} N*m, '
            f'{parameter} {fit["magnitude"]:.3f} {unit} {split["note"]}')
        splits.append(split)
    return {'rows': rows, 'splits': splits, 'calibrated_motor_coulomb': calibrated,
            'source': source, 'parameter': parameter, 'unit': unit,
            'spring_rate': plant_from_mapping(simulator).k}


def fastest_hand(splits: list[dict]) -> float | None:
    """Hand frequency [Hz] above which the split needs negative motor friction.

    Linear between the two swept frequencies where the solved motor_coulomb changes sign;
    None if it does not change sign over the sweep.
    """
    points = sorted((s['hand_frequency_hz'], s['motor_coulomb']) for s in splits
                    if s['motor_coulomb'] is not None)
    for (f0, c0), (f1, c1) in zip(points, points[1:]):
        if c0 >= 0.0 > c1:
            return f0 + (f1 - f0) * c0 / (c0 - c1)
    return None


CSV_FIELDS = ('source', 'hand_frequency_hz', 'kind', 'motor_coulomb_N_m', 'motor_coulomb_scale',
              'magnitude', 'unit', 'width_no_dob_N_m', 'width_dob_N_m', 'hunting_no_dob_N_m',
              'hunting_dob_N_m')


def write_csv(path: str, results: list[dict]) -> None:
    """Every run of every sweep, one row each (``kind``: 'grid' or 'split')."""
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.DictWriter(stream, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for result in results:
            for row in result['rows']:
                writer.writerow({key: (f'{value:.6g}' if isinstance(value, float) else value)
                                 for key, value in row.items()})


def _fixed(value: float, digits: int) -> str:
    # No '-0.0' for a coefficient that rounds to zero.
    rounded = round(value, digits)
    return f'{(rounded if rounded != 0.0 else 0.0):.{digits}f}'


def _cell(value, fmt='{:.2f}') -> str:
    return '-' if value is None else fmt.format(value)


def markdown(results: list[dict]) -> str:
    """The split per source and hand frequency, then each grid."""
    lines = ['Fig. 9 played offline (`tools/fig9_residual_sweep.py`), loop width at zero '
             f'position [N*m] without / with the DOB; paper: {PAPER_NO_DOB:g} / {PAPER_DOB:g}.',
             '',
             'Plane fit over the grid points that do not hunt: width = w0 + a motor_coulomb + '
             'c source; the split solves both widths for the paper\'s and is checked by one '
             f'more run. Hunting: RMS of the load-cell torque above {HUNTING_CUTOFF_HZ:g} Hz '
             f'with the DOB (a limit cycle if > {HUNTING_N_M:g} N*m).',
             '',
             '| DOB-invisible source | hand [Hz] | w0: no DOB / DOB [N*m] | a: no DOB / DOB '
             '[N*m per N*m] | c: no DOB / DOB | split: motor_coulomb [N*m] | split: source '
             '| check: no DOB / DOB [N*m] | check: hunting [N*m] | points fitted, '
             'residual [N*m] |',
             '| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |']
    for result in results:
        for s in result['splits']:
            fitted = f'{s["fitted_points"]} of {s["grid_points"]}'
            if s['coefficients_no_dob'] is None:
                lines.append(f'| `{result["parameter"]}` | {s["hand_frequency_hz"]:g} | '
                             f'{s["note"]} | | | | | | | {fitted} |')
                continue
            check = (f'{s["width_no_dob_N_m"]:.2f} / {s["width_dob_N_m"]:.2f}'
                     if s['width_no_dob_N_m'] is not None else s['note'])
            hunting = ('-' if s['hunting_dob_N_m'] is None else
                       f'{s["hunting_dob_N_m"]:.2f}' + (' (hunts)' if s['note'] == 'hunts'
                                                        else ''))
            off, on = s['coefficients_no_dob'], s['coefficients_dob']
            magnitude = f'{s["magnitude"]:.2f} {result["unit"]}'
            if result['source'] == 'torque_hysteresis':
                # The band as a play in the spring's deflection reading.
                magnitude += f' ({1e3 * s["magnitude"] / result["spring_rate"]:.2f} mrad)'
            lines.append(
                f'| `{result["parameter"]}` | {s["hand_frequency_hz"]:g} | '
                f'{_fixed(off[0], 2)} / {_fixed(on[0], 2)} | {_fixed(off[1], 1)} / '
                f'{_fixed(on[1], 1)} | {_fixed(off[2], 3)} / {_fixed(on[2], 3)} | '
                f'{s["motor_coulomb"]:.4f} | {magnitude} | {check} | {hunting} | '
                f'{fitted}, {s["max_residual_N_m"]:.3f} |')
    for result in results:
        limit = fastest_hand(result['splits'])
        if limit is not None:
            lines += ['', f'With `{result["parameter"]}`: a split exists only for a hand '
                      f'slower than about {limit:.3f} Hz (motor friction 0 there; faster, the '
                      'reflected motor damping alone leaves no room for the band).']
    for result in results:
        lines += ['', f'Grid, `{result["parameter"]}` (motor_coulomb as a multiple of the '
                  f'calibration\'s {result["calibrated_motor_coulomb"]:g} N*m):', '',
                  f'| hand [Hz] | motor_coulomb [N*m] | {result["parameter"]} '
                  f'[{result["unit"]}] | no DOB [N*m] | DOB [N*m] | hunting: no DOB / DOB '
                  '[N*m] |',
                  '| ---: | ---: | ---: | ---: | ---: | ---: |']
        for row in result['rows']:
            if row['kind'] == 'grid':
                lines.append(f'| {row["hand_frequency_hz"]:g} | {row["motor_coulomb_N_m"]:.4f} '
                             f'({row["motor_coulomb_scale"]:g}x) | {row["magnitude"]:g} | '
                             f'{_cell(row["width_no_dob_N_m"])} | '
                             f'{_cell(row["width_dob_N_m"])} | '
                             f'{row["hunting_no_dob_N_m"]:.2f} / {row["hunting_dob_N_m"]:.2f}'
                             + (' (hunts)' if hunts(row) else '') + ' |')
    return '\n'.join(lines) + '\n'


def _floats(text: str) -> list[float]:
    try:
        values = [float(item) for item in text.split(',') if item.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a comma-separated list of '
                                         'numbers') from None
    if not values or any(v < 0.0 for v in values):
        raise argparse.ArgumentTypeError(f'{text!r} must list numbers >= 0')
    return values


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog='fig9_residual_sweep', description=__doc__.split('\n\n')[0].replace('\n', ' '),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--source', choices=sorted(SOURCES) + ['both'],
                        default='both',
                        help='the DOB-invisible source varied (both: one sweep each)')
    parser.add_argument('--hand-frequencies', type=_floats, default=[0.15, 0.125, 0.1, 0.075, 0.05],
                        help='hand frequencies [Hz], comma-separated (fig9.yaml: 0.15)')
    parser.add_argument('--friction-scales', type=_floats, default=[0.0, 1.0, 2.0],
                        help='nonideal.motor_coulomb as multiples of the calibration\'s value')
    parser.add_argument('--magnitudes', type=_floats, default=None,
                        help='magnitudes of the source, comma-separated (default: '
                             + '; '.join(f'{k} {",".join(f"{v:g}" for v in g)} {u}'
                                         for k, (_, u, g) in SOURCES.items()) + ')')
    parser.add_argument('--output-dir', default=os.path.join(ROOT, 'docs'),
                        help='where fig9_residual.csv and fig9_residual.md go')
    args = parser.parse_args(argv)
    sources = sorted(SOURCES) if args.source == 'both' else [args.source]
    sources.sort(key=lambda name: name != 'torque_hysteresis')
    if not os.path.isdir(args.output_dir):
        print(f'fig9_residual_sweep: --output-dir {args.output_dir!r} is not a directory',
              file=sys.stderr)
        return 2
    began = time.monotonic()
    results = []
    try:
        for source in sources:
            magnitudes = args.magnitudes if args.magnitudes is not None else SOURCES[source][2]
            print(f'{SOURCES[source][0]}: {len(args.hand_frequencies)} hand frequencies x '
                  f'{len(args.friction_scales)} x {len(magnitudes)} runs')
            results.append(sweep(source, args.hand_frequencies, args.friction_scales,
                                 magnitudes))
    except (SweepError, SeaParameterError, ExperimentError) as error:
        print(f'fig9_residual_sweep: {error}', file=sys.stderr)
        return 2
    csv_path = os.path.join(args.output_dir, 'fig9_residual.csv')
    md_path = os.path.join(args.output_dir, 'fig9_residual.md')
    write_csv(csv_path, results)
    text = markdown(results)
    with open(md_path, 'w', encoding='utf-8') as stream:
        stream.write(text)
    print(text)
    print(f'wrote {csv_path} and {md_path} ({time.monotonic() - began:.0f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
