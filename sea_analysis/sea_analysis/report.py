"""What ``sea_analyze`` writes: the comparison table, report.md, metrics.json and the plot.

The table (:func:`table_rows`, :func:`paper_rows`) sets each segment's measured metrics
beside the paper's values and the closed-loop model's prediction (15)/(14); a chirp run's
cases (:mod:`sea_analysis.impedance`) give their fidelity bandwidth and a figure of
magnitude, phase and coherence against frequency (:func:`plot_frequency_responses`).
"""

from __future__ import annotations

import json
import math
import textwrap
from typing import Any, Sequence

import numpy as np

__all__ = ['HEADER', 'PAPER_HEADER', 'table_rows', 'paper_rows', 'markdown_table',
           'report_markdown', 'json_ready', 'plot_segments', 'plot_run',
           'plot_frequency_responses']

HEADER = ('experiment', 'metric', 'paper', 'ours without DOB', 'ours with DOB',
          'model prediction', 'model, no filters (paper\'s eqs.)')

# metric name, key in the segment metrics, key of the model's value, scale, format
_METRICS = (
    ('rise time 10-90 % [ms]', 'rise_time_s', 'model_rise_time_s', 1e3, '{:.1f}'),
    ('overshoot [%]', 'overshoot_percent', 'model_overshoot_percent', 1.0, '{:.1f}'),
    ('settling time 2 % [ms]', 'settling_time_s', 'model_settling_time_s', 1e3, '{:.1f}'),
    ('steady-state error [mrad]', 'steady_state_error_rad', 'model_steady_state_error_rad',
     1e3, '{:.4f}'),
    ('RMS error to the desired impedance [mrad]', 'rms_error_vs_desired_rad',
     'model_rms_error_vs_desired_rad', 1e3, '{:.4f}'),
    ('RMS error to the model [mrad]', 'model_rms_error_rad', None, 1e3, '{:.4f}'),
)


#: Interaction windows (Figs. 8-9): metric name, key, scale, format; the model column holds
#: ``model_<key>``, the last one ``desired_<key>`` (the desired impedance with the same hand).
_WINDOW_METRICS = (
    ('peak torque felt [N*m]', 'peak_felt_torque_N_m', 1.0, '{:.2f}'),
    ('RMS torque felt [N*m]', 'rms_felt_torque_N_m', 1.0, '{:.2f}'),
    ('loop width at zero position [N*m]', 'loop_width_at_zero_N_m', 1.0, '{:.2f}'),
    ('fitted stiffness [N*m/rad]', 'stiffness_N_m_per_rad', 1.0, '{:.1f}'),
    ('RMS felt torque error to the desired (12) [N*m]', 'rms_error_vs_desired_N_m', 1.0,
     '{:.2f}'),
)

#: Columns of the paper comparison (:func:`paper_rows`).
PAPER_HEADER = ('experiment', 'metric', 'paper: no DOB / DOB', 'ours without DOB',
                'ours with DOB', 'model: no DOB / DOB')

#: Frequency responses (a chirp run): metric name, key, format; the model column holds
#: ``model_<key>`` where there is one.
_RESPONSE_METRICS = (
    ('fidelity bandwidth, 1 dB and 10 deg of the desired (12) [Hz]', 'fidelity_bandwidth_hz',
     '{:.1f}'),
    ('largest error to the model (14) where coherent [dB]', 'max_error_to_model_db', '{:.2f}'),
    ('largest error to the model (14) where coherent [deg]', 'max_error_to_model_deg',
     '{:.1f}'),
    ('ticks with the current saturated', 'saturated_ticks', '{:.0f}'),
)

# Display unit, scale and format of a metric by the suffix of its key.
_UNITS = (('_hz', 'Hz', 1.0, '{:.1f}'), ('_db', 'dB', 1.0, '{:.2f}'),
          ('_deg', 'deg', 1.0, '{:.1f}'),
          ('_percent', '%', 1.0, '{:.1f}'), ('_N_m_per_rad', 'N*m/rad', 1.0, '{:.1f}'),
          ('_N_m', 'N*m', 1.0, '{:.2f}'), ('_rad', 'mrad', 1e3, '{:.2f}'),
          ('_s', 'ms', 1e3, '{:.1f}'))


