"""Steps, segments and their metrics: the numbers of a recorded run (no ROS, no file access).

A recorded run is cut at its input steps (:func:`find_steps`) into segments
(:func:`find_segments`), each with the controller parameters in force at its step, and each
segment is measured against the desired impedance (eqs. (12)-(13)) and the closed-loop model
(eqs. (14)-(15)) by :func:`segment_metrics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import control
import numpy as np

from sea_core.fig5 import KDI as FIG5_KDI, KPI as FIG5_KPI, PAPER_RISE_TIMES
from sea_core.model import ClosedLoopModel, desired_external_torque_response, \
    desired_reference_response
from sea_core.params import PlantParameters, SeaParameterError, controller_from_mapping

from .recorded_run import RecordedRun
from .runconfig import (CONTROLLER_NODE, controller_changes, controller_defaults,
                        parameter_change_times, parameters_at, sample_period, start_parameters)

__all__ = ['Step', 'Segment', 'find_steps', 'find_segments', 'segment_metrics', 'label_for']

@dataclass(frozen=True)
class Step:
    """One step of an input.

    Attributes
    ----------
    time : float
        When it applies [s].
    kind : {'reference', 'external_torque'}
    before, after : float
        Input value before and after [rad] for a reference, [N*m] for a torque.
    """

    time: float
    kind: str
    before: float
    after: float

    @property
    def size(self) -> float:
        """after - before, in the input's unit."""
        return self.after - self.before

    @property
    def unit(self) -> str:
        """Unit of the input: ``'rad'`` or ``'N*m'``."""
        return 'rad' if self.kind == 'reference' else 'N*m'


@dataclass
class Segment:
    """From one step to the next event.

    Attributes
    ----------
    index : int
        0-based position in the run.
    step : Step
    start, end : float
        [start, end) in the recorded time [s]; ``end`` is the next event or the end of data.
    ended_by : str
        ``'reference'``, ``'external_torque'``, ``'parameters'`` or ``'end of data'``.
    parameters : dict
        Controller parameters in force (flat names, ``nominal.*`` for the nominal plant).
    sources : dict
        Parameter name to where its value came from.
    label : str
        Name of the segment (see :func:`label_for`).
    label_source : str
        ``'experiment.yaml'`` or ``'derived from the parameters'``.
    notes : list of str
        One line each, e.g. why a metric is missing.
    """

    index: int
    step: Step
    start: float
    end: float
    ended_by: str
    parameters: dict[str, Any]
    sources: dict[str, str]
    label: str = ''
    label_source: str = ''
    notes: list[str] = field(default_factory=list)


def _hold(times: np.ndarray, values: np.ndarray, at: np.ndarray, initial: float,
          eps: float) -> np.ndarray:
    """Zero-order hold: the last value at or before each of ``at`` (``initial`` before any)."""
    if times.size == 0:
        return np.full(at.shape, initial, dtype=float)
    index = np.searchsorted(times, at + eps, side='right') - 1
    return np.where(index >= 0, values[np.clip(index, 0, None)], initial)


def _initial_reference(run: RecordedRun) -> float:
    return float(run.controller_state['reference_position'][0])


