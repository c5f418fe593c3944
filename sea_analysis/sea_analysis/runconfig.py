"""The run's configuration: which controller and simulator parameters held when.

Read from what a bag (and an ``experiment.yaml`` beside it) holds: start values, the nodes'
``/parameter_events`` and the gains ``controller_state`` reports. Segments (steps) and windows
(interaction runs) both take their parameters from here. In a bag of several joints the run
shows one joint, its parameters under the plain names
(:func:`sea_analysis.recorded_run.joint_parameters`).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from sea_core.actuator import EnvironmentConfig, environment_from_mapping
from sea_core.params import (CONTROLLER_TABLE, PLANT_TABLE, PlantParameters, SeaParameterError,
                             plant_from_mapping)

from .recorded_run import RecordedRun

__all__ = ['CONTROLLER_NODE', 'SIMULATOR_NODE', 'MODEL_PARAMETERS', 'controller_defaults',
           'sample_period', 'controller_changes', 'parameter_change_times', 'parameters_at',
           'start_parameters', 'plant_for', 'environment_for', 'simulator_values']

CONTROLLER_NODE = 'sea_control_node'
SIMULATOR_NODE = 'sea_plant_sim_node'

MODEL_PARAMETERS = {spec.name for spec in CONTROLLER_TABLE} | \
    {f'nominal.{spec.name}' for spec in PLANT_TABLE}


def controller_defaults() -> dict[str, Any]:
    """Flat defaults of the controller's model parameters (sea_core.params, Table I)."""
    values = {spec.name: spec.default for spec in CONTROLLER_TABLE}
    values.update({f'nominal.{spec.name}': spec.default for spec in PLANT_TABLE})
    return values


def sample_period(times: np.ndarray) -> float:
    """Median sample period [s] (1 ms when there are not two samples)."""
    return float(np.median(np.diff(times))) if times.size > 1 else 1e-3


def controller_changes(run: RecordedRun):
    return [change for change in run.parameter_changes
            if change.node.rstrip('/').endswith(CONTROLLER_NODE)]


def parameter_change_times(run: RecordedRun, after: float) -> np.ndarray:
    """Times [s] at which a controller parameter changed (events, or the state's gains)."""
    times = [change.time for change in controller_changes(run)
             if not change.declared and change.time > after]
    cs = run.controller_state
    for name in ('kpi', 'kdi', 'dob_enabled'):
        values = cs[name]
        times += list(cs['time'][np.nonzero(values[1:] != values[:-1])[0] + 1])
    return np.unique(np.asarray(times, dtype=float))


def parameters_at(run: RecordedRun, at: float, start_values: Mapping[str, Any],
                   start_sources: Mapping[str, str], changes, eps: float):
    """Controller parameters in force at ``at`` [s] and where each came from."""
    cs = run.controller_state
    values, sources = dict(start_values), dict(start_sources)
    for change in changes:
        if change.time > at + eps:
            break
        for name, value in change.values.items():
            if name in MODEL_PARAMETERS:
                values[name] = value
                sources[name] = '/parameter_events' + (' (declared)' if change.declared
                                                       else '')
    tick = min(int(np.searchsorted(cs['time'], at - eps)), cs['time'].size - 1)
    for name, state_name in (('Kpi', 'kpi'), ('Kdi', 'kdi'), ('dob_enabled', 'dob_enabled')):
        value = cs[state_name][tick]
        values[name] = bool(value) if name == 'dob_enabled' else float(value)
        sources[name] = 'controller_state'
    return values, sources


def start_parameters(resolved: Mapping[str, Any] | None,
                      source: str = 'experiment.yaml') -> tuple[dict, dict]:
    values = controller_defaults()
    sources = {name: 'default (sea_core.params)' for name in values}
    for name, value in (resolved or {}).items():
        if name in MODEL_PARAMETERS:
            values[name] = value
            sources[name] = source
    return values, sources


def plant_for(resolved_simulator: Mapping[str, Any] | None, run: RecordedRun,
              resolved_source: str = 'experiment.yaml') -> tuple[PlantParameters, str]:
    """The simulated plant of the run and where it came from.

    Parameters
    ----------
    resolved_simulator : mapping or None
        The simulator's start parameters (``plant.*``) from experiment.yaml.
    run : RecordedRun
        Its ``/parameter_events`` may hold the simulator's declared parameters.

    Returns
    -------
    plant : PlantParameters
        experiment.yaml's, else the simulator's declared parameters, else Table I.
    source : str
        One line saying which.

    Raises
    ------
    SeaParameterError
        If a value is out of range.
    """
    values, source = simulator_values(
        resolved_simulator, run, 'plant.', resolved_source,
        'default (sea_core.params, Table I): the simulator\'s parameters are not in the bag')
    return plant_from_mapping(values), source


def simulator_values(resolved_simulator: Mapping[str, Any] | None, run: RecordedRun,
                     prefix: str, resolved_source: str, missing: str) -> tuple[dict, str]:
    """The simulator's ``<prefix>*`` parameters and where they came from.

    The simulator's declared values in ``/parameter_events``, overridden by
    ``resolved_simulator`` (experiment.yaml, or the recorder's snapshot) where it has any;
    ``missing`` is the source when neither has one.
    """
    values: dict[str, Any] = {}
    source = missing
    for change in run.parameter_changes:
        if change.node.rstrip('/').endswith(SIMULATOR_NODE):
            values.update({k: v for k, v in change.values.items() if k.startswith(prefix)})
            source = '/parameter_events of the simulator'
    found = {k: v for k, v in (resolved_simulator or {}).items() if k.startswith(prefix)}
    if found:
        values.update(found)
        source = resolved_source
    return values, source


def environment_for(resolved_simulator: Mapping[str, Any] | None, run: RecordedRun,
                    resolved_source: str, missing: str) -> tuple[EnvironmentConfig | None, str]:
    """The simulated environment of the run (hand, torque profile) and where it came from.

    Returns
    -------
    environment : EnvironmentConfig or None
        None when the values found are not valid (the source then says why).
    source : str
        One line: experiment.yaml, the simulator's declared parameters, or ``missing``.
    """
    values, source = simulator_values(resolved_simulator, run, 'environment.', resolved_source,
                                      missing)
    try:
        return environment_from_mapping(values), source
    except SeaParameterError as error:
        return None, f'not valid: {error}'
