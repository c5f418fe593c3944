"""sea_study: the paper's study end to end, every experiment recorded and analysed.

For each experiment file (default: every ``config/experiments/*.yaml``, in name order): play
it in lockstep with the recorder, then analyse the bag alone into the run folder
(:func:`run_study`); one ``report.md`` compares every experiment with the paper in one table.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time

from sea_core.params import SeaParameterError

from .experiment import ExperimentError, load_experiment, new_run_folder, run_experiment
from .processes import stop_children_on_sigterm

__all__ = ['run_study', 'study_markdown', 'main']


def run_study(experiments, study_dir: str, log=print) -> list[dict]:
    """Run, record and analyse each experiment into ``study_dir/<name>``.

    Each is played in lockstep with the recorder (:func:`sea_bringup.experiment.run_experiment`,
    with a progress line every tenth of the run), then its bag is analysed alone
    (:func:`sea_analysis.analyze.analyse`) into the run folder. A run that fails is reported
    and the others still run (:func:`main` then exits 1; it checks all files before the
    first run starts). Output: ``<output-dir>/study_<time>/`` with one run folder per
    experiment (``experiment.yaml``, ``bag/``, the node logs, ``metrics.json``,
    ``report.md``, ``analysis.png``) and ``report.md``: the paper comparison of every
    experiment in one table, which is printed at the end with the paths.

    Returns
    -------
    list of dict
        Per experiment: ``name``, ``title``, ``run_dir``, ``seconds`` (wall), and either
        ``summary`` (the analysis) and ``paths`` (its files) or ``error`` (one line).
    """
    from sea_analysis.analyze import analyse, write_outputs
    from sea_analysis.recorded_run import BagError

    outcomes = []
    for number, experiment in enumerate(experiments, 1):
        run_dir = os.path.join(study_dir, experiment.name)
        os.makedirs(run_dir, exist_ok=False)
        log(f'[{number}/{len(experiments)}] {experiment.title}')
        started = time.monotonic()
        outcome = {'name': experiment.name, 'title': experiment.title, 'run_dir': run_dir}
        try:
            result = run_experiment(experiment, run_dir, log=log)
            summary = analyse(result['bag'])
            outcome['paths'] = write_outputs(summary, run_dir)
            outcome['summary'] = summary
            for warning in summary['warnings']:
                log(f'  {experiment.name}: analysis warning: {warning}')
        except (RuntimeError, AssertionError, SeaParameterError, BagError, OSError) as error:
            outcome['error'] = str(error).splitlines()[0] if str(error) else repr(error)
            log(f'  {experiment.name}: FAILED: {outcome["error"]}')
        outcome['seconds'] = time.monotonic() - started
        log(f'  {experiment.name}: {outcome["seconds"]:.0f} s')
        outcomes.append(outcome)
    return outcomes


def _rows(outcomes) -> list[tuple[str, ...]]:
    rows = []
    for outcome in outcomes:
        table = (outcome.get('summary') or {}).get('paper_table')
        if table:
            rows += [tuple(row) for row in table['rows']]
        elif 'error' in outcome:
            rows.append((outcome['name'], f'FAILED: {outcome["error"]}', '-', '-', '-', '-'))
    return rows


def _plots(outcome) -> list[str]:
    """The plot files of a run (one per joint of a bag of several), by file name."""
    return sorted({os.path.basename(path) for path in (outcome.get('paths') or {}).values()
                   if path.endswith('.png')}) or ['analysis.png']


def study_markdown(outcomes, study_dir: str) -> str:
    """The study's report.md: the table of every experiment, then each run's files."""
    from sea_analysis.report import PAPER_HEADER, markdown_table

    lines = ['# The paper\'s study, re-made from recorded runs', '',
             'Each experiment ran in lockstep (two ROS 2 processes over DDS, 5 kHz), recorded '
             'to a rosbag2 MCAP bag and analysed from the bag alone. "paper" holds the '
             'paper\'s numbers (or its words where it gives none); the non-idealities of '
             'Figs. 6-9 were calibrated on the no-DOB numbers only '
             '(config/testbed_calibration.yaml), so every DOB column is a prediction. '
             '"model" is the closed-loop model (15)/(14) with the derivative filters, linear '
             'and without friction.', '',
             markdown_table(_rows(outcomes), PAPER_HEADER), '']
    for outcome in outcomes:
        rel = os.path.relpath(outcome['run_dir'], study_dir)
        lines.append(f'## {outcome["title"]}')
        lines.append('')
        if 'error' in outcome:
            lines += [f'FAILED: {outcome["error"]} (logs in `{rel}`)', '']
            continue
        lines += [f'Run folder `{rel}`: bag `{rel}/bag`, [report]({rel}/report.md), '
                  f'metrics `{rel}/metrics.json`; {outcome["seconds"]:.0f} s wall time.', '']
        lines += [f'![{outcome["name"]}]({rel}/{name})' for name in _plots(outcome)] + ['']
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Command line of ``sea_study``."""
    parser = argparse.ArgumentParser(
        prog='sea_study',
        description='Run the paper\'s experiments in lockstep, record each to a bag, analyse '
                    'each from its bag, and print the comparison with the paper.')
    parser.add_argument('experiments', nargs='*',
                        help='experiment files (default: config/experiments/*.yaml)')
    parser.add_argument('--output-dir', default='bags',
                        help='folder in which study_<time> is created (default: %(default)s)')
    args = parser.parse_args(argv)
    stop_children_on_sigterm()
    files = args.experiments or sorted(glob.glob(os.path.join('config', 'experiments',
                                                              '*.yaml')))
    if not files:
        print('sea_study: error: no experiment file given and none in config/experiments/',
              file=sys.stderr)
        return 2
    try:
        experiments = [load_experiment(path) for path in files]
    except ExperimentError as error:
        print(f'sea_study: error: {error}', file=sys.stderr)
        return 2
    names = [e.name for e in experiments]
    if len(set(names)) != len(names):
        print(f'sea_study: error: experiment names repeat: {", ".join(names)}', file=sys.stderr)
        return 2
    study_dir = new_run_folder('sea_study', args.output_dir, 'study')
    if study_dir is None:
        return 2
    print(f'sea_study: {len(experiments)} experiments into {study_dir}', flush=True)
    try:
        outcomes = run_study(experiments, study_dir,
                             log=lambda text: print(text, flush=True))
    except KeyboardInterrupt:
        print(f'sea_study: interrupted; what ran is in {study_dir}', file=sys.stderr)
        return 130
    report = os.path.join(study_dir, 'report.md')
    with open(report, 'w', encoding='utf-8') as stream:
        stream.write(study_markdown(outcomes, study_dir) + '\n')
    from sea_analysis.report import PAPER_HEADER, markdown_table
    print()
    print(markdown_table(_rows(outcomes), PAPER_HEADER))
    print()
    for outcome in outcomes:
        where = outcome['run_dir']
        print(f'{outcome["name"]}: ' + (f'FAILED ({outcome["error"]}), logs in {where}'
                                        if 'error' in outcome else
                                        f'bag {where}/bag, plot ' + ', '.join(
                                            f'{where}/{name}' for name in _plots(outcome)) +
                                        f', report {where}/report.md'))
    print(f'Study report: {report}')
    return 1 if any('error' in outcome for outcome in outcomes) else 0


if __name__ == '__main__':
    sys.exit(main())