def _unit(key: str) -> tuple[str, float, str]:
    for suffix, unit, scale, fmt in _UNITS:
        if key.endswith(suffix):
            return unit, scale, fmt
    return '-', 1.0, '{:.3g}'


def _cell(value, scale: float = 1.0, fmt: str = '{:.1f}') -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '-'
    text = fmt.format(value * scale)
    return text[1:] if text.startswith('-') and not text.strip('-0.') else text   # no '-0.0'


def _value(result: dict, key: str, scale: float = 1.0, fmt: str = '{:.1f}') -> str:
    # A fidelity bandwidth of None with a measured band: already outside at its lowest
    # frequency, i.e. below it.
    if key.endswith('fidelity_bandwidth_hz') and result.get(key) is None and \
            result.get('fidelity_from_hz') is not None and key in result:
        return f'< {result["fidelity_from_hz"]:g}'
    return _cell(result.get(key), scale, fmt)


def _describe(name: str, result: dict) -> str:
    if result['kind'] == 'reference':
        step = f'{result["reference_step_rad"]:+g} rad reference'
    else:
        step = f'{result["torque_step_N_m"]:+g} N*m torque'
    return f'{name}: {result["label"]} ({step} at {result["step_time_s"]:.3f} s)'


def table_rows(name: str, results: Sequence[dict]) -> list[tuple[str, ...]]:
    """Rows of the per-segment table (strings, :data:`HEADER`'s columns).

    One row per metric of each segment, and one row for the desired response (13) per
    impedance (Kpi, Kdi) of the reference steps::

        | experiment | metric | paper | ours without DOB | ours with DOB | model prediction | ...

    "ours" goes in the column of the DOB state the segment ran with; "model prediction" is
    the closed-loop model (15)/(14) with the controller's derivative filters for the
    segment's parameters, and the last column the paper's filter-free model. The paper's
    value is given where the segment is one of Fig. 5's (see
    :func:`sea_analysis.segments.segment_metrics`). A chirp run's cases give their fidelity
    bandwidth, the model's beside it.

    Interaction windows get the desired impedance (12) moved by the same hand as rows of
    their own, in the model column, like the desired (13) of the reference steps.
    """
    rows = []
    seen = set()
    for result in results:
        if result['kind'] != 'interaction':
            continue
        key = (result['parameters']['Kpi'], result['parameters']['Kdi'])
        if key in seen or result.get('desired_peak_felt_torque_N_m') is None:
            continue
        seen.add(key)
        for metric, metric_key, scale, fmt in _WINDOW_METRICS[:4]:
            rows.append((f'{name}: desired (12) moved by the same hand, Kpi = {key[0]:g}, '
                         f'Kdi = {key[1]:g}', metric, '-', '-', '-',
                         _cell(result.get('desired_' + metric_key), scale, fmt), '-'))
    for result in results:
        if result['kind'] != 'interaction':
            continue
        dob = bool(result['parameters'].get('dob_enabled'))
        experiment = (f'{name}: {result["label"]} (hand, {result["start_s"]:.3f}-'
                      f'{result["end_s"]:.3f} s)')
        for metric, key, scale, fmt in _WINDOW_METRICS:
            if key not in result:
                continue
            ours = _cell(result.get(key), scale, fmt)
            rows.append((experiment, metric, '-', '-' if dob else ours, ours if dob else '-',
                         _cell(result.get('model_' + key), scale, fmt), '-'))
    seen = set()
    for result in results:
        if result['kind'] != 'reference' or result.get('desired_rise_time_s') is None:
            continue
        key = (result['parameters']['Kpi'], result['parameters']['Kdi'])
        if key in seen:
            continue
        seen.add(key)
        rows.append((f'{name}: desired (13), Kpi = {key[0]:g}, Kdi = {key[1]:g}',
                     'rise time 10-90 % [ms]',
                     _cell(result.get('paper_desired_rise_time_s'), 1e3), '-', '-',
                     _cell(result['desired_rise_time_s'], 1e3), '-'))
    for result in results:
        if result['kind'] != 'frequency_response':
            continue
        dob = bool(result['parameters'].get('dob_enabled'))
        experiment = (f'{name}: {result["label"]} (chirp, {result["start_s"]:.3f}-'
                      f'{result["end_s"]:.3f} s)')
        for metric, key, fmt in _RESPONSE_METRICS:
            if key not in result:
                continue
            ours = _value(result, key, 1.0, fmt)
            rows.append((experiment, metric, '-', '-' if dob else ours, ours if dob else '-',
                         _value(result, 'model_' + key, 1.0, fmt), '-'))
    for result in results:
        if result['kind'] in ('interaction', 'frequency_response'):
            continue
        experiment = _describe(name, result)
        dob = bool(result['parameters'].get('dob_enabled'))
        for metric, key, model_key, scale, fmt in _METRICS:
            if key not in result:
                continue
            ours = _cell(result.get(key), scale, fmt)
            paper = _cell(result.get('paper_rise_time_s'), 1e3) if key == 'rise_time_s' \
                else '-'
            unfiltered = _cell(result.get('model_no_filters_rise_time_s'), 1e3) \
                if key == 'rise_time_s' else '-'
            model = _cell(result.get(model_key), scale, fmt) if model_key else '-'
            rows.append((experiment, metric, paper, '-' if dob else ours, ours if dob else '-',
                         model, unfiltered))
    return rows


