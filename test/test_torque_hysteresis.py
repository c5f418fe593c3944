"""The torque sensor's hysteresis band (nonideal.torque_hysteresis): off by default, a play of
width b when on, and a hysteresis that the DOB leaves in Fig. 9's loop."""

import math
import os

import numpy as np
import pytest

from ros_harness import ROOT
from sea_analysis.interaction import loop_width_at_zero
from sea_bringup.experiment import load_experiment
from sea_bringup.offline import play_offline
import sea_core.actuator
from sea_core.actuator import (EnvironmentConfig, NonIdealities, SimulatedActuator,
                               nonidealities_from_mapping)
from sea_core.params import PlantParameters, SeaParameterError

PLANT = PlantParameters()
PERIOD = 2e-4  # [s], the paper's 5 kHz
#: The samples of _samples() before the band existed (see the identity test).
GOLDEN = os.path.join(ROOT, 'test', 'data', 'actuator_default_samples.npy')

# No torque quantization: it would round a changed last bit of the reading away.
FULL = dict(motor_coulomb=0.05, motor_stribeck=0.02, motor_viscous=0.001, output_coulomb=2.0,
            output_viscous=0.5, torque_noise_std=0.05, torque_bias=0.1,
            encoder_resolution=1e-5, amplifier_current_limit=30.0,
            amplifier_bandwidth_hz=2000.0, measurement_delay_steps=2)
ENVIRONMENT = dict(torque_profile='chirp', torque_amplitude=2.0, chirp_start_hz=1.0,
                   chirp_end_hz=50.0, chirp_duration=0.1, hand_enabled=True,
                   hand_amplitude=0.05, hand_frequency_hz=5.0)


def _current(n):
    return 10.0 * math.sin(2.0 * math.pi * 20.0 * n * PERIOD)


def _samples(module, steps=600):
    actuator = module.SimulatedActuator(PLANT, PERIOD, 10, module.NonIdealities(**FULL),
                                        module.EnvironmentConfig(**ENVIRONMENT), seed=4)
    rows = []
    for n in range(steps):
        m, g = actuator.measurement(), actuator.ground_truth()
        rows.append((m.position, m.velocity, m.spring_torque, g.spring_torque,
                     g.load_position, g.external_torque))
        actuator.step(_current(n))
    return rows


def test_off_by_default_gives_the_samples_of_before():
    assert NonIdealities().torque_hysteresis == 0.0
    # Every other non-ideality on, noise included: the samples of GOLDEN, recorded from the
    # actuator before the band existed (commit 61b6670; the file was written at 3400b44, whose
    # actuator gave 61b6670's samples bit for bit, on an Intel Xeon). Bit for bit on the CPU
    # it was recorded on; on another the plant's matrix exponential (scipy.linalg.expm through
    # OpenBLAS, whose kernels depend on the CPU) differs in the last bits: 4.8e-12 N*m at most
    # on an AMD EPYC. A changed model moves them by far more than 1e-9 of a signal's peak.
    samples, golden = np.array(_samples(sea_core.actuator)), np.load(GOLDEN)
    peak = np.abs(golden).max(axis=0)
    assert np.all(np.abs(samples - golden) <= 1e-9 * peak), np.abs(samples - golden).max(axis=0)


def _slow_sweep(band, cycles=3, steps_per_cycle=4000, peak_current=20.0):
    # The hand (amplitude 0) holds the output near 0 while the motor current goes up and down
    # a triangle slowly: the true spring torque sweeps about +-kt N i and back.
    environment = EnvironmentConfig(hand_enabled=True, hand_amplitude=0.0,
                                    hand_stiffness=1.0e5, hand_damping=100.0)
    actuator = SimulatedActuator(PLANT, PERIOD, 10, NonIdealities(torque_hysteresis=band),
                                 environment)
    phase = np.arange(cycles * steps_per_cycle) / steps_per_cycle
    triangle = peak_current * (2.0 * np.abs(2.0 * ((phase + 0.25) % 1.0) - 1.0) - 1.0)
    measured, true = [], []
    for current in triangle:
        actuator.step(current)
        measured.append(actuator.measurement().spring_torque)
        true.append(actuator.ground_truth().spring_torque)
    return np.array(measured), np.array(true)


@pytest.mark.parametrize('band', [0.5, 3.0])
def test_band_b_gives_a_measured_vs_true_loop_of_width_b(band):
    measured, true = _slow_sweep(band)
    assert np.ptp(true) > 8.0 * band   # the sweep goes well beyond the band both ways
    error = measured - true
    assert np.all(np.abs(error) <= band / 2 + 1e-9)
    # Rising: the reading lags by b/2; falling: it leads by b/2 (once the band is taken up).
    rising = np.diff(true, prepend=true[0]) > 0
    taken_up = np.abs(np.abs(error) - band / 2) < 1e-9
    assert np.mean(taken_up) > 0.9
    assert np.all(error[rising & taken_up] < 0) and np.all(error[~rising & taken_up] > 0)
    # As the analysis measures a loop: the reading against the true torque, at true = 0.
    loop = loop_width_at_zero(true, measured)
    assert loop['increasing_crossings'] >= 2 and loop['decreasing_crossings'] >= 2
    assert loop['width_N_m'] == pytest.approx(-band, abs=1e-6)   # lags: a "negative" loop


def test_band_is_deterministic_and_reset_repeats_it():
    nonideal = NonIdealities(**FULL, torque_hysteresis=1.5)
    actuator = SimulatedActuator(PLANT, PERIOD, 10, nonideal, EnvironmentConfig(**ENVIRONMENT),
                                 seed=2)

    def run():
        out = []
        for n in range(400):
            actuator.step(_current(n))
            out.append(actuator.measurement())
        return out
    first = run()
    actuator.reset()
    assert run() == first


@pytest.mark.parametrize('value, match', [
    (-0.5, r'nonideal\.torque_hysteresis = -0\.5 is out of range \[0, 1000\] N\*m'),
    (math.nan, r'nonideal\.torque_hysteresis = nan must be finite'),
    ('wide', r"nonideal\.torque_hysteresis = 'wide' must be a number"),
])
def test_bad_band_is_refused_with_the_value(value, match):
    with pytest.raises(SeaParameterError, match=match):
        nonidealities_from_mapping({'nonideal.torque_hysteresis': value})


def _fig9_widths(band):
    """Fig. 9's loop width at zero [N*m], (DOB off, DOB on), measured as calibrate_testbed does."""
    fig9 = load_experiment(os.path.join(ROOT, 'config', 'experiments', 'fig9.yaml'))
    switch = fig9.parameter_changes[0].at
    run = play_offline(fig9, {'nonideal.torque_hysteresis': band})
    widths = []
    for start, end in ((0.0, switch), (switch, fig9.duration)):
        inside = (run.time >= start + 0.25) & (run.time < end)
        widths.append(loop_width_at_zero(run.theta_L[inside],
                                         run.tau_ext[inside])['width_N_m'])
    return widths


def test_the_dob_does_not_remove_the_sensor_band_from_fig9s_loop():
    band = 3.0
    off_0, on_0 = _fig9_widths(0.0)
    off_b, on_b = _fig9_widths(band)
    assert on_0 < 1.0    # today: the DOB cancels the motor-side sources
    # With the DOB the reading follows the command: the load cell keeps the whole band.
    assert on_b - on_0 == pytest.approx(band, rel=0.05)
    # Without it the loop grows too (the torque loop's finite gain takes part of the band).
    assert 0.5 * band < off_b - off_0 <= band