def find_steps(run: RecordedRun, min_hold: float = 0.02,
               torque_tolerance: float | None = None) -> list[Step]:
    """Reference and external-torque steps of a run, in time order.

    A *step* is a change of the reference position (an ``impedance_reference`` that applies
    from its stamp, with a position other than the one before) or a step of the external
    torque (a jump after which the torque holds for at least ``min_hold``; a torque that
    changes at every sample, e.g. a hand or a sine, is an input but not a step).

    Parameters
    ----------
    run : RecordedRun
    min_hold : float > 0
        A torque jump counts as a step when the torque holds [s] this long before and after.
    torque_tolerance : float > 0, optional
        Smallest torque change that counts [N*m]; default 1e-3 of the torque's peak-to-peak
        (at least 1e-6 N*m): a dropped mass's m g L cos(theta_L) drifts a little with the
        position, a hand's torque changes a little at every sample, neither is a step.

    Returns
    -------
    list of Step
        Reference steps from ``impedance_reference`` (from ``controller_state``'s reference
        when the bag has no reference topic); a re-sent unchanged reference is no step.
    """
    steps: list[Step] = []
    refs = run.impedance_reference
    if refs['time'].size:
        times, values = refs['time'], refs['position']
        previous = np.concatenate([[_initial_reference(run)], values[:-1]])
    else:
        cs = run.controller_state
        change = np.nonzero(np.diff(cs['reference_position']) != 0.0)[0] + 1
        times, values = cs['time'][change], cs['reference_position'][change]
        previous = cs['reference_position'][change - 1]
    moved = values != previous
    steps += [Step(float(t), 'reference', float(b), float(a))
              for t, b, a in zip(times[moved], previous[moved], values[moved])]
    ext = run.external_torque
    if ext['time'].size > 1:
        if torque_tolerance is None:
            torque_tolerance = max(1e-6, 1e-3 * float(np.ptp(ext['torque'])))
        jumps = np.nonzero(np.abs(np.diff(ext['torque'])) > torque_tolerance)[0] + 1
        if jumps.size:
            at = ext['time'][jumps]
            gap_before = np.diff(np.concatenate([[-np.inf], at]))
            gap_after = np.diff(np.concatenate([at, [np.inf]]))
            first_held = at - ext['time'][0] >= min_hold
            keep = (gap_before >= min_hold) & (gap_after >= min_hold) & first_held
            steps += [Step(float(ext['time'][j]), 'external_torque',
                           float(ext['torque'][j - 1]), float(ext['torque'][j]))
                      for j in jumps[keep]]
    return sorted(steps, key=lambda step: step.time)


def label_for(parameters: Mapping[str, Any]) -> str:
    """Name of a segment from its torque-loop settings: what Fig. 5's cases vary.

    ``'DOB'`` or ``'no DOB'``, with ``', Kpt = <value>'`` when Kpt is not the default
    (``'no DOB, Kpt = 5'``), so that the Fig. 5 segments carry the names of
    :data:`sea_core.fig5.PAPER_RISE_TIMES`.
    """
    label = 'DOB' if parameters.get('dob_enabled') else 'no DOB'
    kpt_default = controller_defaults()['Kpt']
    if not math.isclose(float(parameters.get('Kpt', kpt_default)), kpt_default):
        label += f', Kpt = {float(parameters["Kpt"]):g}'
    return label