def _paper_value(value, scale: float, fmt: str) -> str:
    if value is None:
        return '-'
    if isinstance(value, str):
        return value
    return _cell(float(value), scale, fmt)


def paper_rows(title: str, spec: Sequence[dict], results: Sequence[dict]
               ) -> list[tuple[str, ...]]:
    """The paper comparison of one run (:data:`PAPER_HEADER`'s columns).

    Parameters
    ----------
    title : str
        The experiment's name in the first column.
    spec : sequence of dict
        The experiment file's ``report`` rows: ``metric`` (a key of the segment or window
        metrics), ``name``, ``without`` and ``with`` (segment labels), ``paper`` (values in
        the metric's SI unit, or text).
    results : sequence of dict
        The run's segment and window metrics.
    """
    by_label = {}
    for result in results:
        by_label.setdefault(result['label'], result)    # the first segment of a label
    rows = []
    for row in spec:
        key = row['metric']
        unit, scale, fmt = _unit(key)
        sides = {side: by_label.get(row.get(side)) for side in ('without', 'with')}
        ours = {side: (_value(result, key, scale, fmt) if result is not None else
                       ('not found' if row.get(side) else '-'))
                for side, result in sides.items()}
        model = ' / '.join(_value(result, 'model_' + key, scale, fmt)
                           if result is not None else '-' for result in sides.values())
        if key.startswith('desired_'):
            # The desired impedance is a model, not a measurement: in the model column.
            model = ' / '.join(ours.values())
            ours = {'without': '-', 'with': '-'}
        paper = row.get('paper') or {}
        paper_text = ' / '.join(_paper_value(paper.get(side), scale, fmt)
                                for side in ('without', 'with'))
        rows.append((title, f'{row.get("name", key)} [{unit}]', paper_text, ours['without'],
                     ours['with'], model))
    return rows


def markdown_table(rows: Sequence[Sequence[str]], header: Sequence[str] = HEADER) -> str:
    """A Markdown table, columns padded so that it reads as plain text."""
    lines = [tuple(header), *rows]
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]

    def render(cells):
        return '| ' + ' | '.join(cell.ljust(w) if i < 2 else cell.rjust(w)
                                 for i, (cell, w) in enumerate(zip(cells, widths))) + ' |'

    rule = '| ' + ' | '.join('-' * w if i < 2 else '-' * (w - 1) + ':'
                             for i, w in enumerate(widths)) + ' |'
    return '\n'.join([render(header), rule, *[render(row) for row in rows]])


