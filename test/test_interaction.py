"""Interaction metrics of Figs. 8-9 (sea_analysis.interaction), without ROS.

Synthetic loops check the width and stiffness measures (and their sign convention); the
linear prediction of the hand experiments is checked against a lumped model derived here from
the plant parameters alone, against the frequency response of eq. (14), and against the
discrete controller stepping the simulated actuator (sea_core), which share no code with it.

Without the DOB the torque loop leaves part of the motor's damping at the output. At low
frequency (spring stiff, Kdi = 0, theta_ref = 0), with q = theta_m / N, the motor equation
N^2 Jm q'' + N^2 bm q' = N kt i - tau_k and i = FF tau_d + Kpt (tau_d - tau_k) + Kdt (...)',
where N kt FF = 1, give tau_d - tau_k = N^2 bm q' / (1 + N kt Kpt) + O(s^2), and q = theta_L +
tau_k / k. So the actuator renders Z(s) = J_L s^2 + b_eff s + Kpi with

    b_eff = N^2 bm (1 - Kpi / k) / (1 + N kt Kpt)     (15.21 N*m*s/rad at Kpi = 100 N*m/rad),

and the hand (H = K_h + B_h s) moves it as theta_L = H / (Z + H) theta_h. At zero position the
load cell reads b_eff omega_L (plus J_L theta_L'' = 0 there), so the loop width is
2 b_eff |omega_L| = 2 b_eff w |theta_L|: 8.60 N*m for the slow hand of Fig. 9 (K_h = 1000,
B_h = 10, A = 0.33 rad, 0.15 Hz). The discrete simulation gives the same 8.60 N*m.
"""

import math

import control
import numpy as np
import pytest

from sea_analysis.interaction import (felt_torque_metrics, hand_loop_prediction,
                                      loop_width_at_zero, peak_abs, stiffness_fit)
from sea_core.actuator import EnvironmentConfig, NonIdealities, SimulatedActuator
from sea_core.controller import DobImpedanceController
from sea_core.model import ClosedLoopModel
from sea_core.params import ControllerConfig, PlantParameters

PLANT = PlantParameters()
HAND_K = 1000.0      # [N*m/rad]
HAND_B = 10.0        # [N*m*s/rad]
RATE = 5000.0        # [Hz] the controller's tick rate


