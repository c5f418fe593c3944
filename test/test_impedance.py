"""The rendered impedance from a torque chirp (sea_analysis.impedance), without ROS.

The shipped experiment config/experiments/chirp.yaml is played through sea_core
(sea_bringup.offline: the controller ticking against the simulated actuator) on the ideal
plant, its first two cases (Kpi = 100 N*m/rad, DOB off then on); the estimate from those
samples must lie on the closed-loop model (14), which shares no code with the simulation,
within 0.5 dB wherever the coherence exceeds 0.95. Noise added to the position
must show as low coherence, reported and left out of the fidelity bandwidth.
"""

import math
import os

import numpy as np
import pytest

from ros_harness import ROOT
from sea_analysis.recorded_run import RecordedRun
from sea_analysis.impedance import (chirp_window_metrics, estimate_response, fidelity_bandwidth,
                                    low_coherence_bands)
from sea_analysis.report import paper_rows, plot_frequency_responses, table_rows
from sea_analysis.segments import find_steps
from sea_analysis.windows import find_windows
from sea_bringup.experiment import load_experiment
from sea_bringup.offline import play_offline
from sea_core.actuator import environment_from_mapping
from sea_core.params import PlantParameters

CHIRP_FILE = os.path.join(ROOT, 'config', 'experiments', 'chirp.yaml')
IDEAL = {'nonideal.motor_coulomb': 0.0, 'nonideal.torque_noise_std': 0.0,
         'nonideal.encoder_resolution': 0.0}


def recorded(offline, kpi, kdi, position=None) -> RecordedRun:
    """The topics sea_analyze reads, from an offline run (one sample per tick)."""
    t = offline.time
    empty = {'time': np.array([]), 'position': np.array([])}
    return RecordedRun(
        joint_states={'time': t, 'position': offline.theta_L if position is None else position},
        controller_state={'time': t, 'reference_position': offline.theta_ref,
                          'kpi': np.full_like(t, kpi), 'kdi': np.full_like(t, kdi),
                          'dob_enabled': offline.dob_enabled,
                          'saturated': np.abs(offline.current) >= 30.0 - 1e-9},
        impedance_reference=empty,
        external_torque={'time': t, 'torque': offline.tau_ext},
        parameter_changes=[], log=[], topics={}, joint_name='j', cut_short=False, warnings=[],
        messages_read=0, messages_decoded=0, bytes_read=0, seconds=1.0)


@pytest.fixture(scope='module')
def chirp_run():
    experiment = load_experiment(CHIRP_FILE)
    offline = play_offline(experiment, IDEAL, duration=20.0)    # the two Kpi = 100 cases
    chirp = environment_from_mapping({k: v for k, v in experiment.simulator.items()
                                      if k.startswith('environment.')})
    return experiment, offline, chirp


def windows_of(run, experiment):
    labels = {e.at: e.label for e in experiment.events if e.label}
    return find_windows(run, find_steps(run), resolved=experiment.controller, labels=labels)


def test_ideal_plant_estimate_matches_the_model(chirp_run):
    experiment, offline, chirp = chirp_run
    run = recorded(offline, 100.0, 7.36)
    windows = windows_of(run, experiment)
    assert [w.label for w in windows] == ['Kpi 100, no DOB', 'Kpi 100, DOB']
    for window in windows:
        result = chirp_window_metrics(run, window, PlantParameters(), chirp)
        assert result['saturated_ticks'] == 0
        assert result['segments_averaged'] == 3        # the complete 2.5 s periods
        table = {k: np.asarray(v) for k, v in result['frequency_response'].items()}
        f = table['frequency_hz']
        assert f[0] == pytest.approx(0.4) and f[-1] == pytest.approx(50.0)
        coherent = table['coherence'] > 0.95
        assert np.mean(coherent) > 0.9, window.label
        error_db = table['measured_magnitude_db'] - table['model_magnitude_db']
        error_deg = table['measured_phase_deg'] - table['model_phase_deg']
        error_deg = (error_deg + 180.0) % 360.0 - 180.0
        assert np.max(np.abs(error_db[coherent])) < 0.5, window.label
        assert np.max(np.abs(error_deg[coherent])) < 5.0, window.label
        # Measured and model leave the desired (12) at the same frequency (0.4 Hz steps).
        if result['model_fidelity_bandwidth_hz'] is None:
            assert result['fidelity_bandwidth_hz'] is None
        else:
            assert result['fidelity_bandwidth_hz'] == pytest.approx(
                result['model_fidelity_bandwidth_hz'], abs=0.41)
    # Without the DOB the reflected motor damping is outside 10 degrees already at 0.4 Hz;
    # with it the rendering holds to a few Hz.
    off, on = (chirp_window_metrics(run, w, PlantParameters(), chirp) for w in windows)
    assert off['fidelity_bandwidth_hz'] is None and off['fidelity_leaves_at_hz'] == \
        pytest.approx(0.4)
    assert on['fidelity_bandwidth_hz'] > 2.0


