"""Interaction windows: stretches of a run in which something moves the output (Figs. 8-9).

A hand pulling the output has no step: its torque changes a little at every sample. So the
run is cut at the controller's parameter changes into windows (:func:`find_windows`), each
measured with :mod:`sea_analysis.interaction` against the desired impedance (12) and the
closed-loop model (14) (:func:`window_metrics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from sea_core.actuator import EnvironmentConfig
from sea_core.model import ClosedLoopModel, desired_external_torque_response
from sea_core.params import PlantParameters, SeaParameterError, controller_from_mapping

from .recorded_run import RecordedRun
from .interaction import felt_torque_metrics, hand_loop_prediction, loop_width_at_zero, \
    stiffness_fit
from .runconfig import (CONTROLLER_NODE, controller_changes, environment_for,
                        parameter_change_times, parameters_at, sample_period, start_parameters)
from .segments import Step, label_for

__all__ = ['Window', 'find_windows', 'window_metrics', 'hand_for', 'LABEL_TOLERANCE']

#: A window takes the experiment file's label of an event this close to its start [s]: a
#: parameter change lands a few ticks after its planned time (the service call is answered
#: between ticks).
LABEL_TOLERANCE = 0.1


@dataclass
class Window:
    """A stretch between parameter changes with the output moved from outside.

    Attributes
    ----------
    index : int
        0-based position among the run's windows.
    start, end : float
        [start, end) in the recorded time [s].
    parameters, sources : dict
        Controller parameters in force and where each came from (as for a segment).
    label, label_source : str
    notes : list of str
    """

    index: int
    start: float
    end: float
    parameters: dict[str, Any]
    sources: dict[str, str]
    label: str = ''
    label_source: str = ''
    notes: list[str] = field(default_factory=list)


def find_windows(run: RecordedRun, steps: list[Step], resolved: Mapping[str, Any] | None = None,
                 labels: Mapping[float, str] | None = None, min_length: float = 0.5,
                 resolved_source: str = 'experiment.yaml') -> list[Window]:
    """The interaction windows of a run.

    The run is cut at the controller's parameter changes (the DOB switched on, a new Kpi)
    into *windows*; a window that holds no step of the reference or of the external torque,
    lasts at least ``min_length`` and whose external torque varies (peak-to-peak above 1e-3
    N*m) is measured.

    Parameters
    ----------
    run : RecordedRun
    steps : list of Step
        The run's steps (:func:`sea_analysis.segments.find_steps`): a window holds none.
    resolved : mapping, optional
        The controller's start parameters (experiment.yaml).
    labels : mapping of float to str, optional
        Labels by event time [s]; the one within :data:`LABEL_TOLERANCE` of a window's start.
    min_length : float
        Shortest window measured [s].
    resolved_source : str
        Where ``resolved`` came from (for ``sources``).
    """
    cs, ext = run.controller_state, run.external_torque
    if cs['time'].size < 2 or ext['time'].size < 2:
        return []
    eps = 0.5 * sample_period(cs['time'])
    first, last = float(cs['time'][0]), run.end_time
    cuts = [first, *[float(t) for t in parameter_change_times(run, first) if t < last], last]
    start_values, start_sources = start_parameters(resolved, resolved_source)
    changes = controller_changes(run)
    windows = []
    for start, end in zip(cuts[:-1], cuts[1:]):
        if end - start < min_length or any(start - eps <= s.time < end for s in steps):
            continue
        inside = (ext['time'] >= start) & (ext['time'] < end)
        if np.count_nonzero(inside) < 10 or np.ptp(ext['torque'][inside]) <= 1e-3:
            continue
        values, sources = parameters_at(run, start + eps, start_values, start_sources,
                                        changes, eps)
        window = Window(len(windows), start, end, values, sources)
        near = [(abs(at - start), text) for at, text in (labels or {}).items()
                if abs(at - start) <= LABEL_TOLERANCE and text]
        if near:
            window.label, window.label_source = min(near)[1], 'experiment.yaml'
        else:
            window.label, window.label_source = label_for(values), 'derived from the parameters'
        windows.append(window)
    return windows


def hand_for(resolved_simulator: Mapping[str, Any] | None, run: RecordedRun,
             resolved_source: str = 'experiment.yaml') -> tuple[EnvironmentConfig | None, str]:
    """The hand of the run: experiment.yaml's, else the simulator's declared parameters.

    Returns
    -------
    environment : EnvironmentConfig or None
        None when neither source has ``environment.hand_enabled`` true.
    source : str
    """
    environment, source = environment_for(
        resolved_simulator, run, resolved_source,
        'none: no environment.hand_* parameters in experiment.yaml or the bag')
    if environment is None or not environment.hand_enabled:
        return None, source
    return environment, source


def _predicted(system, hand: EnvironmentConfig, grid: np.ndarray) -> dict[str, np.ndarray]:
    return hand_loop_prediction(system, hand.hand_stiffness, hand.hand_damping,
                                hand.hand_amplitude, hand.hand_frequency_hz, hand.hand_start,
                                grid)


def _measures(time: np.ndarray, position: np.ndarray, torque: np.ndarray) -> dict[str, Any]:
    felt = felt_torque_metrics(time, position, torque)
    loop = loop_width_at_zero(position, torque)
    fit = stiffness_fit(position, torque)
    return {
        'peak_felt_torque_N_m': felt['peak_abs_torque_N_m'],
        'rms_felt_torque_N_m': felt['rms_torque_N_m'],
        'position_amplitude_rad': felt['position_amplitude_rad'],
        'frequency_hz': felt['frequency_hz'],
        'loop_width_at_zero_N_m': loop['width_N_m'],
        'zero_crossings': [loop['increasing_crossings'], loop['decreasing_crossings']],
        'stiffness_N_m_per_rad': fit['stiffness_N_m_per_rad'],
    }


def window_metrics(run: RecordedRun, window: Window, plant: PlantParameters,
                   hand: EnvironmentConfig | None, settle: float = 0.25) -> dict:
    """Every number of one window; keys carry their units.

    The first ``settle`` seconds [s] are left out of every metric: the hand gripping the
    output at rest, the DOB fading in. Per window (:mod:`sea_analysis.interaction`): the peak
    and RMS torque the person feels (the external torque: the load cell between hand and
    output), the width of the torque-position loop at zero position and the stiffness a
    straight line through it gives, the motion's amplitude and frequency. Beside them, two
    linear predictions of the same hand (``hand``) against

    - the desired impedance (12), ``1 / (JL s^2 + Kdi s + Kpi)`` (``desired_*``), and
    - the closed-loop model (14) with the controller's derivative filters (``model_*``),

    both driven from the hand's start by the hand's trajectory (its ``environment.hand_*``
    parameters: experiment.yaml, else the simulator's declared parameters in the bag), and
    measured over the same window. ``rms_error_vs_desired_N_m`` is the RMS difference between
    the felt torque and the desired impedance's.

    Returns
    -------
    dict
        JSON-ready values (None where a metric does not exist), plus ``curves`` (ndarrays:
        ``time`` from the window's start [s], ``position`` [rad], ``torque`` [N*m] measured,
        ``desired_torque``, ``model_torque``, ``model_position`` or None), which the caller
        drops before writing JSON.
    """
    js, ext, cs = run.joint_states, run.external_torque, run.controller_state
    params = window.parameters
    eps = 0.5 * sample_period(js['time'])
    begin = window.start + settle
    inside = (js['time'] >= begin - eps) & (js['time'] < window.end - eps)
    time, position = js['time'][inside], js['position'][inside]
    torque = np.interp(time, ext['time'], ext['torque'])
    result: dict[str, Any] = {
        'index': window.index, 'label': window.label, 'label_source': window.label_source,
        'kind': 'interaction', 'start_s': window.start, 'end_s': window.end,
        'settle_s': settle, 'samples': int(time.size), 'parameters': dict(params),
        'parameter_sources': dict(window.sources), 'notes': list(window.notes),
    }
    in_cs = (cs['time'] >= begin - eps) & (cs['time'] < window.end - eps)
    result['saturated_ticks'] = int(np.count_nonzero(cs['saturated'][in_cs]))
    result['peak_spring_torque_N_m'] = float(np.max(np.abs(js['effort'][inside]))) \
        if time.size else None
    result['controller_warnings'] = [
        {'time_s': entry.time, 'level': entry.level, 'text': entry.text}
        for entry in run.log if entry.node.endswith(CONTROLLER_NODE)
        and window.start - eps <= entry.time < min(window.end, run.end_time) - eps]
    if time.size < 10:
        result['notes'].append(f'only {time.size} samples after the first {settle:g} s: '
                               'no metrics')
        return result
    result.update(_measures(time, position, torque))
    if result['loop_width_at_zero_N_m'] is None:
        result['notes'].append('the position does not cross zero both ways within the window: '
                               'no loop width')
    curves = {'time': time - window.start, 'position': position, 'torque': torque,
              'desired_torque': None, 'model_torque': None, 'model_position': None}
    result['curves'] = curves
    if hand is None:
        result['notes'].append('the hand\'s parameters are not known (experiment.yaml or the '
                               'simulator\'s declared parameters): no predictions')
        return result
    # Predictions from the hand's start, on the measured samples' grid, cut to the window.
    period = sample_period(js['time'])
    grid = hand.hand_start + period * np.arange(
        int(np.floor((window.end - hand.hand_start) / period)) + 1)
    pick = grid >= begin - eps
    kpi, kdi = float(params['Kpi']), float(params['Kdi'])
    predictions = {'desired_': desired_external_torque_response(plant.JL, kpi, kdi)}
    try:
        config = controller_from_mapping(params, others='ignore')
        predictions['model_'] = ClosedLoopModel(plant, config, derivative_filters=True) \
            .external_torque_response()
    except SeaParameterError as error:
        result['notes'].append(f'no model prediction: {error}')
    for prefix, system in predictions.items():
        try:
            predicted = _predicted(system, hand, grid)
        except ValueError as error:
            result['notes'].append(f'no {prefix.rstrip("_")} prediction: {error}')
            continue
        p_time = grid[pick]
        p_position, p_torque = predicted['position'][pick], predicted['external_torque'][pick]
        result.update({prefix + key: value for key, value in
                       _measures(p_time, p_position, p_torque).items()
                       if key != 'zero_crossings'})
        curves[prefix + 'torque'] = np.interp(time, p_time, p_torque)
        if prefix == 'model_':
            curves['model_position'] = np.interp(time, p_time, p_position)
    if curves['desired_torque'] is not None:
        result['rms_error_vs_desired_N_m'] = float(np.sqrt(np.mean(
            (torque - curves['desired_torque']) ** 2)))
    return result