def synthetic_loop(stiffness, damping, amplitude=0.3, frequency=0.5, periods=20,
                   rate=1000.0, torque_noise=0.0, position_noise=0.0, seed=0):
    """theta = A sin(w t) (+ noise), tau = K theta + c omega (+ noise)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, periods / frequency, 1.0 / rate)
    w = 2.0 * math.pi * frequency
    theta = amplitude * np.sin(w * t)
    tau = stiffness * theta + damping * amplitude * w * np.cos(w * t)
    theta = theta + position_noise * rng.standard_normal(t.size)
    tau = tau + torque_noise * rng.standard_normal(t.size)
    return t, theta, tau


def test_width_and_stiffness_of_a_noisy_dissipative_loop():
    stiffness, damping, amplitude, frequency = 100.0, 5.0, 0.3, 0.5
    _, theta, tau = synthetic_loop(stiffness, damping, amplitude, frequency, periods=20,
                                   torque_noise=0.05, position_noise=1e-4, seed=3)
    expected = 2.0 * damping * amplitude * 2.0 * math.pi * frequency      # 9.42 N*m
    loop = loop_width_at_zero(theta, tau)
    assert loop['width_N_m'] == pytest.approx(expected, rel=0.01)
    # Starting at zero going up: the first crossing has no side before it and is not counted.
    assert loop['increasing_crossings'] == 19 and loop['decreasing_crossings'] == 20
    assert loop['torque_range_N_m'] >= loop['width_N_m']
    fit = stiffness_fit(theta, tau)
    assert fit['stiffness_N_m_per_rad'] == pytest.approx(stiffness, rel=0.01)
    assert abs(fit['offset_N_m']) < 0.05
    assert 0.0 < fit['r_squared'] < 1.0


def test_exact_line_fits_exactly():
    theta = np.linspace(-0.3, 0.3, 50)
    fit = stiffness_fit(theta, 80.0 * theta + 1.5)
    assert fit['stiffness_N_m_per_rad'] == pytest.approx(80.0, rel=1e-12)
    assert fit['offset_N_m'] == pytest.approx(1.5, rel=1e-12)
    assert fit['r_squared'] == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError):
        stiffness_fit(np.zeros(5), np.arange(5.0))


def test_reversed_loop_has_negative_width():
    # Torque lagging (an active, energy-giving loop): tau = K theta - c omega.
    _, theta, tau = synthetic_loop(100.0, -5.0, periods=4)
    loop = loop_width_at_zero(theta, tau)
    assert loop['width_N_m'] == pytest.approx(-2.0 * 5.0 * 0.3 * math.pi, rel=1e-3)
    # The same loop traversed backwards in time is dissipative again.
    assert loop_width_at_zero(theta[::-1], tau[::-1])['width_N_m'] == \
        pytest.approx(2.0 * 5.0 * 0.3 * math.pi, rel=1e-3)


def test_noise_chatter_around_zero_adds_no_crossings():
    _, theta, tau = synthetic_loop(100.0, 5.0, periods=6.25, rate=20000.0,
                                   position_noise=2e-4, seed=1)
    raw_sign_changes = np.count_nonzero(np.diff(np.signbit(theta)))
    assert raw_sign_changes > 2 * 12          # the noise does chatter around zero ...
    loop = loop_width_at_zero(theta, tau)      # ... but only the 12 real crossings count
    assert (loop['increasing_crossings'], loop['decreasing_crossings']) == (6, 6)
    assert loop['band_rad'] == pytest.approx(1e-3 * np.ptp(theta))
    assert loop['width_N_m'] == pytest.approx(2.0 * 5.0 * 0.3 * math.pi, rel=0.01)
    # A band of zero counts the chatter.
    chattering = loop_width_at_zero(theta, tau, band=0.0)
    assert chattering['increasing_crossings'] > 6


def test_dwelling_and_touching_the_centre():
    # Up through zero with a wiggle across it: one crossing, torque averaged over the wiggle.
    position = np.array([-1.0, -0.5, 1e-5, -1e-5, 2e-5, 0.5, 1.0])
    torque = np.array([0.0, 0.0, 4.0, 4.0, 4.0, 0.0, 0.0])
    loop = loop_width_at_zero(position, torque, band=1e-3)
    assert (loop['increasing_crossings'], loop['decreasing_crossings']) == (1, 0)
    assert loop['width_N_m'] is None and loop['torque_range_N_m'] is None
    # Up to the centre and back without passing the band: no crossing.
    touch = loop_width_at_zero([-1.0, -0.5, 5e-4, -0.5, -1.0], np.zeros(5), band=1e-3)
    assert (touch['increasing_crossings'], touch['decreasing_crossings']) == (0, 0)
    # One crossing each way, the torque interpolated at the crossings; a centre elsewhere.
    loop = loop_width_at_zero([1.0, 3.0, 1.0], [0.0, 2.0, 6.0], centre=2.0, band=0.0)
    assert loop['width_N_m'] == pytest.approx(1.0 - 4.0)
    assert loop['torque_range_N_m'] == pytest.approx(3.0)


def test_too_few_crossings_give_none():
    _, theta, tau = synthetic_loop(100.0, 5.0, periods=0.4)      # rises and falls, no crossing
    for loop in (loop_width_at_zero(theta, tau), loop_width_at_zero(theta + 0.1, tau),
                 loop_width_at_zero([0.0], [1.0]), loop_width_at_zero([], [])):
        assert loop['width_N_m'] is None and loop['torque_range_N_m'] is None
    with pytest.raises(ValueError):
        loop_width_at_zero([0.0, 1.0], [0.0])
    with pytest.raises(ValueError):
        loop_width_at_zero([0.0, np.nan], [0.0, 1.0])


def test_felt_torque_metrics_of_a_known_sine():
    t = np.arange(0.0, 10.0, 1e-3)
    w = 2.0 * math.pi * 0.7
    position = 0.02 + 0.1 * np.sin(w * t)        # offset: crossings of the mid-range
    torque = 3.0 * np.sin(w * t + 0.4)
    metrics = felt_torque_metrics(t, position, torque)
    assert metrics['peak_abs_torque_N_m'] == pytest.approx(3.0, rel=1e-4)
    assert metrics['rms_torque_N_m'] == pytest.approx(3.0 / math.sqrt(2.0), rel=1e-3)
    assert metrics['position_amplitude_rad'] == pytest.approx(0.1, rel=1e-4)
    assert metrics['frequency_hz'] == pytest.approx(0.7, rel=1e-4)
    assert peak_abs([-4.0, 1.0, 3.5]) == 4.0
    still = felt_torque_metrics(t, np.zeros_like(t), torque)
    assert still['frequency_hz'] is None and still['position_amplitude_rad'] == 0.0


# -- the linear prediction of the hand experiments ---------------------------------------------

def closed_loop(Kpi, dob, Kdi=0.0):
    config = ControllerConfig(Kpi=Kpi, Kdi=Kdi, dob_enabled=dob)
    return ClosedLoopModel(PLANT, config, derivative_filters=True).external_torque_response()


def reflected_damping(Kpi, config=ControllerConfig()):
    """b_eff of the module docstring [N*m*s/rad]: motor damping the torque loop leaves."""
    p = PLANT
    return p.N ** 2 * p.bm * (1.0 - Kpi / p.k) / (1.0 + p.N * p.kt * config.Kpt)


def lumped_position_gain(Kpi, b_eff, w):
    """|theta_L / theta_h| of the lumped actuator Z = J_L s^2 + b_eff s + Kpi with the hand."""
    s = 1j * w
    z = PLANT.JL * s ** 2 + (b_eff + PLANT.bL) * s + Kpi
    h = HAND_K + HAND_B * s
    return abs(h / (z + h))


def times_for(frequency, periods):
    return np.arange(0.0, periods / frequency, 1.0 / RATE)


def steady_width(times, position, torque, frequency):
    steady = times >= 0.25 / frequency        # after the grip's transient
    return loop_width_at_zero(position[steady], torque[steady])


def test_hand_loop_width_without_dob_is_the_reflected_motor_damping():
    f, amplitude = 0.15, 0.33
    w = 2.0 * math.pi * f
    t = times_for(f, 2.6)
    prediction = hand_loop_prediction(closed_loop(100.0, False), HAND_K, HAND_B, amplitude,
                                      f, 0.0, t)
    loop = steady_width(t, prediction['position'], prediction['external_torque'], f)
    b_eff = reflected_damping(100.0)
    derived = 2.0 * b_eff * w * amplitude * lumped_position_gain(100.0, b_eff, w)
    assert derived == pytest.approx(8.60, abs=0.01)
    assert loop['width_N_m'] == pytest.approx(derived, rel=0.01)
    assert loop['increasing_crossings'] >= 2 and loop['decreasing_crossings'] >= 2
    # The rendered stiffness stays near Kpi (the hand's spring is ten times stiffer).
    fit = stiffness_fit(prediction['position'][t >= 0.25 / f],
                        prediction['external_torque'][t >= 0.25 / f])
    assert fit['stiffness_N_m_per_rad'] == pytest.approx(100.0, rel=0.01)


def test_hand_loop_width_with_dob_is_small():
    f = 0.15
    t = times_for(f, 2.6)
    prediction = hand_loop_prediction(closed_loop(100.0, True), HAND_K, HAND_B, 0.33, f, 0.0, t)
    loop = steady_width(t, prediction['position'], prediction['external_torque'], f)
    # About -0.24 N*m: with Kdi = 0 the DOB cancels the motor damping and its phase lag makes
    # the rendered spring slightly active (eq. 14 alone has poles at 0.5 +- 19.2j rad/s; the
    # hand's damping stabilises it).
    assert abs(loop['width_N_m']) < 1.0
    assert abs(loop['width_N_m']) < 0.1 * 8.6


@pytest.mark.parametrize('dob', [False, True])
def test_transparency_prediction_matches_the_frequency_response(dob):
    f, amplitude = 0.6, 0.06
    w = 2.0 * math.pi * f
    t = times_for(f, 2.0)
    g = closed_loop(0.0, dob)
    assert ClosedLoopModel(PLANT, ControllerConfig(Kpi=0.0, Kdi=0.0, dob_enabled=dob),
                           derivative_filters=True).stability()[0] == 'marginal'
    prediction = hand_loop_prediction(g, HAND_K, HAND_B, amplitude, f, 0.0, t)
    # Steady state (second period): tau_ext = H / (1 + G H) theta_h, from G(jw) directly.
    h = HAND_K + HAND_B * 1j * w
    g_jw = complex(g(1j * w))
    steady_amplitude = amplitude * abs(h / (1.0 + g_jw * h))
    second = t >= 1.0 / f
    assert peak_abs(prediction['external_torque'][second]) == \
        pytest.approx(steady_amplitude, rel=0.005)
    settled = t >= 0.25 / f
    assert felt_torque_metrics(t[settled], prediction['position'][settled],
                               prediction['external_torque'][settled])['frequency_hz'] == \
        pytest.approx(f, rel=1e-3)
    if dob:
        # Near the ideal of a free inertia: J_L w^2 |theta_L| (0.13 N*m), far below 1 N*m.
        ideal = PLANT.JL * w ** 2 * amplitude * lumped_position_gain(0.0, 0.0, w)
        assert ideal < steady_amplitude < 0.3
    else:
        # Lumped model: Z = J_L s^2 + b_eff s, tau_ext = Z H / (Z + H) theta_h (3.5 N*m).
        b_eff = reflected_damping(0.0)
        s = 1j * w
        z = PLANT.JL * s ** 2 + b_eff * s
        lumped = amplitude * abs(z * h / (z + h))
        assert steady_amplitude == pytest.approx(lumped, rel=0.02)
        assert 2.0 < steady_amplitude < 5.0


def test_unstable_loop_with_the_hand_raises():
    t = times_for(1.0, 1.0)
    negative_damping = control.tf([1.0], [0.15, -5.0, 0.0])     # B_h = 1 cannot make up for it
    with pytest.raises(ValueError, match='unstable'):
        hand_loop_prediction(negative_damping, HAND_K, 1.0, 0.1, 1.0, 0.0, t)
    with pytest.raises(ValueError, match='unstable'):    # spring on a free inertia: oscillates
        hand_loop_prediction(control.tf([1.0], [0.15, 0.0, 0.0]), HAND_K, 0.0, 0.1, 1.0, 0.0, t)
    with pytest.raises(ValueError, match='equally spaced'):
        hand_loop_prediction(closed_loop(100.0, False), HAND_K, HAND_B, 0.1, 1.0, 0.0,
                             np.array([0.0, 0.1, 0.3]))
    with pytest.raises(ValueError, match='strictly proper'):
        hand_loop_prediction(control.tf([1.0], [1.0]), HAND_K, HAND_B, 0.1, 1.0, 0.0, t)


def test_hand_gripping_later_leaves_the_output_at_rest_before():
    f = 0.6
    t = times_for(f, 2.0)
    start = 0.5
    late = hand_loop_prediction(closed_loop(0.0, False), HAND_K, HAND_B, 0.06, f, start, t)
    before = t < start
    assert np.all(late['position'][before] == 0.0)
    assert np.all(late['external_torque'][before] == 0.0)
    early = hand_loop_prediction(closed_loop(0.0, False), HAND_K, HAND_B, 0.06, f, 0.0, t)
    shift = int(round(start * RATE))
    np.testing.assert_allclose(late['external_torque'][shift:],
                               early['external_torque'][:t.size - shift], atol=1e-6)
    # A grip between two samples: the response is the same one, read off the grid.
    off = start + 0.3 / RATE
    between = hand_loop_prediction(closed_loop(0.0, False), HAND_K, HAND_B, 0.06, f, off, t)
    after = t >= off
    assert np.all(between['external_torque'][~after] == 0.0)
    np.testing.assert_allclose(between['external_torque'][after],
                               np.interp(t[after] - off, t, early['external_torque']),
                               atol=2e-3)


# -- against the discrete controller on the simulated actuator ---------------------------------

def simulate_hand(Kpi, dob, amplitude, frequency, steps):
    environment = EnvironmentConfig(hand_enabled=True, hand_amplitude=amplitude,
                                    hand_frequency_hz=frequency, hand_stiffness=HAND_K,
                                    hand_damping=HAND_B)
    actuator = SimulatedActuator(PLANT, 1.0 / RATE, 10, NonIdealities(), environment, seed=1)
    controller = DobImpedanceController(ControllerConfig(Kpi=Kpi, Kdi=0.0, dob_enabled=dob))
    time = np.empty(steps)
    position = np.empty(steps)
    torque = np.empty(steps)
    for index in range(steps):
        measurement = actuator.measurement()
        time[index] = measurement.time
        position[index] = measurement.position
        torque[index] = actuator.external_torque()
        actuator.step(controller.step(measurement.position, measurement.spring_torque,
                                      0.0).current)
    return time, position, torque


@pytest.mark.parametrize('dob', [False, True])
def test_transparency_prediction_matches_the_discrete_simulation(dob):
    f, amplitude = 0.6, 0.06
    t, position, torque = simulate_hand(0.0, dob, amplitude, f, int(RATE / f) + 1)
    prediction = hand_loop_prediction(closed_loop(0.0, dob), HAND_K, HAND_B, amplitude, f,
                                      0.0, t)
    # Peak over the period (3.54 N*m without the DOB; 2.58 N*m with it, set by the grip's
    # jerk at t = 0: the hand's damper meets omega_h = A w at once) and after the first 0.25 s.
    for window in (t >= 0.0, t >= 0.25):
        assert peak_abs(prediction['external_torque'][window]) == \
            pytest.approx(peak_abs(torque[window]), rel=0.02)
    np.testing.assert_allclose(prediction['position'], position, rtol=0, atol=1e-4)
    np.testing.assert_allclose(prediction['external_torque'], torque, rtol=0, atol=0.05)


@pytest.mark.parametrize('dob', [False, True])
def test_loop_width_prediction_matches_the_discrete_simulation(dob):
    f, amplitude = 0.15, 0.33
    t, position, torque = simulate_hand(100.0, dob, amplitude, f, int(1.6 * RATE / f))
    prediction = hand_loop_prediction(closed_loop(100.0, dob), HAND_K, HAND_B, amplitude, f,
                                      0.0, t)
    simulated = steady_width(t, position, torque, f)
    predicted = steady_width(t, prediction['position'], prediction['external_torque'], f)
    assert simulated['increasing_crossings'] == predicted['increasing_crossings'] >= 1
    assert simulated['decreasing_crossings'] == predicted['decreasing_crossings'] >= 1
    assert predicted['width_N_m'] == pytest.approx(simulated['width_N_m'], rel=0.02, abs=0.02)