def report_markdown(summary: dict, rows: Sequence[Sequence[str]], plot_name) -> str:
    """report.md: what was read, how the segments were named, the table, warnings, the plot.

    ``plot_name`` is the plot's file name, or a mapping joint -> file name: for a summary of
    several joints (``per_joint``), one section per joint, its plant, parameters and plot.
    """
    if isinstance(plot_name, dict) and 'per_joint' in summary:
        return _joints_markdown(summary, rows, plot_name)
    if isinstance(plot_name, dict):
        plot_name = next(iter(plot_name.values()))
    lines = [
        f'# Analysis of {summary["experiment"]}',
        '',
        _bag_line(summary) + '.',
        '',
        f'Segments: {len(summary["segments"])}; each starts at a step of the reference or of '
        'the external torque and ends at the next step, the next parameter change or the end '
        'of data. ' + summary['label_rule'],
        '',
        f'Plant of the model: {summary["plant_source"]}. Controller parameters: '
        f'{summary["parameter_rule"]}',
        '',
    ]
    responses = [r for r in summary['segments'] if r['kind'] == 'frequency_response']
    if responses:
        first = responses[0]
        lines += [f'Frequency responses: theta_L / tau_ext = Pxy / Pxx (scipy.signal, one '
                  f'segment per period of the repeated chirp) with the coherence; the fidelity '
                  f'bandwidth is the band from the lowest frequency up to where the measured '
                  f'response first leaves {first["tolerance_db"]:g} dB and '
                  f'{first["tolerance_deg"]:g} degrees of the desired (12), counting only '
                  f'frequencies with a coherence of at least {first["coherence_threshold"]:g} '
                  '("< f": outside already at the lowest frequency f).', '']
    if summary.get('paper_table'):
        lines += ['## Against the paper', '',
                  'Rows from the experiment file\'s `report`: the segments compared (DOB off, '
                  'on) and the paper\'s values; "model" is the closed-loop model (15)/(14) '
                  'with the derivative filters for the same segments.', '',
                  markdown_table(summary['paper_table']['rows'], PAPER_HEADER), '']
    lines += ['## Every segment', '', markdown_table(rows), '']
    lines = [line for line in lines if line is not None]
    if summary['warnings']:
        lines += ['## Warnings', ''] + [f'- {w}' for w in summary['warnings']] + ['']
    notes = [(s['label'], s.get('step_time_s', s['start_s']), note)
             for s in summary['segments'] for note in s['notes']]
    warned = [(s['label'], s.get('step_time_s', s['start_s']), len(s['controller_warnings']))
              for s in summary['segments'] if s['controller_warnings']]
    if notes or warned:
        lines += ['## Notes per segment', '']
        lines += [f'- {label} at {t:.3f} s: {note}' for label, t, note in notes]
        lines += [f'- {label} at {t:.3f} s: {count} WARN/ERROR line(s) of the controller in '
                  '/rosout during the segment (see metrics.json, controller_warnings)'
                  for label, t, count in warned]
        lines.append('')
    lines += [f'![measured, model and desired output of each segment]({plot_name})', '']
    return '\n'.join(lines)


def _bag_line(summary: dict) -> str:
    """The report's sentence on the bag: its files, messages, reading speed, recorded time."""
    reading = summary['reading']
    return (f'Bag: `{summary["bag"]}` ({", ".join(summary["files"])}): '
            f'{reading["messages_in_bag"]} messages, {reading["messages_decoded"]} decoded, '
            f'{reading["seconds"]:.2f} s ({reading["messages_per_second"]:.0f} messages/s); '
            f'recorded time {summary["end_time_s"]:.4f} s')


