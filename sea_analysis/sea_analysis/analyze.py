"""``sea_analyze <bag folder> [--output-dir DIR] [--joint NAME]``: the step metrics of a run.

Reads the bag without ROS into a recorded run (:mod:`sea_analysis.recorded_run`), finds the
segments and computes their metrics (:mod:`sea_analysis.segments`; windows moved from outside:
:mod:`sea_analysis.windows`, or, in a torque chirp run, :mod:`sea_analysis.impedance`'s
frequency responses), and writes ``metrics.json``, ``report.md`` and ``analysis.png``
(:mod:`sea_analysis.report`) into the output folder, by default the run folder that holds the
bag folder; each joint of the bag on its own (one plot each), or the one asked
for. The comparison table is printed last.

Exit codes: 0 done (also for a file cut short: analysed as far as it goes, with a warning);
2 a user's mistake (no such folder, not a bag, not MCAP, missing topics, bad options), as one
line on stderr.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from .recorded_run import BagError, locate_bag, read_run
from .runinfo import load_run_info

# python-control, scipy and matplotlib (sea_analysis.segments, .report) take seconds to import;
# they are imported once the bag has been read, so that a mistake is reported at once.

__all__ = ['analyse', 'write_outputs', 'plot_names', 'main', 'PLOT_NAME', 'UNITS']

PLOT_NAME = 'analysis.png'

#: Units of the per-segment keys of metrics.json that do not end in their unit.
UNITS = {
    'samples': '-', 'saturated_ticks': '-', 'overshoot_percent': '%',
    'model_overshoot_percent': '%', 'parameters': 'see parameter_units',
    'controller_warnings': 'time_s [s], level (rcl_interfaces/Log: 30 WARN, 40 ERROR)',
    'segments_averaged': '-', 'coherence_threshold': '-',
    'frequency_response': 'frequency_hz [Hz], coherence [-], *_magnitude_db [dB re 1 rad/(N*m)], '
                          '*_phase_deg [deg]',
    'suffixes': '_s [s], _rad [rad], _N_m [N*m], _percent [%], _hz [Hz], _db [dB], _deg [deg]',
}


def _default_output_dir(folder: str | None, mcap_path: str) -> str:
    if folder is not None:
        return os.path.dirname(folder) or '.'
    return os.path.dirname(os.path.abspath(mcap_path))


def _parameter_rule(segments: list, start_source: str | None) -> str:
    defaulted = sorted({name for s in segments for name, source in s.sources.items()
                        if source.startswith('default') and not name.startswith('nominal.')})
    nominal = any(source.startswith('default') for s in segments
                  for name, source in s.sources.items() if name.startswith('nominal.'))
    if not segments:
        return 'no segment.'
    text = ('Kpi, Kdi and dob_enabled as the controller reported them in controller_state at '
            'each step; the others from /parameter_events')
    if start_source:
        text += f' over the start values of {start_source}'
    if defaulted:
        text += ('; never changed and not in the bag, so the defaults of sea_core.params: '
                 + ', '.join(defaulted) + (' and nominal.*' if nominal else '') +
                 '. current_limit does not enter the linear model; a run that overrode another '
                 'of them at start (-p) is modelled with the wrong value (see '
                 'parameter_sources in metrics.json)')
    return text + '.'


def _joint_analysis(run, info, joint_name: str | None) -> dict:
    """The metrics of the joint ``run`` shows (see :func:`analyse`): its segments, windows,
    plant and where its parameters came from, and the warnings about it."""
    from sea_core.params import SeaParameterError

    from .recorded_run import joint_parameters
    from .runconfig import CONTROLLER_NODE, SIMULATOR_NODE, plant_for
    from .segments import find_segments, find_steps, segment_metrics
    from .impedance import chirp_for, chirp_window_metrics
    from .windows import find_windows, hand_for, window_metrics
    # Start parameters: experiment.yaml's, else the recorder's snapshot in the bag; each
    # joint's under the plain names (knee.Kpi as Kpi).
    controller, simulator, source = info.controller, info.simulator, 'experiment.yaml'
    if not controller and not simulator:
        controller = run.start_parameters(CONTROLLER_NODE)
        simulator = run.start_parameters(SIMULATOR_NODE)
        source = 'the bag (sea_record\'s parameter snapshot)'
    else:
        controller = joint_parameters(controller, run.joint_name, run.joints)
        simulator = joint_parameters(simulator, run.joint_name, run.joints)
    labels = info.labels_for(run.joint_name)
    try:
        plant, plant_source = plant_for(simulator, run, source)
        segments = find_segments(run, resolved=controller, labels=labels,
                                 resolved_source=source)
        results = [segment_metrics(run, segment, plant) for segment in segments]
        windows = find_windows(run, find_steps(run), resolved=controller, labels=labels,
                               resolved_source=source)
        hand, hand_source = hand_for(simulator, run, source) if windows else (None, 'not needed')
        chirp, chirp_source = chirp_for(simulator, run, source) if windows else \
            (None, 'not needed')
        if chirp is not None:
            # A torque chirp moves the output: each window is a frequency response.
            results += [chirp_window_metrics(run, window, plant, chirp) for window in windows]
        else:
            results += [window_metrics(run, window, plant, hand) for window in windows]
    except SeaParameterError as error:
        where = f' (joint {joint_name})' if joint_name else ''
        raise BagError(f'parameters of the run{where} are not valid: {error}') from None
    warnings = []
    during = [w for result in results for w in result['controller_warnings']]
    if during:
        texts = sorted({w['text'] for w in during})
        warnings.append(f'the controller logged {len(during)} WARN/ERROR line(s) during the '
                        f'segments (e.g. "{texts[0]}"): the measured response may be perturbed '
                        'there (times in metrics.json, controller_warnings)')
    if not segments and not windows:
        warnings.append('no step of the reference or of the external torque, and no stretch '
                        'with the output moved from outside, in the bag: nothing to measure')
    found = {result['label'] for result in results}
    for row in info.report_for(run.joint_name):
        for side in ('without', 'with'):
            if row.get(side) and row[side] not in found:
                warnings.append(f'report row {row.get("name", row["metric"])!r}: no segment '
                                f'labelled {row[side]!r} in the bag')
    if joint_name:
        warnings = [f'joint {joint_name}: {text}' for text in warnings]
        for result in results:
            result['joint'] = joint_name
    return {'end_time_s': run.end_time, 'plant': {name: getattr(plant, name)
                                                  for name in plant.__dataclass_fields__},
            'plant_source': plant_source, 'hand_source': hand_source,
            'chirp_source': chirp_source,
            'parameter_rule': _parameter_rule(segments + windows, source if controller else None),
            'segments': results, '_warnings': warnings}


def analyse(path: str, namespace: str = '', joint: str | None = None) -> dict:
    """Read a bag and compute every metric, for each joint of the bag or for ``joint``.

    Parameters
    ----------
    path : str
        Bag folder, its metadata.yaml, or an .mcap file.
    namespace : str
        Namespace of the actuator's topics; ``''`` for none.
    joint : str, optional
        The one joint to analyse; every joint of ``joint_states`` when omitted.

    Returns
    -------
    dict
        The summary that becomes metrics.json, with each segment's ``curves`` (ndarrays) for
        the plot, and ``_rows`` (the table) and ``_output_dir`` (the default output folder).
        For one joint (a bag of one, or ``joint`` given) its keys are those of a one-joint
        run: ``joint``, ``plant``, ``segments``, ... For several: ``joints``, ``per_joint``
        (by joint: ``end_time_s``, ``plant``, the sources and the parameter rule) and
        ``segments`` of every joint, each with its ``joint``; the table's rows name the
        joint beside the experiment (``fig5 (knee): ...``).

    Raises
    ------
    BagError
        For a bag that cannot be analysed (see :func:`sea_analysis.recorded_run.read_run`), or a
        ``joint`` it does not have.
    """
    bag = locate_bag(path)
    run = read_run(bag, namespace=namespace, joint=joint)
    info = load_run_info(bag.folder, bag.files[0])
    from sea_core.params import CONTROLLER_TABLE

    from .report import PAPER_HEADER, paper_rows, table_rows
    chosen = [joint] if joint is not None else list(run.joints)
    several = len(chosen) > 1
    per_joint = {name: _joint_analysis(run if name == run.joint_name else run.for_joint(name),
                                       info, name if several else None)
                 for name in chosen}
    warnings = run.warnings + info.warnings + [text for result in per_joint.values()
                                               for text in result.pop('_warnings')]
    label_rule = ('Segment labels: the experiment file\'s (experiment.yaml).' if info.labels
                  or info.joint_labels else
                  'Segment labels are derived from the parameters in force (DOB on or '
                  'off, and Kpt when it is not the default), as the experiment file\'s labels '
                  'are not in the bag; the paper\'s values (sea_core.fig5.PAPER_RISE_TIMES) '
                  'are matched by these labels, for reference steps with Fig. 5\'s Kpi = 100 '
                  'N*m/rad and Kdi = 7.36 N*m*s/rad.')
    reading = {'messages_in_bag': run.messages_read,
               'messages_decoded': run.messages_decoded, 'bytes': run.bytes_read,
               'seconds': run.seconds,
               'messages_per_second': run.messages_read / max(run.seconds, 1e-9),
               'decoded_per_second': run.messages_decoded / max(run.seconds, 1e-9)}
    summary: dict[str, Any] = {
        'experiment': info.name, 'experiment_source': info.source,
        'bag': bag.folder or bag.files[0], 'files': [os.path.basename(f) for f in bag.files],
        'cut_short': run.cut_short, 'warnings': warnings}
    titles = {name: f'{info.name} ({name})' if several else info.name for name in chosen}
    rows, paper = [], []
    for name, result in per_joint.items():
        rows += table_rows(titles[name], result['segments'])
        if info.report_for(name):
            paper += paper_rows(titles[name], info.report_for(name), result['segments'])
    if several:
        summary.update({
            'end_time_s': max(result['end_time_s'] for result in per_joint.values()),
            'joints': chosen, 'topics': run.topics, 'reading': reading, 'title': info.title,
            'label_rule': label_rule, 'units': UNITS,
            'parameter_units': {spec.name: spec.unit for spec in CONTROLLER_TABLE},
            'per_joint': {name: {key: value for key, value in result.items()
                                 if key != 'segments'} for name, result in per_joint.items()},
            'segments': [segment for result in per_joint.values()
                         for segment in result['segments']]})
    else:
        result = per_joint[chosen[0]]
        summary.update({
            'end_time_s': result['end_time_s'], 'joint': chosen[0], 'topics': run.topics,
            'reading': reading, 'plant': result['plant'], 'plant_source': result['plant_source'],
            'hand_source': result['hand_source'], 'chirp_source': result['chirp_source'],
            'title': info.title, 'label_rule': label_rule,
            'parameter_rule': result['parameter_rule'], 'units': UNITS,
            'parameter_units': {spec.name: spec.unit for spec in CONTROLLER_TABLE},
            'segments': result['segments']})
    summary['_rows'] = rows
    if info.report:
        summary['paper_table'] = {'header': list(PAPER_HEADER), 'rows': [list(r) for r in paper]}
    summary['_output_dir'] = _default_output_dir(bag.folder, bag.files[0])
    return summary


def plot_names(summary: dict) -> dict[str, str]:
    """The plot file of each joint: ``analysis.png`` for one, ``analysis_<joint>.png`` for
    each of several (by joint; the key ``''`` for a one-joint summary)."""
    if 'joints' not in summary:
        return {'': PLOT_NAME}
    stem, extension = os.path.splitext(PLOT_NAME)
    return {name: f'{stem}_{name}{extension}' for name in summary['joints']}


def write_outputs(summary: dict, output_dir: str) -> dict[str, str]:
    """Write metrics.json, report.md and the plot(s) into ``output_dir``; return their paths
    (by file name; a summary of several joints has one plot each, :func:`plot_names`, and
    ``analysis.png`` is then the first joint's).

    Raises
    ------
    OSError
        If the folder cannot be created or a file not written.
    """
    from .report import HEADER, plot_run, report_markdown, write_json
    os.makedirs(output_dir, exist_ok=True)
    plots = plot_names(summary)
    paths = {name: os.path.join(output_dir, name) for name in ('metrics.json', 'report.md')}
    title = summary.get('title') or summary['experiment']
    for joint, name in plots.items():
        paths[name] = os.path.join(output_dir, name)
        segments = [s for s in summary['segments'] if not joint or s.get('joint') == joint]
        plot_run(segments, paths[name], f'{title} ({joint})' if joint else title)
    paths.setdefault(PLOT_NAME, paths[next(iter(plots.values()))])
    rows = summary['_rows']
    clean = {key: value for key, value in summary.items() if not key.startswith('_')}
    clean['segments'] = [{k: v for k, v in s.items() if k != 'curves'}
                         for s in summary['segments']]
    clean['table'] = {'header': list(HEADER), 'rows': [list(row) for row in rows]}
    write_json(paths['metrics.json'], clean)
    with open(paths['report.md'], 'w', encoding='utf-8') as stream:
        stream.write(report_markdown(clean, rows, plots))
    return paths


def main(argv=None) -> int:
    """Command line of ``sea_analyze``."""
    parser = argparse.ArgumentParser(
        prog='sea_analyze',
        description='Step metrics of a recorded SEA run (a rosbag2 MCAP bag, read without ROS) '
                    'against the desired impedance (12)-(13) and the closed-loop model '
                    '(14)-(15), or the frequency response of a torque chirp run; writes '
                    'metrics.json, report.md and analysis.png.')
    parser.add_argument('bag', help='bag folder (metadata.yaml + .mcap), or an .mcap file')
    parser.add_argument('--output-dir', default=None,
                        help='folder for the outputs (default: the folder that holds the bag '
                             'folder, i.e. the run folder)')
    parser.add_argument('--namespace', default='',
                        help='namespace of the actuator\'s topics, e.g. /left_hip '
                             '(default: none)')
    parser.add_argument('--joint', default=None,
                        help='the one joint to analyse, by name (default: every joint of the '
                             'bag, each reported on its own)')
    args = parser.parse_args(argv)
    try:
        summary = analyse(args.bag, namespace=args.namespace, joint=args.joint)
    except BagError as error:
        print(f'sea_analyze: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    for warning in summary['warnings']:
        print(f'sea_analyze: warning: {warning}', file=sys.stderr)
    output_dir = args.output_dir or summary['_output_dir']
    try:
        paths = write_outputs(summary, output_dir)
    except OSError as error:
        where = error.filename or output_dir
        print(f'sea_analyze: error: cannot write into {where!r}: {error.strerror}',
              file=sys.stderr)
        return 2
    reading = summary['reading']
    print(f'Read {reading["messages_in_bag"]} messages ({reading["messages_decoded"]} decoded) '
          f'in {reading["seconds"]:.2f} s: {reading["messages_per_second"]:.0f} messages/s')
    plots = ', '.join(paths[name] for name in plot_names(summary).values())
    print(f'Wrote {paths["metrics.json"]}, {paths["report.md"]} and {plots}')
    print()
    from .report import PAPER_HEADER, markdown_table
    if summary.get('paper_table'):
        print(markdown_table(summary['paper_table']['rows'], PAPER_HEADER))
        print()
    print(markdown_table(summary['_rows']))
    return 0


if __name__ == '__main__':
    sys.exit(main())