def find_segments(run: RecordedRun, resolved: Mapping[str, Any] | None = None,
                  labels: Mapping[float, str] | None = None,
                  resolved_source: str = 'experiment.yaml', **step_options) -> list[Segment]:
    """The segments of a run with the controller parameters in force at each step.

    A *segment* starts at a step and ends at the next event (step, or a change of a
    controller parameter) or at the end of the recording. Its parameters are, in this order:

    1. the defaults of :mod:`sea_core.params` (Table I),
    2. overlaid with the run's start parameters (``resolved``): an ``experiment.yaml``'s,
       else the recorder's snapshot of the controller's parameters in the bag (MCAP
       Metadata ``sea_parameters``),
    3. with every ``/parameter_events`` change of the controller node up to the step,
    4. and Kpi, Kdi and dob_enabled as the controller reported them in ``controller_state``
       at the step's tick.

    Where 2 is missing (a bag of another recorder), a parameter set only at the start
    (``-p current_limit:=...``) and never changed is not in the bag, and the default is
    used; ``sources`` says where each value came from. The model responses do not depend on
    the current limit (they are linear), but they do on every gain, wq, the derivative
    cutoff and the plant.

    Parameters
    ----------
    run : RecordedRun
    resolved : mapping, optional
        The controller's parameters at the start of the run (``experiment.yaml``, or the
        recorder's snapshot in the bag).
    labels : mapping of float to str, optional
        Segment names by the time [s] of their step (the experiment file's labels).
    resolved_source : str
        Where ``resolved`` came from (for ``sources``).
    **step_options
        Passed to :func:`find_steps`.

    Returns
    -------
    list of Segment
        Steps after the end of the data (a cut file) are left out.
    """
    cs = run.controller_state
    period = sample_period(cs['time'])
    eps = 0.5 * period
    end_of_data = run.end_time
    steps = [step for step in find_steps(run, **step_options) if step.time < end_of_data - eps]
    start_values, start_sources = start_parameters(resolved, resolved_source)
    changes = controller_changes(run)
    first_tick = float(cs['time'][0])
    change_times = parameter_change_times(run, first_tick)
    step_times = np.asarray([step.time for step in steps])
    segments = []
    for index, step in enumerate(steps):
        later_steps = step_times[step_times > step.time + eps]
        later_changes = change_times[change_times > step.time + eps]
        end, ended_by = end_of_data + period, 'end of data'
        if later_steps.size and later_steps[0] < end:
            end = float(later_steps[0])
            ended_by = steps[int(np.searchsorted(step_times, end - eps))].kind
        if later_changes.size and later_changes[0] < end:
            end, ended_by = float(later_changes[0]), 'parameters'
        values, sources = parameters_at(run, step.time, start_values, start_sources, changes,
                                        eps)
        segment = Segment(index, step, step.time, end, ended_by, values, sources)
        label = None
        if labels:
            for at, text in labels.items():
                if abs(at - step.time) <= eps and text:
                    label = text
        segment.label = label if label is not None else label_for(values)
        segment.label_source = 'experiment.yaml' if label is not None \
            else 'derived from the parameters'
        segments.append(segment)
    return segments


# -- metrics -----------------------------------------------------------------------------------

def _uniform(times: np.ndarray, *signals: np.ndarray) -> tuple[np.ndarray, ...]:
    """The samples on an evenly spaced grid (forced_response needs one); resampled if not."""
    if times.size < 3:
        return (times, *signals)
    steps = np.diff(times)
    period = float(np.median(steps))
    if np.all(np.abs(steps - period) <= 1e-3 * period):
        return (times, *signals)
    grid = times[0] + period * np.arange(int(np.floor((times[-1] - times[0]) / period)) + 1)
    return (grid, *[np.interp(grid, times, signal) for signal in signals])


