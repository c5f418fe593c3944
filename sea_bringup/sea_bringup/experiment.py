"""Experiments as declarative files (``config/experiments/*.yaml``): load and validate.

:func:`load_experiment` reads and checks a file (its keys are listed there),
:func:`run_experiment` plays it against the two nodes. Nothing about an experiment is
hard-coded in Python: the runner only plays the file.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import yaml

from sea_core.params import SeaParameterError, joints_spec, read_yaml_file
from sea_core.simulator import SIMULATOR_DEFAULTS

__all__ = ['ExperimentError', 'Event', 'Experiment', 'load_experiment', 'ros_arguments',
           'merged_parameters', 'run_experiment', 'main']


class ExperimentError(SeaParameterError):
    """An experiment file is missing, malformed or inconsistent (one line, names the key)."""


@dataclass(frozen=True)
class Event:
    """One scheduled action.

    Attributes
    ----------
    at : float >= 0
        Sim time [s].
    reference : tuple of float or None
        ``(position [rad], velocity [rad/s], feedforward_torque [N*m])`` from ``at`` on.
    parameters : dict or None
        Controller parameters to set at ``at``.
    label : str or None
        Name of the segment that starts here.
    joint : str or None
        The joint the event addresses (its reference; its parameters, named
        ``<joint>.<name>`` for a controller of several joints); None: every joint (a
        reference then holds for each joint of the controller, a parameter name is as given).
    """

    at: float
    reference: tuple[float, float, float] | None = None
    parameters: dict[str, Any] | None = None
    label: str | None = None
    joint: str | None = None


@dataclass(frozen=True)
class Experiment:
    """A validated experiment file (see the module docstring)."""

    name: str
    title: str
    path: str
    params_files: tuple[str, ...]
    duration: float
    seed: int
    controller: dict[str, Any] = field(default_factory=dict)
    simulator: dict[str, Any] = field(default_factory=dict)
    events: tuple[Event, ...] = ()
    report: tuple[dict, ...] = ()
    joints: tuple[str, ...] = ('sea_joint',)

    @property
    def references(self) -> list[Event]:
        """Reference events, in time order."""
        return [e for e in self.events if e.reference is not None]

    @property
    def parameter_changes(self) -> list[Event]:
        """Parameter events, in time order."""
        return [e for e in self.events if e.parameters is not None]


_KEYS = {'name', 'title', 'params_file', 'duration', 'seed', 'controller', 'simulator',
         'events', 'report'}
_REPORT_KEYS = {'metric', 'without', 'with', 'paper', 'name', 'joint'}
_EVENT_KEYS = {'at', 'reference', 'set', 'label', 'joint'}
#: [s] of sim time before a parameter change during which the simulator is paced, and its
#: pace then (real_time_factor: 1,000 steps/s at 5 kHz), so that the change lands within a
#: few ms of sim time of where it is planned.
SLOW_LEAD, SLOW_FACTOR = 0.2, 0.2
_REFERENCE_KEYS = ('position', 'velocity', 'feedforward_torque')


def _number(where: str, value, low=-math.inf, high=math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not low <= value <= high:
        raise ExperimentError(f'{where} = {value!r} must be a finite number in [{low:g}, {high:g}]')
    return float(value)


def _overrides(where: str, value) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise ExperimentError(f'{where} must map parameter names to values')
    for name, item in value.items():
        if isinstance(item, (dict, list)) or item is None:
            raise ExperimentError(f'{where}.{name} = {item!r} must be a single value')
    return dict(value)


def _joint(where: str, raw, joints: tuple[str, ...]) -> str | None:
    """The event's ``joint``, checked against the controller's joints (None: not given)."""
    joint = raw.get('joint')
    if joint is None:
        return None
    if not isinstance(joint, str) or joint not in joints:
        raise ExperimentError(f'{where}.joint = {joint!r} is not a joint of the controller '
                              f'(joints: {", ".join(joints)})')
    return joint


def _event(where: str, raw, duration: float, joints: tuple[str, ...] = ('sea_joint',)
           ) -> Event:
    if not isinstance(raw, dict):
        raise ExperimentError(f'{where} must be a map with "at" and "reference" or "set"')
    unknown = sorted(set(raw) - _EVENT_KEYS)
    if unknown:
        raise ExperimentError(f'{where}: unknown key(s) {", ".join(unknown)}; '
                              f'allowed: {", ".join(sorted(_EVENT_KEYS))}')
    if 'at' not in raw:
        raise ExperimentError(f'{where} has no "at" (sim time [s])')
    at = _number(f'{where}.at', raw['at'], 0.0, duration)
    label = raw.get('label')
    if label is not None and not isinstance(label, str):
        raise ExperimentError(f'{where}.label = {label!r} must be a string')
    if 'reference' in raw and 'set' in raw:
        raise ExperimentError(f'{where} must have one of "reference" and "set", not both')
    joint = _joint(where, raw, joints)
    if 'reference' not in raw and 'set' not in raw:
        if label is None:
            raise ExperimentError(f'{where} must have "reference", "set" or "label"')
        return Event(at=at, label=label, joint=joint)
    if 'set' in raw:
        parameters = _overrides(f'{where}.set', raw['set'])
        if not parameters:
            raise ExperimentError(f'{where}.set is empty')
        if len(joints) > 1:
            if joint is not None:
                # The joint's own parameters: <joint>.<name> on a controller of several.
                parameters = {f'{joint}.{name}': value for name, value in parameters.items()}
            else:
                # Names of one joint only (knee.Kpi, knee.Kdi) address that joint.
                owners = {name.split('.', 1)[0] for name in parameters}
                if len(owners) == 1 and next(iter(owners)) in joints and \
                        all('.' in name for name in parameters):
                    joint = next(iter(owners))
        return Event(at=at, parameters=parameters, label=label, joint=joint)
    reference = raw['reference']
    if isinstance(reference, dict):
        unknown = sorted(set(reference) - set(_REFERENCE_KEYS))
        if unknown:
            raise ExperimentError(f'{where}.reference: unknown key(s) {", ".join(unknown)}; '
                                  f'allowed: {", ".join(_REFERENCE_KEYS)}')
        values = tuple(_number(f'{where}.reference.{key}', reference.get(key, 0.0))
                       for key in _REFERENCE_KEYS)
    else:
        values = (_number(f'{where}.reference', reference), 0.0, 0.0)
    return Event(at=at, reference=values, label=label, joint=joint)


def load_experiment(path: str) -> Experiment:
    """Read and validate an experiment file.

    An experiment file holds one map ``experiment:`` with

    - ``name`` (str), ``title`` (str), ``params_file`` (a path, or a list of paths applied in
      order, later ones overriding, relative to the file: the base parameters of both nodes),
      ``duration`` [s] of sim time, ``seed`` (int);
    - ``controller`` and ``simulator``: parameter overrides at start (``-p name:=value``);
    - ``events``: in sim time, each ``{at: t, reference: theta [rad]}`` (or a map with
      ``position``, ``velocity``, ``feedforward_torque``), or ``{at: t, set: {name: value}}`` (a
      parameter change through the controller's parameter service, as ``ros2 param set`` does),
      with an optional ``label`` naming the segment that starts there; ``{at: t, label: ...}``
      alone names a segment the simulator starts (e.g. Fig. 7's mass drop). An optional
      ``joint: <name>`` (one of the controller's ``joints``, from its parameter files)
      addresses one joint: its reference (the other joints keep theirs), its parameters
      (``set: {Kpi: 300.0}`` sets ``<name>.Kpi`` on a controller of several joints, plain
      ``Kpi`` on one of one), its label. Without it a reference holds for every joint, and
      ``set`` names the parameters as the node has them (``knee.Kpi``, or node-wide ones);
      a one-joint file needs no ``joint``;
    - ``report`` (optional): the rows of the study's table, each ``{metric: <key of the
      analysis>, without: <label>, with: <label>, paper: {without: v, with: v}, name: <text>}``:
      the segments compared (by label, DOB off and on) and the paper's values in the metric's
      SI unit (or a short text where the paper gives none); with ``joint``, for that joint
      only (else for each joint analysed).

    Raises
    ------
    ExperimentError
        One line naming the file, the key and what is wrong.
    """
    document = read_yaml_file(path, 'experiment file', ExperimentError)
    if not isinstance(document, dict) or not isinstance(document.get('experiment'), dict):
        raise ExperimentError(f'experiment file {path!r} must hold a map "experiment:"')
    raw = document['experiment']
    where = f'{os.path.basename(path)}: experiment'
    unknown = sorted(set(raw) - _KEYS)
    if unknown:
        raise ExperimentError(f'{where}: unknown key(s) {", ".join(unknown)}; '
                              f'allowed: {", ".join(sorted(_KEYS))}')
    for key in ('name', 'params_file', 'duration', 'events'):
        if key not in raw:
            raise ExperimentError(f'{where} has no "{key}"')
    name = raw['name']
    if not isinstance(name, str) or not name.replace('_', '').isalnum():
        raise ExperimentError(f'{where}.name = {name!r} must be letters, digits and _')
    listed = raw['params_file'] if isinstance(raw['params_file'], list) \
        else [raw['params_file']]
    if not listed or not all(isinstance(item, str) for item in listed):
        raise ExperimentError(f'{where}.params_file = {raw["params_file"]!r} must be a path '
                              'or a non-empty list of paths')
    params_files = tuple(os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)),
                                                       item)) for item in listed)
    for params_file in params_files:
        if not os.path.isfile(params_file):
            raise ExperimentError(f'{where}.params_file: {params_file!r} does not exist')
    duration = _number(f'{where}.duration', raw['duration'], 1e-3, 1e5)
    seed = raw.get('seed', SIMULATOR_DEFAULTS['seed'])
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 31:
        raise ExperimentError(f'{where}.seed = {seed!r} must be an integer in [0, 2^31)')
    if not isinstance(raw['events'], list) or not raw['events']:
        raise ExperimentError(f'{where}.events must be a non-empty list')
    joints = _controller_joints(where, params_files)
    events = tuple(sorted((_event(f'{where}.events[{n}]', item, duration, joints)
                           for n, item in enumerate(raw['events'])), key=lambda e: e.at))
    return Experiment(name=name, title=str(raw.get('title', name)), path=os.path.abspath(path),
                      params_files=params_files, duration=duration, seed=seed,
                      controller=_overrides(f'{where}.controller', raw.get('controller')),
                      simulator=_overrides(f'{where}.simulator', raw.get('simulator')),
                      events=events, report=_report(f'{where}.report', raw.get('report'),
                                                    events, joints),
                      joints=joints)


def _controller_joints(where: str, params_files) -> tuple[str, ...]:
    """The controller's ``joints`` from its parameter files (the default without one)."""
    spec = joints_spec('joints of the controller')
    try:
        values = merged_parameters(params_files, 'sea_control_node')
    except SeaParameterError as error:
        if 'has a section for node' in str(error):
            return tuple(spec.default)
        raise ExperimentError(f'{where}.params_file: {error}') from None
    try:
        return tuple(spec.validate(values.get('joints', spec.default)))
    except SeaParameterError as error:
        raise ExperimentError(f'{where}.params_file: {error}') from None


def _report(where: str, raw, events: tuple[Event, ...], joints: tuple[str, ...] = ()
            ) -> tuple[dict, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ExperimentError(f'{where} must be a list of rows')
    labels = {event.label for event in events if event.label}
    rows = []
    for n, row in enumerate(raw):
        here = f'{where}[{n}]'
        if not isinstance(row, dict) or 'metric' not in row:
            raise ExperimentError(f'{here} must be a map with "metric"')
        unknown = sorted(set(row) - _REPORT_KEYS)
        if unknown:
            raise ExperimentError(f'{here}: unknown key(s) {", ".join(unknown)}; '
                                  f'allowed: {", ".join(sorted(_REPORT_KEYS))}')
        for side in ('without', 'with'):
            label = row.get(side)
            if label is not None and label not in labels:
                raise ExperimentError(f'{here}.{side} = {label!r} is not the label of an event '
                                      f'(labels: {", ".join(sorted(labels)) or "none"})')
        if row.get('without') is None and row.get('with') is None:
            raise ExperimentError(f'{here} needs "without" or "with" (a segment label)')
        paper = row.get('paper', {})
        if not isinstance(paper, dict) or set(paper) - {'without', 'with'} or not all(
                isinstance(v, (int, float, str)) and not isinstance(v, bool)
                for v in paper.values()):
            raise ExperimentError(f'{here}.paper = {paper!r} must map "without"/"with" to a '
                                  'number or a short text')
        entry = {'metric': str(row['metric']), 'name': str(row.get('name', row['metric'])),
                 'without': row.get('without'), 'with': row.get('with'),
                 'paper': dict(paper)}
        joint = _joint(here, row, joints)
        if joint is not None:
            entry['joint'] = joint
        rows.append(entry)
    return tuple(rows)


def ros_arguments(overrides: dict[str, Any]) -> list[str]:
    """``-p name:=value`` arguments for ``--ros-args`` (YAML-typed values, as rcl reads them)."""
    args = []
    for name, value in overrides.items():
        if isinstance(value, bool):
            text = str(value).lower()
        elif isinstance(value, float):
            text = repr(value)
            mantissa = text.split('e')[0]
            if 'e' in text and '.' not in mantissa:   # 1e-05 reads as a string in YAML 1.1
                text = text.replace('e', '.0e', 1)
        else:
            text = str(value)
        args += ['-p', f'{name}:={text}']
    return args


def run_experiment(experiment: Experiment, run_dir: str, record: bool = True,
                   log=print) -> dict:
    """Play an experiment in lockstep: both nodes, the recorder, the events; as a user would.

    References are published ahead, stamped with the sim time they apply from; parameter
    changes go through the controller's parameter service once the simulation has reached
    their time (the tick they take effect at is in the bag's ``/parameter_events``).

    Parameters
    ----------
    experiment : Experiment
    run_dir : str
        Existing folder; the bag goes to ``<run_dir>/bag`` and the node logs to ``<run_dir>``.
    record : bool
        Start ``sea_record`` beside the nodes.

    Returns
    -------
    dict
        ``bag`` (folder or None), ``applied`` (list of (planned, actual sim time [s], values)),
        ``codes`` (exit codes of every process).
    """
    from sea_ros_common import interfaces as io

    from .client import Parameters, wait_for
    from .processes import NodeProcess
    from .session import LockstepSession, wait_recorder_subscribed

    sim_args = ros_arguments({'seed': experiment.seed, **experiment.simulator})
    bag = os.path.join(run_dir, 'bag') if record else None
    recorder = NodeProcess('sea_bag', 'sea_record',
                           ['-p', f'output:={bag}', '-p', 'use_sim_time:=true'], run_dir,
                           tag='recorder') if record else None
    applied, codes = [], {}
    _write_run_info(experiment, run_dir)
    with LockstepSession(experiment.params_files, experiment.duration, run_dir,
                         controller_args=ros_arguments(experiment.controller),
                         sim_args=sim_args, tag=experiment.name,
                         recorders=1 if record else 0) as run:
        try:
            for event in experiment.references:
                # One joint's reference by name; else every joint's, in the controller's order.
                names = [event.joint] if event.joint else []
                count = 1 if event.joint else len(experiment.joints)
                run.publish_reference(event.at, *[[value] * count for value in event.reference],
                                      joints=names)
            if recorder is not None:
                recorder.start()
                wait_recorder_subscribed(run.client.node, [
                    f'/{io.MOTOR_CURRENT_COMMAND}', f'/{io.CONTROLLER_STATE}',
                    f'/{io.IMPEDANCE_REFERENCE}'])
                # The controller's start parameters in the bag before anything can change.
                wait_for(lambda: 'parameters of /sea_control_node: ' in recorder.output(), 60.0,
                         'sea_record to write the controller\'s parameters')
            run.start_simulator()
            run.wait_until(0.0, timeout=120.0)
            log(f'{experiment.name}: running {experiment.duration:g} s of sim time')
            started = time.monotonic()
            # Progress lines at every tenth of the run, between the events.
            marks = [Event(at=experiment.duration * n / 10.0) for n in range(1, 10)]
            simulator = Parameters(run.client, '/sea_plant_sim_node')
            for event in sorted([*experiment.events, *marks], key=lambda e: e.at):
                if event.parameters is not None:
                    # A change goes over the parameter services, whose wall-clock latency a
                    # free-running lockstep pair turns into sim time (0.1 s of wall at 4,000
                    # steps/s is 0.4 s): the simulator is paced for the last SLOW_LEAD s of sim
                    # time before it, and runs free again once the controller has it. Lockstep
                    # results do not depend on the pace, only where the change lands.
                    run.wait_until(max(event.at - SLOW_LEAD, 0.0))
                    simulator.set(real_time_factor=SLOW_FACTOR)
                run.wait_until(event.at)
                if event.reference is None and event.parameters is None and \
                        event.label is None:
                    elapsed = time.monotonic() - started
                    steps = run.received()
                    log(f'  {experiment.name}: {100.0 * event.at / experiment.duration:3.0f} % '
                        f'({run.sim_time():.2f} of {experiment.duration:g} s sim time, '
                        f'{steps / max(elapsed, 1e-9):.0f} steps/s)')
                elif event.parameters is not None:
                    now = run.sim_time()
                    # One event, one change: atomically, so that its parameters take effect
                    # at one tick (set_parameters applies them one by one, ticks between).
                    from rclpy.parameter import Parameter
                    result = run.parameters.set_atomically_raw(
                        [Parameter(name, value=value) for name, value in event.parameters.items()])
                    refused = [] if result.successful else [
                        f'{", ".join(event.parameters)}: {result.reason}']
                    if refused:
                        raise RuntimeError(f'parameter change at {event.at:g} s refused: '
                                           + '; '.join(refused))
                    applied.append((event.at, now, dict(event.parameters)))
                    log(f'  t = {now:6.3f} s: set {event.parameters}')
                    simulator.set(real_time_factor=0.0)
                elif event.reference is not None:
                    log(f'  t = {event.at:6.3f} s: reference {event.reference[0]:g} rad'
                        + (f' of {event.joint}' if event.joint else '')
                        + (f'  ({event.label})' if event.label else ''))
                else:
                    log(f'  t = {event.at:6.3f} s: {event.label}')
            codes.update(run.wait_done())
        finally:
            if recorder is not None:
                codes['recorder'] = recorder.stop()
    if any(codes.values()):
        raise RuntimeError(f'exit codes {codes}; logs in {run_dir}')
    _write_run_info(experiment, run_dir, applied)
    return {'bag': bag, 'applied': applied, 'codes': codes}


def _event_map(event: Event) -> dict:
    entry = {'at': event.at}
    if event.reference is not None:
        entry['reference'] = dict(zip(_REFERENCE_KEYS, event.reference))
    elif event.parameters is not None:
        entry['set'] = dict(event.parameters)
    if event.label is not None:
        entry['label'] = event.label
    if event.joint is not None:
        entry['joint'] = event.joint
    return entry


def merged_parameters(params_files, node: str) -> dict[str, Any]:
    """The flat parameters of ``node`` from several parameter files, later ones overriding.

    A file without a section for the node adds nothing; at least one must have one.

    Raises
    ------
    SeaParameterError
        If a file cannot be read, or none has a section for the node.
    """
    from sea_core.params import load_parameter_file
    values: dict[str, Any] = {}
    found = []
    for path in params_files:
        try:
            values.update(load_parameter_file(path, node))
            found.append(path)
        except SeaParameterError as error:
            if 'has no section for node' not in str(error):
                raise
    if not found:
        raise SeaParameterError(f'no parameter file of {", ".join(params_files)} has a section '
                                f'for node {node!r}')
    return values


def _write_run_info(experiment: Experiment, run_dir: str, applied=None) -> None:
    """``<run_dir>/experiment.yaml``: what the bag does not hold (labels, start parameters)."""
    info = {
        'experiment': {'name': experiment.name, 'title': experiment.title,
                       'source': experiment.path, 'params_files': list(experiment.params_files),
                       'duration': experiment.duration,
                       'seed': experiment.seed, 'controller': experiment.controller,
                       'simulator': experiment.simulator,
                       'events': [_event_map(e) for e in experiment.events],
                       'report': [dict(row) for row in experiment.report]},
        'resolved': {
            'sea_control_node': {**merged_parameters(experiment.params_files,
                                                     'sea_control_node'),
                                 **experiment.controller},
            'sea_plant_sim_node': {**merged_parameters(experiment.params_files,
                                                       'sea_plant_sim_node'),
                                   'seed': experiment.seed, **experiment.simulator}},
    }
    if applied is not None:
        info['applied'] = [{'planned': planned, 'at': actual, 'set': values}
                           for planned, actual, values in applied]
    with open(os.path.join(run_dir, 'experiment.yaml'), 'w', encoding='utf-8') as stream:
        yaml.safe_dump(info, stream, sort_keys=False)


def new_run_folder(prog: str, parent: str, name: str) -> str | None:
    """Create ``<parent>/<name>_<YYYYmmdd_HHMMSS>``; None, said on stderr, if it cannot be."""
    import datetime
    import sys
    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    folder = os.path.join(parent, f'{name}_{stamp}')
    try:
        os.makedirs(folder, exist_ok=False)
    except OSError as error:
        print(f'{prog}: error: cannot create {folder!r}: {error.strerror}', file=sys.stderr)
        return None
    return folder


def main(argv=None) -> int:
    """Command line of ``sea_experiment``."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(
        prog='sea_experiment',
        description='Run an experiment file in lockstep and record it to a rosbag2 (MCAP) bag.')
    parser.add_argument('experiment', help='experiment file, e.g. config/experiments/fig5.yaml')
    parser.add_argument('--output-dir', default='bags',
                        help='folder in which the run folder <name>_<time> is created '
                             '(default: %(default)s)')
    parser.add_argument('--no-record', action='store_true', help='run without the recorder')
    args = parser.parse_args(argv)
    from .processes import stop_children_on_sigterm
    stop_children_on_sigterm()
    try:
        experiment = load_experiment(args.experiment)
    except ExperimentError as error:
        print(f'sea_experiment: error: {error}', file=sys.stderr)
        return 2
    run_dir = new_run_folder('sea_experiment', args.output_dir, experiment.name)
    if run_dir is None:
        return 2
    try:
        result = run_experiment(experiment, run_dir, record=not args.no_record)
    except (RuntimeError, AssertionError, SeaParameterError) as error:
        print(f'sea_experiment: error: {error}', file=sys.stderr)
        return 1
    print(f'{experiment.name}: done; ' + (f'bag in {result["bag"]}' if result['bag']
                                          else f'logs in {run_dir}'))
    return 0