def _joints_markdown(summary: dict, rows: Sequence[Sequence[str]], plots: dict) -> str:
    """report.md of several joints: the common lines, the tables, then a section per joint."""
    lines = [
        f'# Analysis of {summary["experiment"]}',
        '',
        _bag_line(summary) + f'; joints {", ".join(summary["joints"])}, each analysed on its '
        'own (the first column names the joint).',
        '',
        f'Segments: {len(summary["segments"])}; each starts at a step of the joint\'s reference '
        'or external torque and ends at its next step, the next change of its parameters or '
        'the end of data. ' + summary['label_rule'],
        '',
    ]
    if summary.get('paper_table'):
        lines += ['## Against the paper', '',
                  markdown_table(summary['paper_table']['rows'], PAPER_HEADER), '']
    lines += ['## Every segment', '', markdown_table(rows), '']
    if summary['warnings']:
        lines += ['## Warnings', ''] + [f'- {w}' for w in summary['warnings']] + ['']
    for joint, result in summary['per_joint'].items():
        mine = [s for s in summary['segments'] if s.get('joint') == joint]
        lines += [f'## Joint {joint}', '',
                  f'Segments: {len(mine)}. Plant of the model: {result["plant_source"]}. '
                  f'Controller parameters: {result["parameter_rule"]}', '']
        notes = [f'- {s["label"]} at {s.get("step_time_s", s["start_s"]):.3f} s: {note}'
                 for s in mine for note in s['notes']]
        if notes:
            lines += notes + ['']
        lines += [f'![measured, model and desired output of each segment of {joint}]'
                  f'({plots[joint]})', '']
    return '\n'.join(lines)


