"""``sea_map --params-file FILE --output-dir DIR``: where the controller is stable and passive.

Over a grid of impedance gains (Kpi, Kdi), with everything else from the params file's
``sea_control_node`` section and its nominal plant, DOB on and off: the continuous verdict of
(14)-(15) with the derivative filters, the discrete verdict at the control rate (both as the
controller node refuses a gain set) and passivity, Re Z(jw) >= 0 over a band for the
driving-point impedance Z = tau_ext / (jw theta_L) (:mod:`sea_core.stability_map`). Writes
``map.json``, ``map.csv`` and a heatmap per DOB case, ``map_dob_on.png`` / ``map_dob_off.png``.

Exit codes: 0 done; 2 a user's mistake (bad argument or params file), as one line on stderr,
with nothing written.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time

import numpy as np

from sea_core.params import (CONTROLLER_TABLE, SeaParameterError, controller_from_mapping,
                             load_parameter_file)
from sea_core.stability_map import (DEFAULT_BAND, DEFAULT_BAND_POINTS, UNSTABLE, VERDICTS,
                                    gain_map)

__all__ = ['COLUMNS', 'OPERATING_POINTS', 'gain_axis', 'compute', 'main']

#: Columns of map.csv, and the keys of each entry of map.json's ``points``.
COLUMNS = ('Kpi', 'Kdi', 'dob', 'stable_continuous', 'stable_discrete', 'passive',
           'max_pole_real', 'min_re_z', 'min_re_z_frequency', 'continuous_verdict',
           'discrete_verdict', 'max_pole_radius')

UNITS = {'Kpi': 'N*m/rad', 'Kdi': 'N*m*s/rad', 'max_pole_real': '1/s', 'min_re_z': 'N*m*s/rad',
         'min_re_z_frequency': 'rad/s', 'max_pole_radius': '-'}

#: The paper's operating points (Kpi [N*m/rad], Kdi [N*m*s/rad]): Fig. 5, Fig. 9 and the
#: transparency test of Fig. 8.
OPERATING_POINTS = ((100.0, 7.36), (1000.0, 23.27), (0.0, 0.0))

#: Heatmap classes: colour and legend text.
CLASSES = (('#4daf4a', 'stable and passive'), ('#ffbf00', 'stable, not passive'),
           ('#d62728', 'unstable (continuous or discrete)'))

_LIMITS = {spec.name: spec for spec in CONTROLLER_TABLE}


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one line (no usage block), exit code 2."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {message}\n')


class UsageError(ValueError):
    """A command-line value that is not acceptable (the message names it)."""


def gain_axis(name: str, low: float, high: float, count: int) -> np.ndarray:
    """0 followed by ``count`` log-spaced values from ``low`` to ``high`` (the gain's unit).

    Raises
    ------
    UsageError
        Unless 0 < low < high lie in the parameter's range and count >= 2.
    """
    spec = _LIMITS[name]
    option = f'--{name.lower()}-range'
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high):
        raise UsageError(f'{option} {low:g} {high:g}: must be 0 < low < high [{spec.unit}]')
    if high > spec.high:
        raise UsageError(f'{option} high = {high:g} {spec.unit} is out of range '
                         f'{spec.range_text()} of {name}')
    if count < 2:
        raise UsageError(f'--{name.lower()}-count {count}: must be >= 2')
    return np.concatenate([[0.0], np.logspace(math.log10(low), math.log10(high), count)])


def compute(config, kpi_axis, kdi_axis, cases, band, points) -> tuple[list[dict], dict]:
    """The map's points (dicts with :data:`COLUMNS`) and the class counts per case."""
    Kpi, Kdi = np.meshgrid(kpi_axis, kdi_axis)
    rows, summary = [], {}
    for dob in cases:
        result = gain_map(config, Kpi, Kdi, dob, band, points)
        stable_c = result['continuous'] != UNSTABLE
        stable_d = result['discrete'] != UNSTABLE
        both = stable_c & stable_d
        summary['on' if dob else 'off'] = {
            'stable_and_passive': int(np.sum(both & result['passive'])),
            'stable_not_passive': int(np.sum(both & ~result['passive'])),
            'unstable': int(np.sum(~both)),
            'unstable_discrete_only': int(np.sum(stable_c & ~stable_d)),
            'marginal_continuous': int(np.sum(result['continuous'] == 1)),
            'passive_but_unstable_discrete': int(np.sum(result['passive'] & ~stable_d)),
        }
        for n in range(len(result['Kpi'])):
            rows.append({
                'Kpi': float(result['Kpi'][n]), 'Kdi': float(result['Kdi'][n]), 'dob': dob,
                'stable_continuous': bool(stable_c[n]), 'stable_discrete': bool(stable_d[n]),
                'passive': bool(result['passive'][n]),
                'max_pole_real': _finite(result['max_pole_real'][n]),
                'min_re_z': _finite(result['min_re_z'][n]),
                'min_re_z_frequency': _finite(result['min_re_z_frequency'][n]),
                'continuous_verdict': VERDICTS[result['continuous'][n]],
                'discrete_verdict': VERDICTS[result['discrete'][n]],
                'max_pole_radius': _finite(result['max_pole_radius'][n]),
            })
    return rows, summary


def _finite(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _class_grid(rows, dob, shape) -> np.ndarray:
    grid = np.array([0 if r['passive'] and r['stable_discrete'] and r['stable_continuous']
                     else 2 if not (r['stable_discrete'] and r['stable_continuous']) else 1
                     for r in rows if r['dob'] == dob], dtype=float)
    return grid.reshape(shape)


#: Width of the heatmap's zero row and column and the gap before the log cells [decades].
ZERO_CELL, ZERO_GAP = 0.25, 0.1


def _edges(axis: np.ndarray) -> tuple[np.ndarray, float]:
    """Cell edges in log10 units for 0 + a log axis (the zero cell, a gap, the log cells) and
    the zero cell's centre."""
    logs = np.log10(axis[1:])
    step = logs[1] - logs[0]
    inner = np.concatenate([[logs[0] - step / 2], (logs[:-1] + logs[1:]) / 2,
                            [logs[-1] + step / 2]])
    gap_start = inner[0] - ZERO_GAP
    edges = np.concatenate([[gap_start - ZERO_CELL, gap_start], inner])
    return edges, gap_start - ZERO_CELL / 2


def plot(rows, dob, kpi_axis, kdi_axis, config, path: str) -> None:
    """Heatmap of one DOB case, log axes with the zero row and column apart."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    grid = _class_grid(rows, dob, (len(kdi_axis), len(kpi_axis)))
    x_edges, x_zero = _edges(kpi_axis)
    y_edges, y_zero = _edges(kdi_axis)
    # Insert the masked gap between the zero cell and the log cells.
    data = np.full((len(kdi_axis) + 1, len(kpi_axis) + 1), np.nan)
    data[0, 0] = grid[0, 0]
    data[0, 2:] = grid[0, 1:]
    data[2:, 0] = grid[1:, 0]
    data[2:, 2:] = grid[1:, 1:]
    fig, ax = plt.subplots(figsize=(7.0, 5.6), dpi=120)
    ax.pcolormesh(x_edges, y_edges, np.ma.masked_invalid(data),
                  cmap=ListedColormap([c for c, _ in CLASSES]), vmin=-0.5, vmax=2.5)

    def position(value, zero):
        return zero if value == 0.0 else math.log10(value)
    for kpi, kdi in OPERATING_POINTS:
        ax.plot(position(kpi, x_zero), position(kdi, y_zero), marker='o', markersize=7,
                markerfacecolor='white', markeredgecolor='black')
        ax.annotate(f'{kpi:g} / {kdi:g}', (position(kpi, x_zero), position(kdi, y_zero)),
                    xytext=(6, 4), textcoords='offset points', fontsize=7)
    spring = config.nominal.k
    if kpi_axis[1] <= spring <= kpi_axis[-1]:
        ax.axvline(math.log10(spring), color='black', linestyle='--', linewidth=1.0)
        ax.annotate(f'k = {spring:g}', (math.log10(spring), y_edges[-1]), xytext=(3, -12),
                    textcoords='offset points', fontsize=7)

    def ticks(axis_values, zero):
        decades = range(math.ceil(math.log10(axis_values[1])),
                        math.floor(math.log10(axis_values[-1])) + 1)
        return [zero] + list(decades), ['0'] + [f'$10^{{{d}}}$' for d in decades]
    ax.set_xticks(*ticks(kpi_axis, x_zero))
    ax.set_yticks(*ticks(kdi_axis, y_zero))
    ax.set_xlim(x_edges[0], x_edges[-1])
    ax.set_ylim(y_edges[0], y_edges[-1])
    ax.set_xlabel('Kpi [N m/rad]')
    ax.set_ylabel('Kdi [N m s/rad]')
    ax.set_title(f'DOB {"on" if dob else "off"}: eqs. (14)-(15) with '
                 f'{config.derivative_cutoff_hz:g} Hz derivative filters and the loop at '
                 f'{config.control_rate_hz:g} Hz;\n'
                 f'passive: Re Z(jw) >= 0 over the band; Kpt = {config.Kpt:g}, '
                 f'Kdt = {config.Kdt:g}, wq = {config.wq:g} rad/s', fontsize=8)
    ax.legend(handles=[Patch(color=c, label=t) for c, t in CLASSES], fontsize=7,
              loc='upper left')
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _write(rows, summary, inputs, output_dir, kpi_axis, kdi_axis, config, cases) -> list[str]:
    os.makedirs(output_dir, exist_ok=True)
    paths = [os.path.join(output_dir, 'map.json'), os.path.join(output_dir, 'map.csv')]
    with open(paths[0], 'w', encoding='utf-8') as stream:
        json.dump({'inputs': inputs, 'units': UNITS, 'summary': summary, 'points': rows},
                  stream, indent=1, allow_nan=False)
        stream.write('\n')
    with open(paths[1], 'w', encoding='utf-8', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    for dob in cases:
        paths.append(os.path.join(output_dir, f'map_dob_{"on" if dob else "off"}.png'))
        plot(rows, dob, kpi_axis, kdi_axis, config, paths[-1])
    return paths


def main(argv=None) -> int:
    """Command line of ``sea_map``."""
    parser = _Parser(
        prog='sea_map',
        description='Stability (continuous with the derivative filters, discrete at the '
                    'control rate) and passivity (Re Z(jw) >= 0 over a band) of the DOB '
                    'impedance controller over a grid of (Kpi, Kdi), DOB on and off, for the '
                    'nominal plant of a params file; writes map.json, map.csv and a heatmap '
                    'per DOB case.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--params-file', required=True,
                        help='ROS 2 parameter file with a sea_control_node section (its '
                             'torque gains, wq, filters, rate and nominal plant are used)')
    parser.add_argument('--output-dir', required=True,
                        help='folder for map.json, map.csv and the PNGs (created if missing)')
    parser.add_argument('--kpi-range', nargs=2, type=float, default=[1.0, 1.0e4],
                        metavar=('LOW', 'HIGH'),
                        help='log-spaced Kpi values [N*m/rad]; 0 is always added')
    parser.add_argument('--kpi-count', type=int, default=81,
                        help='log-spaced Kpi values over the range')
    parser.add_argument('--kdi-range', nargs=2, type=float, default=[0.1, 1.0e3],
                        metavar=('LOW', 'HIGH'),
                        help='log-spaced Kdi values [N*m*s/rad]; 0 is always added')
    parser.add_argument('--kdi-count', type=int, default=81,
                        help='log-spaced Kdi values over the range')
    parser.add_argument('--dob', choices=('on', 'off', 'both'), default='both',
                        help='DOB cases to map')
    parser.add_argument('--band', nargs=2, type=float, default=list(DEFAULT_BAND),
                        metavar=('LOW', 'HIGH'),
                        help='passivity band [rad/s]')
    parser.add_argument('--band-points', type=int, default=DEFAULT_BAND_POINTS,
                        help='log-spaced frequencies over the band (the minimum is refined '
                             'between its neighbours)')
    args = parser.parse_args(argv)
    try:
        kpi_axis = gain_axis('Kpi', *args.kpi_range, args.kpi_count)
        kdi_axis = gain_axis('Kdi', *args.kdi_range, args.kdi_count)
        low, high = args.band
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high):
            raise UsageError(f'--band {low:g} {high:g}: must be 0 < low < high [rad/s]')
        if args.band_points < 2:
            raise UsageError(f'--band-points {args.band_points}: must be >= 2')
        if os.path.exists(args.output_dir) and not os.path.isdir(args.output_dir):
            raise UsageError(f'--output-dir {args.output_dir!r} exists and is not a folder')
        config = controller_from_mapping(
            load_parameter_file(args.params_file, 'sea_control_node'), others='ignore')
    except (UsageError, SeaParameterError) as error:
        print(f'sea_map: error: {error}', file=sys.stderr)
        return 2
    cases = {'on': (True,), 'off': (False,), 'both': (True, False)}[args.dob]
    started = time.perf_counter()
    rows, summary = compute(config, kpi_axis, kdi_axis, cases, (low, high), args.band_points)
    seconds = time.perf_counter() - started
    inputs = {
        'params_file': args.params_file, 'Kpi': kpi_axis.tolist(), 'Kdi': kdi_axis.tolist(),
        'dob': [bool(d) for d in cases], 'band_rad_per_s': [low, high],
        'band_points': args.band_points,
        'config': {spec.name: getattr(config, spec.name) for spec in CONTROLLER_TABLE
                   if spec.name not in ('Kpi', 'Kdi', 'dob_enabled')},
        'nominal': {name: getattr(config.nominal, name)
                    for name in config.nominal.__dataclass_fields__},
        'rules': 'stable_continuous / stable_discrete: not unstable (stable or marginal, what '
                 'the controller node accepts); passive: Re Z(jw) >= 0 over the band and the '
                 'continuous loop not unstable; min_re_z is computed for every point, also '
                 'unstable ones, where it means nothing',
        'seconds': seconds,
    }
    try:
        paths = _write(rows, summary, inputs, args.output_dir, kpi_axis, kdi_axis, config,
                       cases)
    except OSError as error:
        print(f'sea_map: error: cannot write into {args.output_dir!r}: {error.strerror}',
              file=sys.stderr)
        return 2
    count = len(kpi_axis) * len(kdi_axis)
    print(f'sea_map: {count} gain sets x {len(cases)} DOB case(s) in {seconds:.2f} s '
          f'(Kpi 0 + {args.kpi_count} in [{kpi_axis[1]:g}, {kpi_axis[-1]:g}] N*m/rad, '
          f'Kdi 0 + {args.kdi_count} in [{kdi_axis[1]:g}, {kdi_axis[-1]:g}] N*m*s/rad, '
          f'band {low:g}-{high:g} rad/s)')
    for case, counts in summary.items():
        print(f'  DOB {case:3s}: stable and passive {counts["stable_and_passive"]}, stable not '
              f'passive {counts["stable_not_passive"]}, unstable {counts["unstable"]} (of them '
              f'unstable only in discrete time {counts["unstable_discrete_only"]}); marginal '
              f'{counts["marginal_continuous"]}')
    print('Wrote ' + ', '.join(paths))
    return 0


if __name__ == '__main__':
    sys.exit(main())
