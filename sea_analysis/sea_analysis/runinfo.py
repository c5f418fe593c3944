"""What the bag does not hold about a run: its name, the segment labels, the start parameters.

The bag has the topics, not the experiment file: the labels of its events and the parameters
given at start (``-p current_limit:=100000.0``) never change, so no ``/parameter_events``
message carries them. :func:`load_run_info` fills them in from ``experiment.yaml`` or, without
one, from the run folder's name.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from typing import Any

import yaml

from sea_core.params import flatten

__all__ = ['RunInfo', 'load_run_info']

_RUN_FOLDER = re.compile(r'^(?P<name>.+)_\d{8}_\d{6}$')


@dataclass
class RunInfo:
    """Name, labels and start parameters of a run, from ``experiment.yaml`` or the folder name.

    Attributes
    ----------
    name : str
        Experiment name (``fig5``).
    source : str
        ``'experiment.yaml'``, ``'run folder name'`` or ``'file name'`` (a bare .mcap).
    labels : dict of float to str
        Segment label by the time [s] of the event that starts it (a reference, a parameter
        change, or a label alone for what the simulator starts, e.g. a mass drop), for the
        events of every joint.
    joint_labels : dict of str to dict
        The labels of the events that address one joint (``joint: knee``), by joint.
    report : list of dict
        The experiment file's ``report`` rows (empty without experiment.yaml); a row with a
        ``joint`` is for that joint only.
    title : str
        The experiment's title (its name without experiment.yaml).
    controller, simulator : dict
        Flat parameters of each node at start (empty without experiment.yaml).
    warnings : list of str
    """

    name: str
    source: str
    labels: dict[float, str] = field(default_factory=dict)
    joint_labels: dict[str, dict[float, str]] = field(default_factory=dict)
    report: list[dict] = field(default_factory=list)
    title: str = ''
    controller: dict[str, Any] = field(default_factory=dict)
    simulator: dict[str, Any] = field(default_factory=dict)
    path: str | None = None
    warnings: list[str] = field(default_factory=list)

    def labels_for(self, joint: str | None) -> dict[float, str]:
        """The labels of ``joint``'s segments: every joint's, and its own."""
        return {**self.labels, **self.joint_labels.get(joint or '', {})}

    def report_for(self, joint: str | None) -> list[dict]:
        """The ``report`` rows of ``joint``: those without a joint, and its own."""
        return [row for row in self.report if row.get('joint') in (None, joint)]


def _mapping(tree: Any) -> dict:
    return tree if isinstance(tree, dict) else {}


def _from_file(path: str, info: RunInfo) -> None:
    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as error:
        info.warnings.append(f'{path!r} cannot be read ({type(error).__name__}); ignored')
        return
    experiment = document.get('experiment') if isinstance(document, dict) else None
    if not isinstance(experiment, dict):
        info.warnings.append(f'{path!r} has no map "experiment:"; ignored')
        return
    info.path, info.source = path, 'experiment.yaml'
    if isinstance(experiment.get('name'), str):
        info.name = experiment['name']
    if isinstance(experiment.get('title'), str):
        info.title = experiment['title']
    for event in experiment.get('events') or []:
        if isinstance(event, dict) and isinstance(event.get('label'), str) \
                and isinstance(event.get('at'), (int, float)):
            joint = event.get('joint')
            where = info.joint_labels.setdefault(joint, {}) if isinstance(joint, str) \
                else info.labels
            where[float(event['at'])] = event['label']
    info.report = [row for row in experiment.get('report') or []
                   if isinstance(row, dict) and isinstance(row.get('metric'), str)]
    resolved = document.get('resolved') or {}
    if isinstance(resolved, dict):
        info.controller = flatten(_mapping(resolved.get('sea_control_node')))
        info.simulator = flatten(_mapping(resolved.get('sea_plant_sim_node')))


def load_run_info(bag_folder: str | None, mcap_path: str) -> RunInfo:
    """Look for ``experiment.yaml`` beside the bag, else name the run from its folders.

    Two sources, in this order:

    1. ``experiment.yaml`` in the bag folder or in the run folder above it, when present. This is
       the file the experiment runner (``sea_bringup.experiment``) writes::

           experiment:                 # the experiment file's map as loaded: name, title,
             name: fig5                # duration, seed, events (with their labels)
             events:                   # (``joint: knee``: the event addresses that joint)
               - {at: 0.1, reference: 0.05, label: "no DOB"}
               - {at: 1.3, set: {dob_enabled: true}}
             report:                   # the rows of the paper comparison (see report.py)
               - {metric: rise_time_s, without: "no DOB", with: "DOB", paper: {...}}
           resolved:                   # every parameter of each node at start: the params_file
             sea_control_node: {Kpi: 100.0, ..., current_limit: 100000.0, nominal.Jm: 0.00013}
             sea_plant_sim_node: {plant.Jm: 0.00013, ..., nonideal.motor_coulomb: 0.0}

       Flat names (``nominal.Jm``) or nested maps (``nominal: {Jm: ...}``) are both read.
    2. Otherwise the run folder's name, ``<experiment>_<YYYYmmdd>_<HHMMSS>`` as ``sea_experiment``
       names it, gives the experiment's name; labels are derived from the parameters in force
       (:func:`sea_analysis.segments.label_for`), and parameters never changed take the
       defaults of :mod:`sea_core.params`.

    Parameters
    ----------
    bag_folder : str or None
        The bag folder (None for a bare .mcap file).
    mcap_path : str
        The first .mcap file.
    """
    folder = bag_folder or os.path.dirname(os.path.abspath(mcap_path))
    run_folder = os.path.dirname(folder)
    match = _RUN_FOLDER.match(os.path.basename(run_folder)) or \
        _RUN_FOLDER.match(os.path.basename(folder))
    if match:
        info = RunInfo(name=match.group('name'), source='run folder name')
    elif bag_folder is not None:
        info = RunInfo(name=os.path.basename(run_folder) or os.path.basename(folder),
                       source='run folder name')
    else:
        info = RunInfo(name=os.path.splitext(os.path.basename(mcap_path))[0],
                       source='file name')
    for candidate in (os.path.join(folder, 'experiment.yaml'),
                      os.path.join(run_folder, 'experiment.yaml')):
        if os.path.isfile(candidate):
            _from_file(candidate, info)
            break
    info.title = info.title or info.name
    return info