def test_noise_shows_as_low_coherence_and_is_not_counted(chirp_run):
    experiment, offline, chirp = chirp_run
    noisy = offline.theta_L + np.random.default_rng(1).normal(0.0, 2e-3, offline.time.size)
    run = recorded(offline, 100.0, 7.36, position=noisy)
    window = windows_of(run, experiment)[1]
    result = chirp_window_metrics(run, window, PlantParameters(), chirp)
    bands = result['low_coherence_bands_hz']
    assert bands, 'noise of 2 mrad must leave frequencies with low coherence'
    # The output moves least at high frequency: that is where the noise wins.
    assert bands[-1][1] == pytest.approx(50.0) and bands[0][0] > 5.0
    assert any('coherence below 0.9 at' in note for note in result['notes'])
    coherence = np.asarray(result['frequency_response']['coherence'])
    f = np.asarray(result['frequency_response']['frequency_hz'])
    assert np.all(coherence[np.isin(f, [b for band in bands for b in band])] < 0.9)
    bandwidth = result['fidelity_bandwidth_hz']
    assert bandwidth is not None and not any(a <= bandwidth <= b for a, b in bands)


def test_report_rows_and_plot_of_a_chirp_run(chirp_run, tmp_path):
    experiment, offline, chirp = chirp_run
    run = recorded(offline, 100.0, 7.36)
    results = [chirp_window_metrics(run, w, PlantParameters(), chirp)
               for w in windows_of(run, experiment)]
    rows = paper_rows('chirp', experiment.report[:1], results)
    # Without the DOB the response is outside the tolerances at the lowest frequency.
    assert rows[0][3] == '< 0.4'
    assert float(rows[0][4]) == pytest.approx(results[1]['fidelity_bandwidth_hz'])
    assert rows[0][2] == '- / -'      # no paper value
    metrics = [row[1] for row in table_rows('chirp', results)]
    assert metrics.count('fidelity bandwidth, 1 dB and 10 deg of the desired (12) [Hz]') == 2
    path = tmp_path / 'chirp.png'
    plot_frequency_responses(results, str(path), 'chirp')
    assert path.stat().st_size > 10_000


def test_chirp_file_changes_parameters_between_sweeps():
    experiment = load_experiment(CHIRP_FILE)
    chirp = environment_from_mapping({k: v for k, v in experiment.simulator.items()
                                      if k.startswith('environment.')})
    assert chirp.torque_profile == 'chirp'
    assert (chirp.chirp_start_hz, chirp.chirp_end_hz) == (0.1, 50.0)
    assert chirp.chirp_duration <= chirp.torque_duration < chirp.torque_period
    for event in experiment.parameter_changes:
        # In the gap before a sweep restarts: every sweep runs with one set of gains.
        into = (event.at - chirp.torque_start) % chirp.torque_period
        assert chirp.chirp_duration - 1e-9 <= into < chirp.torque_period, event.at


# -- the pieces alone --------------------------------------------------------------------------

def test_fidelity_bandwidth_stops_at_the_first_frequency_outside():
    f = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    desired = np.ones(5, dtype=complex)
    response = desired * np.array([1.0, 1.05, 1.1, 1.2, 1.0])     # 1.58 dB at 4 Hz
    band = fidelity_bandwidth(f, response, desired)
    assert (band['from_hz'], band['to_hz'], band['leaves_at_hz']) == (1.0, 3.0, 4.0)
    assert band['error_db'] == pytest.approx(20.0 * math.log10(1.2))
    # A phase error of 11 degrees counts as well.
    rotated = desired * np.exp(1j * np.radians([0.0, 5.0, 11.0, 0.0, 0.0]))
    assert fidelity_bandwidth(f, rotated, desired)['to_hz'] == 2.0
    # A frequency without coherence is skipped, not a failure.
    coherent = np.array([True, True, True, False, True])
    assert fidelity_bandwidth(f, response, desired, coherent)['to_hz'] == 5.0
    assert fidelity_bandwidth(f, response, desired, coherent)['leaves_at_hz'] is None
    # Outside at the first frequency: no band.
    band = fidelity_bandwidth(f, 2.0 * desired, desired)
    assert band['to_hz'] is None and band['leaves_at_hz'] == 1.0
    assert fidelity_bandwidth(f, response, desired, np.zeros(5, dtype=bool))['from_hz'] is None


def test_low_coherence_bands():
    f = np.arange(1.0, 8.0)
    coherence = np.array([0.99, 0.5, 0.4, 0.95, 0.2, 0.99, 0.1])
    assert low_coherence_bands(f, coherence) == [[2.0, 3.0], [5.0, 5.0], [7.0, 7.0]]
    assert low_coherence_bands(f, np.ones(7)) == []


@pytest.mark.parametrize('start, end, segment, match', [
    (1.0, 1.0, 0.5, r'window \[1, 1\) s is empty'),
    (0.0, 1.0, 2.0, r'segment_s = 2 s is longer than the window'),
    (0.0, 1.0, -1.0, r'segment_s = -1.0 s must be > 0'),
])
def test_bad_windows_are_refused(chirp_run, start, end, segment, match):
    _, offline, _ = chirp_run
    with pytest.raises(ValueError, match=match):
        estimate_response(recorded(offline, 100.0, 7.36), start, end, segment)