def json_ready(value: Any) -> Any:
    """``value`` with numpy scalars as Python numbers and NaN/inf as None (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def write_json(path: str, summary: dict) -> None:
    """metrics.json (strict JSON, two-space indent)."""
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(json_ready(summary), stream, indent=2, allow_nan=False)
        stream.write('\n')


def plot_run(results: Sequence[dict], path: str, title: str) -> None:
    """The run's PNG: step responses (:func:`plot_segments`), interaction windows, or both."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    responses = [r for r in results if r['kind'] == 'frequency_response'
                 and r.get('curves') is not None]
    if responses:
        plot_frequency_responses(responses, path, title)
        return
    steps = [r for r in results if r['kind'] != 'interaction' and r.get('curves') is not None]
    windows = [r for r in results if r['kind'] == 'interaction' and r.get('curves') is not None]
    if not windows:
        plot_segments(results, path, title)
        return
    kinds = [kind for kind in ('reference', 'external_torque')
             if any(r['kind'] == kind for r in steps)]
    fig, axes = plt.subplots(len(kinds) + 3, 1, figsize=(7.0, 3.2 * (len(kinds) + 3)), dpi=120,
                             squeeze=False)
    for ax, kind in zip(axes[:len(kinds), 0], kinds):
        _plot_steps(ax, [r for r in steps if r['kind'] == kind], kind)
    _plot_windows(axes[len(kinds):, 0], windows)
    fig.suptitle(textwrap.fill(title, 90), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_frequency_responses(results: Sequence[dict], path: str, title: str) -> None:
    """PNG of a chirp run: one column per case, magnitude, phase and coherence against frequency.

    Measured (solid, only where the coherence reaches the threshold; the other bands shaded
    and named), model (14) (dashed) and desired (12) (dotted); a vertical line at the
    fidelity bandwidth.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, len(results), figsize=(3.6 * len(results), 7.5), dpi=120,
                             squeeze=False, sharex=True, sharey='row')
    for column, result in enumerate(results):
        curves = result['curves']
        f, coherence = curves['frequency_hz'], curves['coherence']
        threshold = result['coherence_threshold']
        shown = np.where(coherence >= threshold, 1.0, np.nan)
        ax_mag, ax_phase, ax_coh = axes[:, column]
        for name, style, color in (('desired', ':', 'k'), ('model', '--', 'C1'),
                                   ('measured', '-', 'C0')):
            response = curves[name]
            if response is None:
                continue
            mask = shown if name == 'measured' else 1.0
            label = {'desired': 'desired (12)', 'model': 'model (14), filters',
                     'measured': 'measured'}[name]
            width = 2.0 if name == 'measured' else 1.2
            ax_mag.semilogx(f, 20.0 * np.log10(np.abs(response)) * mask, style, color=color,
                            linewidth=width, label=label)
            ax_phase.semilogx(f, np.degrees(np.unwrap(np.angle(response))) * mask, style,
                              color=color, linewidth=width, label=label)
        ax_coh.semilogx(f, coherence, color='C0')
        ax_coh.axhline(threshold, color='k', linestyle=':', linewidth=1.0)
        for n, (low, high) in enumerate(result.get('low_coherence_bands_hz', [])):
            for ax in (ax_mag, ax_phase, ax_coh):
                ax.axvspan(low, high, color='0.85', zorder=0,
                           label=f'coherence < {threshold:g}: not measured' if n == 0 and
                           ax is ax_mag else None)
        bandwidth = result.get('fidelity_bandwidth_hz')
        if bandwidth is not None:
            for ax in (ax_mag, ax_phase):
                ax.axvline(bandwidth, color='C2', linewidth=1.0,
                           label=f'fidelity bandwidth {bandwidth:.1f} Hz' if ax is ax_mag
                           else None)
        ax_mag.set_title(f'{result["label"]}\nfidelity bandwidth '
                         f'{_value(result, "fidelity_bandwidth_hz")} Hz', fontsize=8)
        ax_coh.set_xlabel('frequency [Hz]')
        ax_coh.set_ylim(0.0, 1.05)
        for ax in (ax_mag, ax_phase, ax_coh):
            ax.grid(True, which='both', alpha=0.3)
        ax_mag.legend(fontsize=6, loc='lower left')
    axes[0, 0].set_ylabel(r'$|\theta_L / \tau_{ext}|$ [dB re 1 rad/(N*m)]')
    axes[1, 0].set_ylabel('phase [deg]')
    axes[2, 0].set_ylabel('coherence [-]')
    fig.suptitle(textwrap.fill(title, 110), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _plot_windows(axes, windows: Sequence[dict]) -> None:
    """Fig. 8 (a) position and (b) felt torque against time, Fig. 9 torque against position."""
    import matplotlib.pyplot as plt
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    ax_pos, ax_torque, ax_loop = axes
    extent = 0.0
    for n, result in enumerate(windows):
        curves, color, name = result['curves'], colors[n % len(colors)], result['label']
        t = curves['time']
        ax_pos.plot(t, curves['position'], color=color, label=f'{name}: measured')
        ax_torque.plot(t, curves['torque'], color=color, linewidth=2.5, alpha=0.5,
                       label=f'{name}: measured')
        ax_loop.plot(curves['position'], curves['torque'], color=color, linewidth=1.5,
                     label=f'{name}: measured')
        if curves['model_torque'] is not None:
            ax_torque.plot(t, curves['model_torque'], color=color, linestyle='--',
                           linewidth=1.0, label=f'{name}: model (14) with the hand')
            ax_loop.plot(curves['model_position'], curves['model_torque'], color=color,
                         linestyle='--', linewidth=1.0, label=f'{name}: model (14)')
        extent = max(extent, float(np.max(np.abs(curves['position']))))
    first = windows[0]
    if first['curves']['desired_torque'] is not None:
        ax_torque.plot(first['curves']['time'], first['curves']['desired_torque'], color='k',
                       linestyle=':', linewidth=1.0, label=f'desired (12) with the hand '
                       f'({first["label"]}\'s motion)')
    kpi = float(first['parameters']['Kpi'])
    line = np.array([-extent, extent])
    ax_loop.plot(line, kpi * line, color='k', linestyle='--', linewidth=1.0,
                 label=f'ideal: Kpi = {kpi:g} N*m/rad')
    ax_pos.set_ylabel(r'output position $\theta_L$ [rad]')
    ax_pos.set_title('(a) motion imposed by the hand', fontsize=9)
    ax_torque.set_ylabel(r'torque felt (load cell) $\tau_{ext}$ [N*m]')
    ax_torque.set_title('(b) torque felt at the output', fontsize=9)
    for ax in (ax_pos, ax_torque):
        ax.set_xlabel('time from the start of the window [s]')
    ax_loop.set_xlabel(r'output position $\theta_L$ [rad]')
    ax_loop.set_ylabel(r'load cell torque $\tau_{ext}$ [N*m]')
    ax_loop.set_title('(c) torque against position (hysteresis)', fontsize=9)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, loc='best')


def _plot_steps(ax, mine: Sequence[dict], kind: str) -> None:
    """One panel of :func:`plot_segments`: the segments of one kind of step."""
    import matplotlib.pyplot as plt
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    horizon = 0.0
    desired_drawn = set()
    for n, result in enumerate(mine):
        curves, color = result['curves'], colors[n % len(colors)]
        sign = 1.0 if result['target_rad'] >= result['base_rad'] else -1.0
        t = curves['time']

        def rel(y):
            return sign * (y - result['base_rad'])

        name = result['label']
        # The model lies on the measurement: a wide pale line under a dashed one.
        ax.plot(t, rel(curves['measured']), color=color, linewidth=3.0, alpha=0.45,
                label=f'{name}: measured')
        if curves['model'] is not None:
            ax.plot(t, rel(curves['model']), color=color, linestyle='--', linewidth=1.2,
                    label=f'{name}: model (15)/(14), filters')
        key = (result['parameters']['Kpi'], result['parameters']['Kdi'],
               round(abs(result['target_rad'] - result['base_rad']), 12))
        if key not in desired_drawn:       # identical desired curves drawn once
            desired_drawn.add(key)
            eq = '(13)' if kind == 'reference' else '(12)'
            ax.plot(t, rel(curves['desired']), color='k', linestyle=':', linewidth=1.2,
                    label=f'desired {eq}, Kpi = {key[0]:g}, Kdi = {key[1]:g}')
        settle = result.get('settling_time_s') or t[-1]
        horizon = max(horizon, min(t[-1], 1.3 * settle))
    if horizon > 0.0:
        ax.set_xlim(0.0, horizon)
    ax.set_xlabel('time from the step [s]')
    what = 'reference' if kind == 'reference' else 'external torque'
    ax.set_ylabel(r'output position change $\theta_L$ [rad]')
    ax.set_title(f'{what} steps', fontsize=9)
    ax.grid(True, alpha=0.3)
    if mine:
        ax.legend(fontsize=6, loc='lower right', ncol=1)
    else:
        ax.text(0.5, 0.5, 'no step found', ha='center', transform=ax.transAxes)


def plot_segments(results: Sequence[dict], path: str, title: str) -> None:
    """PNG laid out like the paper's Fig. 5: output against time from each step.

    One panel per kind of step (reference, external torque); in each, one colour per segment:
    measured (solid), model (15)/(14) with filters (dashed), desired (12)/(13) (dotted). The
    output is drawn as its change from the equilibrium before the step, sign-flipped for a
    downward step, so that every curve rises like Fig. 5's.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    drawn = [r for r in results if r.get('curves') is not None]
    kinds = [kind for kind in ('reference', 'external_torque')
             if any(r['kind'] == kind for r in drawn)] or ['reference']
    fig, axes = plt.subplots(len(kinds), 1, figsize=(7.0, 4.2 * len(kinds)), dpi=120,
                             squeeze=False)
    for ax, kind in zip(axes[:, 0], kinds):
        _plot_steps(ax, [r for r in drawn if r['kind'] == kind], kind)
    fig.suptitle(textwrap.fill(title, 90), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