def _response(system, timepts: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """Output of ``system`` from rest to ``inputs`` (zero input: zero output, not simulated)."""
    if not np.any(inputs):
        return np.zeros_like(timepts)
    return np.asarray(control.forced_response(system, timepts, inputs).outputs, dtype=float)


def _step_info(timepts: np.ndarray, deviation: np.ndarray, final: float) -> dict:
    """Rise time, overshoot and settling time of ``deviation`` toward ``final`` (None: not met).

    ``control.step_info`` on the samples, guarded: it raises when the 10 % or 90 % level is
    never reached and reports NaN settling when the output is still outside the band.
    """
    result = {'rise_time_s': None, 'overshoot_percent': None, 'settling_time_s': None,
              'peak_time_s': None}
    if final == 0.0 or not np.isfinite(final) or timepts.size < 3:
        return result
    sign = np.sign(final)
    if not np.any(sign * (deviation - 0.9 * final) >= 0):
        # Never reached 90 %: overshoot 0 and no rise or settling time.
        result['overshoot_percent'] = 0.0
        return result
    info = control.step_info(deviation, timepts=timepts, final_output=final)
    result['rise_time_s'] = float(info['RiseTime'])
    result['overshoot_percent'] = float(info['Overshoot'])
    settling = float(info['SettlingTime'])
    result['settling_time_s'] = settling if np.isfinite(settling) else None
    result['peak_time_s'] = float(info['PeakTime'])
    return result


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def _model(plant: PlantParameters, parameters: Mapping[str, Any], filters: bool):
    config = controller_from_mapping(parameters, others='ignore')
    model = ClosedLoopModel(plant, config, derivative_filters=filters)
    return model if model.is_stable() else None


def segment_metrics(run: RecordedRun, segment: Segment, plant: PlantParameters) -> dict:
    """Every number of one segment; keys carry their units.

    All arrays vectorized; the python-control calls simulate the LTI responses:

    - the output is referred to ``base``, the equilibrium of the inputs before the step
      (``theta_ref + tau_ext / Kpi``), and the *target* is the equilibrium after it: the
      step's reference, plus the external torque over Kpi (the desired impedance (12)-(13)
      at DC);
    - rise time 10-90 %, overshoot and settling time (2 %) by ``control.step_info`` on the
      measured output with ``final_output`` the target;
    - steady-state error: mean of the last 10 % of the segment minus the target [rad], and
      the rise time to that settled value (``rise_time_to_settled_s``: an output stopped
      short by friction never reaches 90 % of the target);
    - RMS error to the desired impedance ((13) driven by the recorded reference, plus (12)
      driven by the recorded external torque, by ``control.forced_response``), and the same
      for the closed-loop model ((15) and (14) of :class:`sea_core.model.ClosedLoopModel`
      with the controller's derivative filters), each with its own rise time; the paper's
      filter-free model is given beside it.

    Returns
    -------
    dict
        JSON-ready: floats, or None where a metric does not exist (e.g. no settling within the
        segment), plus ``curves`` (ndarrays: ``time`` from the step [s], ``measured``,
        ``desired``, ``model`` output [rad]), which the caller drops before writing JSON.
    """
    step, params = segment.step, segment.parameters
    js, cs = run.joint_states, run.controller_state
    eps = 0.5 * sample_period(js['time'])
    inside = (js['time'] >= segment.start - eps) & (js['time'] < segment.end - eps)
    times, measured = _uniform(js['time'][inside], js['position'][inside])
    result: dict[str, Any] = {
        'index': segment.index, 'label': segment.label, 'label_source': segment.label_source,
        'kind': step.kind, 'step_time_s': step.time, 'start_s': segment.start,
        'end_s': min(segment.end, float(js['time'][-1]) + 2 * eps), 'ended_by': segment.ended_by,
        'samples': int(times.size),
        'reference_step_rad': step.size if step.kind == 'reference' else None,
        'torque_step_N_m': step.size if step.kind == 'external_torque' else None,
        'parameters': dict(params), 'parameter_sources': dict(segment.sources),
        'notes': list(segment.notes),
    }
    in_cs = (cs['time'] >= segment.start - eps) & (cs['time'] < segment.end - eps)
    result['saturated_ticks'] = int(np.count_nonzero(cs['saturated'][in_cs]))
    # Up to the last sample: in lockstep the simulator's end leaves the controller without
    # samples, its watchdog trips, and the warning is stamped with the last sim time.
    result['controller_warnings'] = [
        {'time_s': entry.time, 'level': entry.level, 'text': entry.text}
        for entry in run.log if entry.node.endswith(CONTROLLER_NODE)
        and segment.start - eps <= entry.time < min(segment.end, run.end_time) - eps]
    if times.size < 10:
        result['notes'].append(f'only {times.size} samples: no metrics')
        return result
    tau = times - step.time
    r0 = _initial_reference(run)
    ref = _hold(run.impedance_reference['time'], run.impedance_reference['position'], times,
                r0, eps) if run.impedance_reference['time'].size else \
        _hold(cs['time'], cs['reference_position'], times, r0, eps)
    ext = run.external_torque
    torque = _hold(ext['time'], ext['torque'], times, 0.0, eps) if ext['time'].size \
        else np.zeros_like(times)
    before = np.array([segment.start - 2 * eps])
    if run.impedance_reference['time'].size:
        ref_before = float(_hold(run.impedance_reference['time'],
                                 run.impedance_reference['position'], before, r0, eps)[0])
    else:
        ref_before = float(_hold(cs['time'], cs['reference_position'], before, r0, eps)[0])
    torque_before = float(_hold(ext['time'], ext['torque'], before, 0.0, eps)[0]) \
        if ext['time'].size else 0.0
    d_ref, d_torque = ref - ref_before, torque - torque_before
    kpi, kdi, jl = float(params['Kpi']), float(params['Kdi']), plant.JL
    if kpi <= 0.0 and (torque_before != 0.0 or np.any(d_torque)):
        result['notes'].append('Kpi = 0: no equilibrium under an external torque, no metrics')
        return result
    compliance = 1.0 / kpi if kpi > 0.0 else 0.0
    base = ref_before + torque_before * compliance
    target = float(ref[-1] + torque[-1] * compliance)
    final = target - base
    result.update({'initial_position_rad': float(measured[0]), 'base_rad': base,
                   'target_rad': target})
    deviation = measured - base
    result.update(_step_info(tau, deviation, final))
    tail = max(1, int(math.ceil(0.1 * times.size)))
    result['steady_state_error_rad'] = float(np.mean(measured[-tail:]) - target)
    # With a steady-state error the output may never reach 90 % of the target: the rise time
    # to the value it settled at says how fast it got there (control.step_info's default).
    result['rise_time_to_settled_s'] = _step_info(
        tau, deviation, float(np.mean(measured[-tail:])) - base)['rise_time_s']
    if result['rise_time_s'] is None:
        result['notes'].append('the output did not reach 90 % of the step within the segment')
    elif result['settling_time_s'] is None:
        result['notes'].append('the output did not settle (2 %) within the segment')
    desired = base + _response(desired_reference_response(jl, kpi, kdi), tau, d_ref)
    if kpi > 0.0 or kdi > 0.0:
        desired += _response(desired_external_torque_response(jl, kpi, kdi), tau, d_torque)
    desired_info = _step_info(tau, desired - base, final)
    result['desired_rise_time_s'] = desired_info['rise_time_s']
    result['rms_error_vs_desired_rad'] = _rms(measured, desired)
    curves = {'time': tau, 'measured': measured, 'desired': desired, 'model': None}
    for filters, prefix in ((True, 'model_'), (False, 'model_no_filters_')):
        try:
            model = _model(plant, params, filters)
        except SeaParameterError as error:
            result['notes'].append(f'no model prediction: {error}')
            model = None
        if model is None:
            result[prefix + 'rise_time_s'] = None
            result[prefix + 'rms_error_rad'] = None
            if filters:
                result.update(model_overshoot_percent=None, model_settling_time_s=None,
                              model_steady_state_error_rad=None,
                              model_rise_time_to_settled_s=None,
                              model_rms_error_vs_desired_rad=None)
            if not any(note.startswith('no model') for note in result['notes']):
                result['notes'].append('no model prediction: the closed-loop model is not '
                                       'stable for these parameters')
            continue
        predicted = base + _response(model.reference_response(), tau, d_ref) + \
            _response(model.external_torque_response(), tau, d_torque)
        info = _step_info(tau, predicted - base, final)
        result[prefix + 'rise_time_s'] = info['rise_time_s']
        result[prefix + 'rms_error_rad'] = _rms(measured, predicted)
        if filters:
            curves['model'] = predicted
            result['model_overshoot_percent'] = info['overshoot_percent']
            result['model_settling_time_s'] = info['settling_time_s']
            result['model_steady_state_error_rad'] = float(np.mean(predicted[-tail:]) - target)
            result['model_rise_time_to_settled_s'] = _step_info(
                tau, predicted - base, float(np.mean(predicted[-tail:])) - base)['rise_time_s']
            result['model_rms_error_vs_desired_rad'] = _rms(predicted, desired)
    paper = PAPER_RISE_TIMES.get(segment.label) if step.kind == 'reference' and \
        math.isclose(kpi, FIG5_KPI) and math.isclose(kdi, FIG5_KDI) else None
    result['paper_rise_time_s'] = paper
    result['paper_desired_rise_time_s'] = PAPER_RISE_TIMES['desired'] \
        if paper is not None else None
    result['curves'] = curves
    return result
