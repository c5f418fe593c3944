"""The impedance a run rendered, measured: theta_L / tau_ext from a recorded torque chirp.

Over one window of a run the measured response (:func:`estimate_response`, Welch's method)
is set beside the desired impedance (12), ``1 / (JL s^2 + Kdi s + Kpi)``, and the closed-loop
model (14) with the controller's derivative filters, for the parameters in force
(:func:`chirp_window_metrics`); :func:`fidelity_bandwidth` says how far up they agree.
Frequencies [Hz], magnitudes [rad/(N*m)] or dB of them, phases [deg], times [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import scipy.signal

from sea_core.actuator import EnvironmentConfig
from sea_core.model import ClosedLoopModel, desired_external_torque_response, frequency_response
from sea_core.params import PlantParameters, SeaParameterError, controller_from_mapping

from .recorded_run import RecordedRun
from .runconfig import CONTROLLER_NODE, environment_for, sample_period
from .windows import Window

__all__ = ['FrequencyResponse', 'estimate_response', 'fidelity_bandwidth', 'low_coherence_bands',
           'chirp_for', 'chirp_window_metrics', 'COHERENCE_THRESHOLD', 'TOLERANCE_DB',
           'TOLERANCE_DEG', 'SEGMENT_S']

#: Coherence below which a frequency is not measured [-].
COHERENCE_THRESHOLD = 0.9
#: The fidelity criterion: 1 dB (about 10 %) and 10 degrees from the desired (12).
TOLERANCE_DB = 1.0
TOLERANCE_DEG = 10.0
#: Default length of one Welch segment [s]: the lowest frequency estimated is 2 / SEGMENT_S.
SEGMENT_S = 4.0


@dataclass(frozen=True)
class FrequencyResponse:
    """An estimated frequency response (arrays of one length, one entry per frequency).

    Attributes
    ----------
    frequency_hz : ndarray
        [Hz], increasing.
    response : ndarray of complex
        H1 = Pxy / Pxx, theta_L / tau_ext [rad/(N*m)].
    coherence : ndarray
        Magnitude-squared coherence of tau_ext and theta_L [-], in [0, 1].
    segment_s : float
        Length of one Welch segment [s].
    segments : int
        Number of (half-overlapping) segments averaged.
    """

    frequency_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray
    segment_s: float
    segments: int


def _uniform(times: np.ndarray, values: np.ndarray, grid: np.ndarray, name: str) -> np.ndarray:
    if times.size < 2:
        raise ValueError(f'{name} has {times.size} sample(s) in the window: nothing to estimate')
    return np.interp(grid, times, values)


def estimate_response(run: RecordedRun, start: float, end: float, segment_s: float = SEGMENT_S,
                      band_hz: tuple[float, float] | None = None,
                      periodic: bool = False) -> FrequencyResponse:
    """theta_L / tau_ext over ``[start, end)`` of a run, with its coherence.

    The output position (``joint_states``) and the external torque (the load cell,
    ``external_torque``) are resampled on one uniform grid and their spectra estimated with
    Welch's method (scipy.signal): ``H1 = Pxy / Pxx`` with x = tau_ext, y = theta_L, and the
    magnitude-squared coherence. A chirp that repeats (``environment.torque_period``,
    ``periodic``) is cut into its periods, one rectangular segment each: a periodic input has
    its power at the harmonics of the period, where such segments have no leakage.

    The coherence measures what does not repeat from segment to segment (noise); a
    nonlinearity that repeats with the input (friction) keeps it near 1 and shows only as a
    difference from the model (``max_error_to_model_db`` of :func:`chirp_window_metrics`).

    Parameters
    ----------
    run : RecordedRun
        Its ``joint_states`` position and ``external_torque``.
    start, end : float
        The window [s] of the recorded time; ``end > start``.
    segment_s : float > 0
        Welch segment length [s]; at most the window's length. Each segment is detrended
        (mean removed).
    band_hz : (float, float), optional
        Frequencies kept [Hz]; only those below the Nyquist frequency and at least
        ``2 / segment_s`` (Hann: two periods per segment) or ``1 / segment_s`` (periodic).
    periodic : bool
        The torque repeats with period ``segment_s`` from ``start``: rectangular segments
        without overlap, one per period, exact at the harmonics ``k / segment_s`` (no
        leakage). Otherwise half-overlapping Hann segments.

    Returns
    -------
    FrequencyResponse

    Raises
    ------
    ValueError
        If the window is empty or shorter than one segment, or an argument is out of range
        (the message echoes it).
    """
    if not end > start:
        raise ValueError(f'window [{start:g}, {end:g}) s is empty: end must be > start')
    if not segment_s > 0.0:
        raise ValueError(f'segment_s = {segment_s!r} s must be > 0')
    if segment_s > end - start:
        raise ValueError(f'segment_s = {segment_s:g} s is longer than the window '
                         f'[{start:g}, {end:g}) s ({end - start:g} s)')
    js, ext = run.joint_states, run.external_torque
    period = sample_period(js['time'])
    grid = start + period * np.arange(int(math.floor((end - start) / period + 1e-6)))
    inside = (js['time'] >= start - period) & (js['time'] < end + period)
    position = _uniform(js['time'][inside], js['position'][inside], grid, 'joint_states')
    inside = (ext['time'] >= start - period) & (ext['time'] < end + period)
    torque = _uniform(ext['time'][inside], ext['torque'][inside], grid, 'external_torque')
    fs = 1.0 / period
    nperseg = int(round(segment_s * fs))
    if nperseg > grid.size:
        raise ValueError(f'segment_s = {segment_s:g} s is longer than the {grid.size} samples '
                         f'of the window ({grid.size * period:g} s)')
    # One period per segment: a periodic input has all its power at the segment's harmonics.
    noverlap = 0 if periodic else nperseg // 2
    options = dict(fs=fs, window='boxcar' if periodic else 'hann', nperseg=nperseg,
                   noverlap=noverlap, detrend='constant')
    frequency, pxx = scipy.signal.welch(torque, **options)
    _, pxy = scipy.signal.csd(torque, position, **options)
    _, coherence = scipy.signal.coherence(torque, position, **options)
    low, high = band_hz if band_hz is not None else (0.0, math.inf)
    frequency = np.round(frequency, 6)      # k fs / nperseg, without the stamps' rounding
    lowest = (1.0 if periodic else 2.0) / (nperseg * period)
    keep = (frequency >= max(low, lowest) - 1e-9) & (frequency <= high + 1e-9) & \
        (frequency < 0.5 * fs) & (pxx > 0.0)
    segments = 1 + (grid.size - nperseg) // (nperseg - noverlap)
    return FrequencyResponse(frequency[keep], pxy[keep] / pxx[keep], coherence[keep],
                             nperseg * period, segments)


def _db(ratio: np.ndarray) -> np.ndarray:
    return 20.0 * np.log10(np.abs(ratio))


def _deg(ratio: np.ndarray) -> np.ndarray:
    return np.degrees(np.angle(ratio))


def fidelity_bandwidth(frequency_hz: np.ndarray, response: np.ndarray, desired: np.ndarray,
                       coherent: np.ndarray | None = None, tolerance_db: float = TOLERANCE_DB,
                       tolerance_deg: float = TOLERANCE_DEG) -> dict[str, Any]:
    """Where ``response`` stays within the tolerances of ``desired``, from the lowest frequency.

    The *fidelity bandwidth* is the band from the lowest estimated frequency up to the last
    one before the measured response first leaves 1 dB and 10 degrees of the desired
    (``tolerance_db``, ``tolerance_deg``), counting only frequencies whose coherence reaches
    a threshold (0.9, ``coherent``): where it is lower the estimate is noise or
    nonlinearity, and the result says so instead of measuring it.

    Parameters
    ----------
    frequency_hz : ndarray
        [Hz], increasing.
    response, desired : ndarray of complex
        At ``frequency_hz``.
    coherent : ndarray of bool, optional
        The frequencies that count (coherence at the threshold); all when omitted.
    tolerance_db, tolerance_deg : float > 0
        Largest magnitude [dB] and phase [deg] difference.

    Returns
    -------
    dict
        ``from_hz``: the lowest counted frequency; ``to_hz``: the last counted one before the
        first that leaves the tolerances (None if that is the first one: no band);
        ``leaves_at_hz``: that first frequency (None: it stays within up to the highest
        counted one); ``error_db``, ``error_deg``: the difference there. All None when no
        frequency counts.
    """
    counted = np.ones(frequency_hz.shape, dtype=bool) if coherent is None else coherent
    f, ratio = frequency_hz[counted], response[counted] / desired[counted]
    result = {'from_hz': None, 'to_hz': None, 'leaves_at_hz': None, 'error_db': None,
              'error_deg': None}
    if f.size == 0:
        return result
    error_db, error_deg = _db(ratio), _deg(ratio)
    outside = np.nonzero((np.abs(error_db) > tolerance_db) |
                         (np.abs(error_deg) > tolerance_deg))[0]
    result['from_hz'] = float(f[0])
    if outside.size == 0:
        result['to_hz'] = float(f[-1])
        return result
    first = int(outside[0])
    result.update(to_hz=float(f[first - 1]) if first > 0 else None,
                  leaves_at_hz=float(f[first]), error_db=float(error_db[first]),
                  error_deg=float(error_deg[first]))
    return result


def low_coherence_bands(frequency_hz: np.ndarray, coherence: np.ndarray,
                        threshold: float = COHERENCE_THRESHOLD) -> list[list[float]]:
    """Runs of consecutive frequencies whose coherence is below ``threshold``.

    Returns
    -------
    list of [float, float]
        ``[first, last]`` frequency [Hz] of each run, increasing.
    """
    low = coherence < threshold
    edges = np.diff(np.concatenate([[0], low.astype(np.int8), [0]]))
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0] - 1
    return [[float(frequency_hz[a]), float(frequency_hz[b])] for a, b in zip(starts, stops)]


def _bands_text(bands: list[list[float]]) -> str:
    if len(bands) > 4:
        return (f'{len(bands)} bands between {bands[0][0]:g} and {bands[-1][1]:g} Hz (see '
                'low_coherence_bands_hz)')
    return ', '.join(f'{a:g} Hz' if a == b else f'{a:g}-{b:g} Hz' for a, b in bands)


def chirp_for(resolved_simulator: Mapping[str, Any] | None, run: RecordedRun,
              resolved_source: str = 'experiment.yaml'
              ) -> tuple[EnvironmentConfig | None, str]:
    """The run's torque chirp: experiment.yaml's, else the simulator's declared parameters.

    Returns
    -------
    environment : EnvironmentConfig or None
        None unless ``environment.torque_profile`` is ``chirp``.
    source : str
    """
    environment, source = environment_for(
        resolved_simulator, run, resolved_source,
        'none: no environment.* parameters in experiment.yaml or the bag')
    if environment is None or environment.torque_profile != 'chirp':
        return None, source
    return environment, source


def _curve(response: np.ndarray) -> dict[str, np.ndarray]:
    return {'magnitude_db': _db(response), 'phase_deg': _deg(response)}


def chirp_window_metrics(run: RecordedRun, window: Window, plant: PlantParameters,
                         chirp: EnvironmentConfig, segment_s: float = SEGMENT_S,
                         threshold: float = COHERENCE_THRESHOLD) -> dict:
    """The frequency response of one window of a chirp run and its fidelity bandwidth.

    Parameters
    ----------
    run : RecordedRun
    window : Window
        Its ``start``, ``end`` [s] and the parameters in force.
    plant : PlantParameters
        The actuator of the model (14) and the JL of the desired (12).
    chirp : EnvironmentConfig
        The run's torque profile (its band ``chirp_start_hz`` to ``chirp_end_hz``).
    segment_s : float > 0
        Hann segment [s] of a chirp that does not repeat; a repeating one is cut into its
        periods instead.
    threshold : float in (0, 1]
        Coherence below which a frequency is not counted.

    Returns
    -------
    dict
        JSON-ready values, keys with their units (``fidelity_bandwidth_hz``, the upper edge;
        ``model_fidelity_bandwidth_hz``, the model (14)'s on the same frequencies), the
        per-frequency arrays under ``frequency_response``, and ``curves`` for the plot.
    """
    params = window.parameters
    result: dict[str, Any] = {
        'index': window.index, 'label': window.label, 'label_source': window.label_source,
        'kind': 'frequency_response', 'start_s': window.start, 'end_s': window.end,
        'parameters': dict(params), 'parameter_sources': dict(window.sources),
        'notes': list(window.notes), 'coherence_threshold': threshold,
        'tolerance_db': TOLERANCE_DB, 'tolerance_deg': TOLERANCE_DEG,
    }
    cs, eps = run.controller_state, 0.5 * sample_period(run.controller_state['time'])
    in_cs = (cs['time'] >= window.start - eps) & (cs['time'] < window.end - eps)
    result['saturated_ticks'] = int(np.count_nonzero(cs['saturated'][in_cs]))
    result['controller_warnings'] = [
        {'time_s': entry.time, 'level': entry.level, 'text': entry.text}
        for entry in run.log if entry.node.endswith(CONTROLLER_NODE)
        and window.start - eps <= entry.time < min(window.end, run.end_time) - eps]
    if result['saturated_ticks']:
        result['notes'].append(f'the current saturated in {result["saturated_ticks"]} '
                               'tick(s): the loop was not linear there')
    band = (min(chirp.chirp_start_hz, chirp.chirp_end_hz),
            max(chirp.chirp_start_hz, chirp.chirp_end_hz))
    start, end, periodic = window.start, window.end, False
    if chirp.torque_period > 0.0:
        # A repeating chirp: one segment per complete period inside the window.
        period = chirp.torque_period
        first = chirp.torque_start + period * max(0, math.ceil(
            (window.start - chirp.torque_start) / period - 1e-6))
        count = int(math.floor((window.end - first) / period + 1e-6))
        if count >= 1:
            start, end, segment_s, periodic = first, first + count * period, period, True
        if count == 1:
            result['notes'].append('one chirp period in the window: its coherence is 1 by '
                                   'construction, not a measure of noise')
    result['estimate_window_s'] = [start, end]
    try:
        measured = estimate_response(run, start, end, segment_s, band, periodic)
    except ValueError as error:
        result['notes'].append(f'no frequency response: {error}')
        return result
    f, w = measured.frequency_hz, 2.0 * math.pi * measured.frequency_hz
    kpi, kdi = float(params['Kpi']), float(params['Kdi'])
    desired = frequency_response(desired_external_torque_response(plant.JL, kpi, kdi), w)
    model = None
    try:
        config = controller_from_mapping(params, others='ignore')
        model = frequency_response(ClosedLoopModel(plant, config, derivative_filters=True)
                                   .external_torque_response(), w)
    except SeaParameterError as error:
        result['notes'].append(f'no model prediction: {error}')
    coherent = measured.coherence >= threshold
    bandwidth = fidelity_bandwidth(f, measured.response, desired, coherent)
    bands = low_coherence_bands(f, measured.coherence, threshold)
    result.update({
        'segment_s': measured.segment_s, 'segments_averaged': measured.segments,
        'band_hz': [float(f[0]), float(f[-1])] if f.size else None,
        'fidelity_bandwidth_hz': bandwidth['to_hz'],
        'fidelity_from_hz': bandwidth['from_hz'],
        'fidelity_leaves_at_hz': bandwidth['leaves_at_hz'],
        'fidelity_error_db': bandwidth['error_db'], 'fidelity_error_deg': bandwidth['error_deg'],
        'low_coherence_bands_hz': bands,
    })
    if bands:
        result['notes'].append(f'coherence below {threshold:g} at {_bands_text(bands)}: not '
                               'measured there (not plotted, not counted)')
    if bandwidth['from_hz'] is not None and bandwidth['leaves_at_hz'] is None:
        result['notes'].append('within the tolerances up to the highest coherent frequency '
                               f'({bandwidth["to_hz"]:g} Hz): the bandwidth is at least that')
    if model is not None:
        model_bandwidth = fidelity_bandwidth(f, model, desired)
        result['model_fidelity_bandwidth_hz'] = model_bandwidth['to_hz']
        error = measured.response[coherent] / model[coherent]
        result['max_error_to_model_db'] = float(np.max(np.abs(_db(error)))) \
            if error.size else None
        result['max_error_to_model_deg'] = float(np.max(np.abs(_deg(error)))) \
            if error.size else None
    table = {'frequency_hz': f, 'coherence': measured.coherence}
    for prefix, response in (('measured_', measured.response), ('desired_', desired),
                             ('model_', model)):
        if response is not None:
            table.update({prefix + key: value for key, value in _curve(response).items()})
    result['frequency_response'] = {key: value.tolist() for key, value in table.items()}
    result['curves'] = {'frequency_hz': f, 'coherence': measured.coherence,
                        'measured': measured.response, 'desired': desired, 'model': model}
    return result
