"""The simulated testbed (Fig. 2): ideal = SeaPlant, and each non-ideality and input on its own."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

from sea_core.actuator import (ACTUATOR_TABLE, ENVIRONMENT_TABLE, TORQUE_PROFILES, ChoiceSpec,
                               EnvironmentConfig, NonIdealities, SimulatedActuator,
                               environment_from_mapping, nonidealities_from_mapping)
from sea_core.controller import DobImpedanceController
from sea_core.params import ControllerConfig, ParameterSpec, PlantParameters, SeaParameterError
from sea_core.plant import SeaPlant, state_space
from sea_core.closed_loop import simulate, step_signal

PLANT = PlantParameters()
PERIOD = 2e-4  # [s], the paper's 5 kHz
SUBSTEPS = 10
H = PERIOD / SUBSTEPS  # [s]
MGL = 1.8 * 9.81 * 0.25  # Fig. 7: 1.8 kg on a 0.25 m lever [N*m]
LEVER_INERTIA = 1.8 * 0.25 ** 2  # [kg*m^2]


def _actuator(nonideal=NonIdealities(), environment=EnvironmentConfig(), plant=PLANT, seed=0):
    return SimulatedActuator(plant, PERIOD, SUBSTEPS, nonideal, environment, seed)


def _run(actuator, steps, current=0.0):
    """Step ``steps`` times; return (ground truths, measurements), sample 0 at t = 0."""
    truths, samples = [actuator.ground_truth()], [actuator.measurement()]
    for n in range(steps):
        actuator.step(current(n) if callable(current) else current)
        truths.append(actuator.ground_truth())
        samples.append(actuator.measurement())
    return truths, samples


def _field(records, name):
    return np.array([getattr(record, name) for record in records])


def _states(truths):
    return np.column_stack([_field(truths, name) for name in (
        'motor_position', 'motor_velocity', 'load_position', 'load_velocity')])


def _smoothing_for(force, inertia, margin=1.1):
    """Smallest friction_smoothing_velocity the sub-step allows, with a margin [rad/s]."""
    return margin * force * H / inertia


# -- the ideal profile is the plant of eqs. (1)-(2) --------------------------------------------


def test_ideal_profile_reproduces_seaplant_sample_for_sample():
    currents = np.random.default_rng(7).normal(0.0, 5.0, 3000)
    actuator = _actuator()
    truths, samples = _run(actuator, len(currents), lambda n: currents[n])
    plant = SeaPlant(PLANT, PERIOD, SUBSTEPS)
    expected = [np.zeros(4)]
    for current in currents:
        expected.append(plant.step(expected[-1], current))
    expected = np.array(expected)
    states = _states(truths)
    # Python floats vs numpy's BLAS: same products, other summation order (and no FMA).
    scale = np.max(np.abs(expected), axis=0)
    assert np.all(np.abs(states - expected) <= 1e-11 * scale)
    assert _field(truths, 'time') == pytest.approx(np.arange(len(currents) + 1) * PERIOD,
                                                   abs=1e-15)
    tau_k = np.array([plant.measure(x)[1] for x in expected])
    assert np.all(np.abs(_field(samples, 'spring_torque') - tau_k) <= 1e-11 * np.max(abs(tau_k)))
    # The ideal sensors report the truth, the amplifier applies the command.
    assert np.array_equal(_field(samples, 'position'), states[:, 2])
    assert np.array_equal(_field(samples, 'velocity'), states[:, 3])
    assert np.array_equal(_field(samples, 'spring_torque'), _field(truths, 'spring_torque'))
    assert np.array_equal(_field(truths, 'applied_current')[1:], currents)
    for name in ('external_torque', 'motor_friction_torque', 'output_friction_torque'):
        assert not np.any(_field(truths, name))


@pytest.mark.parametrize('environment, tau_ext', [
    (EnvironmentConfig(), None),
    (EnvironmentConfig(torque_profile='step', torque_amplitude=3.0, torque_start=0.05),
     lambda t: step_signal(t, 3.0, 0.05)),
], ids=['no environment', 'step torque'])
def test_closed_loop_matches_simulate(environment, tau_ext):
    """The controller ticking on measurement()/step() is sea_core.closed_loop.simulate's loop."""
    cfg = ControllerConfig()
    run = simulate(PLANT, cfg, 0.2, theta_ref=0.05, tau_ext=tau_ext, substeps=SUBSTEPS)
    actuator = _actuator(environment=environment)
    ctrl = DobImpedanceController(cfg)
    theta, current, applied_ext = [], [], []
    for _ in run.time:
        sample = actuator.measurement()
        out = ctrl.step(sample.position, sample.spring_torque, theta_ref=0.05)
        theta.append(sample.position)
        current.append(out.current)
        applied_ext.append(actuator.external_torque())
        actuator.step(out.current)
    assert np.max(np.abs(np.array(theta) - run.theta_L)) <= 1e-10 * np.max(np.abs(run.theta_L))
    assert np.max(np.abs(np.array(current) - run.current)) <= 1e-8 * np.max(np.abs(run.current))
    assert np.array_equal(applied_ext, run.tau_ext)


# -- repeatability ----------------------------------------------------------------------------

FULL = NonIdealities(motor_coulomb=0.05, motor_stribeck=0.02, motor_viscous=0.001,
                     output_coulomb=2.0, output_viscous=0.5, torque_noise_std=0.05,
                     torque_bias=0.1, torque_quantization=0.01, encoder_resolution=1e-5,
                     amplifier_current_limit=30.0, amplifier_bandwidth_hz=2000.0,
                     measurement_delay_steps=2)
FULL_ENVIRONMENT = EnvironmentConfig(torque_profile='chirp', torque_amplitude=2.0,
                                     chirp_start_hz=1.0, chirp_end_hz=50.0, chirp_duration=0.1,
                                     hand_enabled=True, hand_amplitude=0.05, hand_frequency_hz=5.0)


def _current(n):
    return 10.0 * math.sin(2.0 * math.pi * 20.0 * n * PERIOD)


def test_reset_repeats_the_run_exactly():
    actuator = _actuator(FULL, FULL_ENVIRONMENT, seed=3)
    first = _run(actuator, 500, _current)
    assert actuator.time == pytest.approx(500 * PERIOD) and actuator.step_index == 500
    actuator.reset()
    assert actuator.time == 0.0 and actuator.step_index == 0
    assert actuator.ground_truth().load_position == 0.0
    assert _run(actuator, 500, _current) == first


def test_measurement_is_drawn_once_per_step():
    actuator = _actuator(FULL, seed=1)
    actuator.step(1.0)
    assert actuator.measurement() == actuator.measurement()
    assert actuator.measurement().time == actuator.time


@pytest.mark.parametrize('seed_b, same', [(5, True), (6, False)])
def test_seed_sets_the_noise(seed_b, same):
    _, a = _run(_actuator(FULL, seed=5), 200, _current)
    _, b = _run(_actuator(FULL, seed=seed_b), 200, _current)
    torques_a, torques_b = _field(a, 'spring_torque'), _field(b, 'spring_torque')
    assert np.array_equal(torques_a, torques_b) == same
    # Noise only: the true motion is the same whatever the seed.
    assert np.array_equal(_field(a, 'position'), _field(b, 'position'))


# -- friction ---------------------------------------------------------------------------------


@pytest.mark.parametrize('coulomb, stribeck, current, held', [
    (0.1, 0.0, 1.0, True),     # kt i = 0.05 N*m < Fc = 0.1 N*m
    (0.1, 0.0, 3.0, False),    # 0.15 N*m > Fc
    (0.1, 0.05, 2.5, True),    # 0.125 N*m < breakaway Fc + Fs = 0.15 N*m
    (0.1, 0.05, 3.5, False),   # 0.175 N*m > breakaway
])
def test_motor_coulomb_and_stribeck_hold_below_breakaway(coulomb, stribeck, current, held):
    smoothing = _smoothing_for(coulomb + stribeck, PLANT.Jm)
    nonideal = NonIdealities(motor_coulomb=coulomb, motor_stribeck=stribeck,
                             motor_stribeck_velocity=0.5, friction_smoothing_velocity=smoothing)
    truths, _ = _run(_actuator(nonideal), 2500, current)   # 0.5 s
    speed = np.max(np.abs(_field(truths, 'motor_velocity')))
    travel = abs(truths[-1].motor_position)
    if held:
        # Smooth friction creeps: tanh(w/v_s) = kt i / (Fc + Fs) at the start, slower as the
        # spring winds up.
        creep = smoothing * math.atanh(PLANT.kt * current / (coulomb + stribeck))
        assert speed < 1.05 * creep and travel < 0.02, (speed, creep, travel)
    else:
        assert speed > 100 * smoothing and travel > 1.0, (speed, travel)
    friction = _field(truths, 'motor_friction_torque')
    assert np.all(friction * _field(truths, 'motor_velocity') <= 0.0)
    assert np.max(np.abs(friction)) <= coulomb + stribeck


@pytest.mark.parametrize('side', ['output', 'motor'])
def test_output_friction_is_outside_the_torque_sensor(side):
    """5 N*m at the output against 20 N*m of friction (at the output, or reflected to the
    motor): either holds the output, but only motor friction loads the spring (Fig. 9's point:
    the spring sensor does not see output friction, an external load cell does)."""
    if side == 'output':
        nonideal = NonIdealities(output_coulomb=20.0, output_viscous=20.0,
                                 friction_smoothing_velocity=_smoothing_for(20.0, PLANT.JL))
    else:
        nonideal = NonIdealities(motor_coulomb=20.0 / PLANT.N, output_viscous=20.0,
                                 friction_smoothing_velocity=_smoothing_for(20.0 / PLANT.N,
                                                                            PLANT.Jm))
    environment = EnvironmentConfig(torque_profile='step', torque_amplitude=5.0)
    actuator = _actuator(nonideal, environment)
    _run(actuator, 10000)  # 2 s, settled
    truth, sample = actuator.ground_truth(), actuator.measurement()
    assert truth.external_torque == 5.0
    assert abs(truth.load_velocity) < 1e-3
    if side == 'output':
        assert abs(sample.spring_torque) < 0.1, sample
        assert truth.output_friction_torque == pytest.approx(-5.0, rel=0.02)
    else:
        assert sample.spring_torque == pytest.approx(-5.0, rel=0.01)
        assert abs(truth.output_friction_torque) < 0.01


def test_motor_current_against_held_output_is_seen_by_the_sensor():
    """The reverse: the motor winds the spring against an output held by its friction; the
    sensor reads the motor's torque N kt i, the load cell zero, the bearing the difference."""
    nonideal = NonIdealities(output_coulomb=20.0,
                             friction_smoothing_velocity=_smoothing_for(20.0, PLANT.JL))
    actuator = _actuator(nonideal)
    _run(actuator, 10000, 1.0)
    truth = actuator.ground_truth()
    assert actuator.measurement().spring_torque == pytest.approx(PLANT.N * PLANT.kt * 1.0,
                                                                 rel=0.03)
    assert truth.external_torque == 0.0
    assert truth.output_friction_torque == pytest.approx(-truth.spring_torque, rel=1e-3)


def test_viscous_friction_dissipates_what_the_energy_loses():
    plant = PLANT.replace(bm=0.0, bL=0.0)
    nonideal = NonIdealities(motor_viscous=0.002, output_viscous=0.5)
    truths, _ = _run(_actuator(nonideal, plant=plant), 3000,
                     lambda n: 5.0 if n < 100 else 0.0)
    energy = (0.5 * plant.Jm * _field(truths, 'motor_velocity') ** 2
              + 0.5 * plant.JL * _field(truths, 'load_velocity') ** 2
              + 0.5 * _field(truths, 'spring_torque') ** 2 / plant.k)
    power = (_field(truths, 'motor_friction_torque') * _field(truths, 'motor_velocity')
             + _field(truths, 'output_friction_torque') * _field(truths, 'load_velocity'))
    assert np.all(power <= 0.0)
    coasting = slice(101, None)  # current off: only friction changes the energy
    assert np.all(np.diff(energy[coasting]) <= 0.0)
    dissipated = np.sum(power[coasting][1:] + power[coasting][:-1]) * PERIOD / 2.0
    assert energy[-1] - energy[101] == pytest.approx(dissipated, rel=1e-3)
    assert energy[-1] < 0.01 * energy[101]


def test_too_steep_explicit_terms_are_refused_with_the_numbers():
    smallest = 0.5 * H / PLANT.Jm
    with pytest.raises(SeaParameterError, match=(
            r'nonideal\.friction_smoothing_velocity = 0\.02 rad/s is too small for '
            r'nonideal\.motor_coulomb \+ nonideal\.motor_stribeck = 0\.5 N\*m at the sub-step '
            r'h = 2e-05 s: F h / \(Jm v_s\) = 3\.85 must be <= 1.*'
            rf'>= {smallest:.3g} rad/s')):
        _actuator(NonIdealities(motor_coulomb=0.5))
    with pytest.raises(SeaParameterError, match=r'nonideal\.output_coulomb = 500 N\*m'):
        _actuator(NonIdealities(output_coulomb=500.0))
    with pytest.raises(SeaParameterError, match=(
            r'environment\.hand_damping = 9000 N\*m\*s/rad is too large for the sub-step '
            r'h = 2e-05 s: B_h h / JL = 1\.2 must be <= 1; use hand_damping <= 7500')):
        _actuator(environment=EnvironmentConfig(hand_enabled=True, hand_damping=9000.0))
    # More sub-steps make the same friction acceptable.
    SimulatedActuator(PLANT, PERIOD, 40, NonIdealities(motor_coulomb=0.5))


def test_friction_at_the_smoothing_bound_does_not_chatter():
    smoothing = _smoothing_for(0.5, PLANT.Jm, margin=1.0)
    nonideal = NonIdealities(motor_coulomb=0.5, friction_smoothing_velocity=smoothing)
    truths, _ = _run(_actuator(nonideal), 500, lambda n: 5.0 if n < 250 else 0.0)
    velocity = _field(truths, 'motor_velocity')[1:]
    sign_changes = np.sum(np.signbit(velocity[1:]) != np.signbit(velocity[:-1]))
    assert sign_changes <= 4


# -- sensors ----------------------------------------------------------------------------------


@pytest.mark.parametrize('bias', [-0.3, 0.5])
def test_torque_bias_and_noise(bias):
    std, count = 0.05, 20000
    actuator = _actuator(NonIdealities(torque_bias=bias, torque_noise_std=std))
    _, samples = _run(actuator, count)  # at rest: the true spring torque is 0
    error = _field(samples, 'spring_torque')
    assert abs(np.mean(error) - bias) < 4.0 * std / math.sqrt(count)
    assert np.std(error) == pytest.approx(std, rel=0.10)


def test_torque_quantization_gives_multiples_of_the_step():
    step = 0.05
    actuator = _actuator(NonIdealities(torque_quantization=step))
    truths, samples = _run(actuator, 1000, _current)
    measured, true = _field(samples, 'spring_torque'), _field(truths, 'spring_torque')
    counts = measured / step
    assert np.allclose(counts, np.round(counts), rtol=0.0, atol=1e-9)
    assert np.all(np.abs(measured - true) <= step / 2 + 1e-12)
    assert len(np.unique(np.round(counts))) > 10  # the signal did move through many steps


def test_encoder_quantization_and_velocity_by_backward_difference():
    resolution = 2.0 * math.pi / 2 ** 14  # [rad]
    actuator = _actuator(NonIdealities(encoder_resolution=resolution))
    truths, samples = _run(actuator, 1000, _current)
    angle, true = _field(samples, 'position'), _field(truths, 'load_position')
    counts = angle / resolution
    assert np.allclose(counts, np.round(counts), rtol=0.0, atol=1e-9)
    assert np.all(np.abs(angle - true) <= resolution / 2 + 1e-15)
    assert len(np.unique(np.round(counts))) > 10
    velocity = _field(samples, 'velocity')
    assert np.allclose(velocity[1:], np.diff(angle) / PERIOD, rtol=0.0, atol=1e-9)
    assert velocity[0] == 0.0


@pytest.mark.parametrize('delay', [1, 3])
def test_measurement_delay_shifts_by_exactly_k_steps(delay):
    base = NonIdealities(torque_noise_std=0.02, torque_bias=0.1, torque_quantization=0.001,
                         encoder_resolution=1e-5)
    _, prompt = _run(_actuator(base, seed=2), 300, _current)
    _, late = _run(_actuator(base.replace(measurement_delay_steps=delay), seed=2), 300, _current)
    values = ('position', 'velocity', 'spring_torque')
    for n in range(len(late)):
        assert late[n].time == prompt[n].time  # stamped now, values from k steps ago
        reference = prompt[n - delay] if n >= delay else None
        got = tuple(getattr(late[n], name) for name in values)
        if reference is None:
            assert got == (0.0, 0.0, 0.1)  # the rest reading: bias, no noise
        else:
            assert got == tuple(getattr(reference, name) for name in values)


# -- amplifier --------------------------------------------------------------------------------


@pytest.mark.parametrize('command, applied', [(100.0, 5.0), (-100.0, -5.0), (3.0, 3.0)])
def test_amplifier_limit_clips(command, applied):
    limited = _actuator(NonIdealities(amplifier_current_limit=5.0))
    reference = _actuator()
    for _ in range(20):
        limited.step(command)
        reference.step(applied)
    assert limited.ground_truth() == reference.ground_truth()
    assert limited.ground_truth().applied_current == applied


def test_amplifier_bandwidth_is_first_order():
    tau = 10 * PERIOD  # time constant of 10 periods [s]
    bandwidth = 1.0 / (2.0 * math.pi * tau)  # [Hz]
    actuator = _actuator(NonIdealities(amplifier_bandwidth_hz=bandwidth))
    truths, _ = _run(actuator, 400, 2.0)
    applied = _field(truths, 'applied_current')
    assert applied[10] / 2.0 == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)  # 63 % at tau
    assert applied == pytest.approx(2.0 * (1.0 - np.exp(-np.arange(401) * PERIOD / tau)),
                                    abs=1e-12)
    # The plant gets the filtered current: compare with eqs. (1)-(2) plus di/dt = w (i* - i),
    # integrated exactly as one 5-state system.
    a, b, _ = state_space(PLANT)
    w = 1.0 / tau
    block = np.zeros((6, 6))
    block[:4, :4], block[:4, 4], block[4, 4], block[4, 5] = a, b[:, 0], -w, w
    phi = scipy.linalg.expm(block * PERIOD)
    x, exact = np.zeros(5), [np.zeros(5)]
    for _ in range(400):
        x = phi[:5, :5] @ x + phi[:5, 5] * 2.0
        exact.append(x)
    exact = np.array(exact)
    error = np.max(np.abs(_states(truths) - exact[:, :4]), axis=0)
    assert np.all(error <= 1e-5 * np.max(np.abs(exact[:, :4]), axis=0)), error
    # ...and not the unfiltered one.
    ideal = _states(_run(_actuator(), 400, 2.0)[0])
    assert np.max(np.abs(ideal[:, 1] - exact[:, 1])) > 0.01 * np.max(np.abs(exact[:, 1]))


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('bandwidth', [0.0, 2000.0])
def test_non_finite_command_trips_the_amplifier_to_zero_current(bad, bandwidth):
    """A servo drive cannot use a command that is not finite: zero current for that period
    (through its current loop, as a zero command), then it follows the next one."""
    nonideal = NonIdealities(amplifier_current_limit=5.0, amplifier_bandwidth_hz=bandwidth)
    tripped, reference = _actuator(nonideal), _actuator(nonideal)
    for k in range(30):
        command = 2.0 + 0.1 * k
        tripped.step(bad if k in (3, 4, 20) else command)
        reference.step(0.0 if k in (3, 4, 20) else command)
        assert tripped.ground_truth() == reference.ground_truth(), k
    assert tripped.step_index == 30


# -- environment ------------------------------------------------------------------------------


@pytest.mark.parametrize('environment, time, expected', [
    (dict(torque_profile='step', torque_amplitude=2.0, torque_start=0.01), 0.0098, 0.0),
    (dict(torque_profile='step', torque_amplitude=2.0, torque_start=0.01), 0.01, 2.0),
    (dict(torque_profile='step', torque_amplitude=-2.0, torque_start=0.01), 0.05, -2.0),
    (dict(torque_profile='ramp', torque_amplitude=3.0, torque_start=0.01,
          torque_ramp_time=0.02), 0.005, 0.0),
    (dict(torque_profile='ramp', torque_amplitude=3.0, torque_start=0.01,
          torque_ramp_time=0.02), 0.02, 1.5),
    (dict(torque_profile='ramp', torque_amplitude=3.0, torque_start=0.01,
          torque_ramp_time=0.02), 0.05, 3.0),
    (dict(torque_profile='sine', torque_amplitude=1.5, torque_frequency_hz=5.0,
          torque_start=0.01), 0.06, 1.5),
    (dict(torque_profile='sine', torque_amplitude=1.5, torque_frequency_hz=5.0,
          torque_start=0.01), 0.16, -1.5),
    (dict(torque_profile='sine', torque_amplitude=1.5, torque_frequency_hz=5.0,
          torque_start=0.01), 0.005, 0.0),
    # chirp 1 -> 11 Hz over 1 s: phase 2 pi (t + 5 t^2)
    (dict(torque_profile='chirp', torque_amplitude=1.0, chirp_start_hz=1.0, chirp_end_hz=11.0,
          chirp_duration=1.0), 0.1, math.sin(2.0 * math.pi * 0.15)),
    (dict(torque_profile='chirp', torque_amplitude=1.0, chirp_start_hz=1.0, chirp_end_hz=11.0,
          chirp_duration=1.0), 0.3, -1.0),
    (dict(torque_profile='chirp', torque_amplitude=1.0, chirp_start_hz=1.0, chirp_end_hz=11.0,
          chirp_duration=1.0), 0.9, math.sin(2.0 * math.pi * (0.9 + 5 * 0.81))),
    (dict(torque_profile='chirp', torque_amplitude=1.0, chirp_start_hz=1.0, chirp_end_hz=11.0,
          chirp_duration=1.0), 1.2, 0.0),
])
def test_torque_profiles(environment, time, expected):
    actuator = _actuator(environment=EnvironmentConfig(**environment))
    for _ in range(round(time / PERIOD)):
        actuator.step(0.0)
    assert actuator.time == pytest.approx(time)
    assert actuator.external_torque() == pytest.approx(expected, abs=1e-9)
    assert actuator.ground_truth().external_torque == actuator.external_torque()


def test_sine_torque_moves_the_free_output_as_eq_2_says():
    """Against the motor's reflected inertia and the spring: compare with the linear model
    driven by the same torque through SeaPlant (per-period ZOH at 100 sub-steps)."""
    environment = EnvironmentConfig(torque_profile='sine', torque_amplitude=2.0,
                                    torque_frequency_hz=3.0)
    truths, _ = _run(_actuator(environment=environment), 2000)
    plant, x, expected = SeaPlant(PLANT, H, 1), np.zeros(4), [np.zeros(4)]
    for n in range(2000):
        for j in range(SUBSTEPS):
            t = n * PERIOD + j * H
            x = plant.step(x, 0.0, 2.0 * math.sin(2.0 * math.pi * 3.0 * t))
        expected.append(x)
    expected = np.array(expected)
    assert np.max(np.abs(_states(truths) - expected)) <= 1e-9 * np.max(np.abs(expected))


def test_mass_drop_initial_acceleration_includes_the_mass_inertia():
    environment = EnvironmentConfig(torque_profile='mass_drop', torque_start=0.01)
    actuator = _actuator(environment=environment)
    truths, _ = _run(actuator, 51)
    before, after = truths[49], truths[51]
    assert before.external_torque == 0.0 and before.load_velocity == 0.0
    assert truths[50].external_torque == pytest.approx(MGL, rel=1e-12)
    acceleration = after.load_velocity / PERIOD
    assert acceleration == pytest.approx(MGL / (PLANT.JL + LEVER_INERTIA), rel=1e-3)


def test_mass_drop_conserves_angular_momentum():
    start = 50 * PERIOD
    moving = dict(current=lambda n: 20.0)
    dropped = _actuator(environment=EnvironmentConfig(torque_profile='mass_drop',
                                                      torque_start=start))
    free = _actuator()
    a, _ = _run(dropped, 50, **moving)
    b, _ = _run(free, 50, **moving)
    assert b[-1].load_velocity > 0.1
    assert a[-1].load_velocity == pytest.approx(
        b[-1].load_velocity * PLANT.JL / (PLANT.JL + LEVER_INERTIA), rel=1e-12)
    assert a[-1].load_position == b[-1].load_position


def test_mass_drop_static_deflection_against_a_held_motor():
    """Motor held by friction, output damped: at rest the spring carries the weight,
    tau_k = -m g L cos(theta_L), and theta_L is the spring's deflection under it."""
    nonideal = NonIdealities(motor_coulomb=1.0, output_viscous=20.0,
                             friction_smoothing_velocity=_smoothing_for(1.0, PLANT.Jm))
    actuator = _actuator(nonideal, EnvironmentConfig(torque_profile='mass_drop'))
    _run(actuator, 10000)  # 2 s
    truth = actuator.ground_truth()
    assert abs(truth.load_velocity) < 1e-3
    assert truth.external_torque == pytest.approx(MGL * math.cos(truth.load_position), rel=1e-12)
    assert truth.spring_torque == pytest.approx(-MGL * math.cos(truth.load_position), rel=1e-3)
    # The creeping motor gave way a little; the rest is the spring's deflection.
    spring_deflection = truth.load_position - truth.motor_position / PLANT.N
    assert spring_deflection == pytest.approx(MGL / PLANT.k, rel=1e-3)


# -- windows: torque_duration and torque_period ------------------------------------------------


def _in_windows(index, start, duration, period, count):
    """Is sub-step ``index`` inside one of ``count`` windows? (all in sub-steps, integers)"""
    return any(start + k * period <= index < start + k * period + duration
               for k in range(count))


def test_step_pulse_is_on_inside_its_window_only():
    environment = EnvironmentConfig(torque_profile='step', torque_amplitude=2.0,
                                    torque_start=0.01, torque_duration=0.02)
    truths, _ = _run(_actuator(environment=environment), 300)  # 0.06 s
    torque = _field(truths, 'external_torque')
    inside = (np.arange(301) >= 50) & (np.arange(301) < 150)  # [0.01 s, 0.03 s)
    assert np.array_equal(torque, np.where(inside, 2.0, 0.0))


@pytest.mark.parametrize('duration_substeps', [500, 502], ids=['at a sample', 'mid-period'])
def test_repeating_step_moves_the_output_as_three_pulses(duration_substeps):
    """Windows [0.01, 0.01 + d) every 0.03 s; the free output is SeaPlant driven by the same
    pulses, sub-step by sub-step (an edge between samples acts at its sub-step)."""
    start, period = 500, 1500  # [sub-steps]: 0.01 s, 0.03 s
    environment = EnvironmentConfig(torque_profile='step', torque_amplitude=2.0,
                                    torque_start=start * H, torque_duration=duration_substeps * H,
                                    torque_period=period * H)
    steps = 475  # 0.095 s: three windows, the fourth starts at 0.1 s
    truths, _ = _run(_actuator(environment=environment), steps)
    on = [_in_windows(SUBSTEPS * n, start, duration_substeps, period, 4) for n in range(steps + 1)]
    assert np.array_equal(_field(truths, 'external_torque'), np.where(on, 2.0, 0.0))
    assert np.sum(np.diff(np.array(on, dtype=int)) == 1) == 3
    plant, x, expected = SeaPlant(PLANT, H, 1), np.zeros(4), [np.zeros(4)]
    for n in range(steps):
        for j in range(SUBSTEPS):
            pulse = _in_windows(SUBSTEPS * n + j, start, duration_substeps, period, 4)
            x = plant.step(x, 0.0, 2.0 if pulse else 0.0)
        expected.append(x)
    expected = np.array(expected)
    assert np.max(np.abs(_states(truths) - expected)) <= 1e-9 * np.max(np.abs(expected))


MASS_PULSES = EnvironmentConfig(torque_profile='mass_drop', torque_start=0.01,
                                torque_duration=0.02, torque_period=0.05)


def _lever_current(n):
    return 15.0 * math.sin(2.0 * math.pi * 10.0 * n * PERIOD)  # keeps the lever moving [A]


def test_mass_is_dropped_lifted_and_dropped_again():
    steps = 600  # 0.12 s: dropped over [0.01, 0.03) s and [0.06, 0.08) s, again from 0.11 s
    truths, _ = _run(_actuator(environment=MASS_PULSES), steps, _lever_current)
    dropped = [_in_windows(n, 50, 100, 250, 3) for n in range(steps + 1)]
    for truth, on in zip(truths, dropped):
        if on:
            assert truth.external_torque == pytest.approx(
                MGL * math.cos(truth.load_position), rel=1e-12)
        else:
            assert truth.external_torque == 0.0
    assert sum(dropped) == 100 + 100 + 51


def _substeps(plant_parameters, x, current, gravity):
    """One period as the actuator integrates it: exact ZOH per sub-step, gravity held."""
    plant = SeaPlant(plant_parameters, H, 1)
    for _ in range(SUBSTEPS):
        x = plant.step(x, current, MGL * math.cos(x[2]) if gravity else 0.0)
    return x


def test_lift_keeps_the_motion_and_restores_the_bare_lever():
    """Lifted at 0.03 s (sample 150) the output keeps theta_L and omega_L; from then on the
    actuator is a never-dropped one (SeaPlant of the bare plant), until the next drop at
    0.06 s (sample 300) scales omega_L by J_L / (J_L + m L^2) again."""
    truths, _ = _run(_actuator(environment=MASS_PULSES), 310, _lever_current)
    states = _states(truths)
    with_mass = PLANT.replace(JL=PLANT.JL + LEVER_INERTIA)
    scale = np.max(np.abs(states), axis=0)
    # The last dropped period, then the lift: nothing jumps.
    lifted = _substeps(with_mass, states[149], _lever_current(149), gravity=True)
    assert np.all(np.abs(states[150] - lifted) <= 1e-11 * scale)
    assert abs(states[150, 3]) > 0.05 * scale[3]  # it was moving when lifted
    # Lifted: the bare lever's dynamics, and not those with the mass.
    bare = SeaPlant(PLANT, PERIOD, SUBSTEPS)
    for n in range(150, 299):
        assert np.all(np.abs(states[n + 1] - bare.step(states[n], _lever_current(n)))
                      <= 1e-11 * scale), n
    heavy = _substeps(with_mass, states[150], _lever_current(150), gravity=False)
    assert abs(heavy[3] - states[151, 3]) > 1e-3 * scale[3]
    # Dropped again: the plastic impact at sample 300.
    before = bare.step(states[299], _lever_current(299))
    assert np.all(np.abs(states[300, :3] - before[:3]) <= 1e-11 * scale[:3])
    assert states[300, 3] == pytest.approx(before[3] * PLANT.JL / (PLANT.JL + LEVER_INERTIA),
                                           rel=1e-9)
    assert truths[300].external_torque == pytest.approx(MGL * math.cos(states[300, 2]),
                                                        rel=1e-12)


def test_reset_restarts_the_windows():
    actuator = _actuator(FULL, MASS_PULSES, seed=4)
    first = _run(actuator, 400, _lever_current)
    actuator.reset()
    assert actuator.external_torque() == 0.0
    assert _run(actuator, 400, _lever_current) == first


@pytest.mark.parametrize('environment, time, expected', [
    # ramp 0 -> 3 N*m over 0.02 s, on for 0.03 s every 0.05 s from 0.01 s
    *[(dict(torque_profile='ramp', torque_amplitude=3.0, torque_ramp_time=0.02,
            torque_start=0.01, torque_duration=0.03, torque_period=0.05), time, expected)
      for time, expected in ((0.02, 1.5), (0.035, 3.0), (0.045, 0.0), (0.06, 0.0),
                             (0.07, 1.5), (0.09, 0.0), (0.12, 1.5))],
    # sine at 5 Hz from 0.01 s, on for 0.08 s every 0.1 s: at 0.16 s it is a quarter period
    # into its second window (+1.5), where the unwindowed sine is at -1.5 N*m
    *[(dict(torque_profile='sine', torque_amplitude=1.5, torque_frequency_hz=5.0,
            torque_start=0.01, torque_duration=0.08, torque_period=0.1), time, expected)
      for time, expected in ((0.06, 1.5), (0.09, 0.0), (0.16, 1.5),
                             (0.185, 1.5 * math.sin(0.75 * math.pi)), (0.2, 0.0))],
    # chirp 1 -> 11 Hz over 1 s, on for 0.5 s every 2 s: the sweep restarts at 2 s
    *[(dict(torque_profile='chirp', torque_amplitude=1.0, chirp_start_hz=1.0,
            chirp_end_hz=11.0, chirp_duration=1.0, torque_duration=0.5, torque_period=2.0),
       time, expected)
      for time, expected in ((0.1, math.sin(2.0 * math.pi * 0.15)), (0.6, 0.0),
                             (2.1, math.sin(2.0 * math.pi * 0.15)), (2.3, -1.0))],
    # a single pulse: duration without period
    (dict(torque_profile='step', torque_amplitude=2.0, torque_start=0.01,
          torque_duration=0.02), 0.2, 0.0),
])
def test_repeated_profiles_restart_their_own_time(environment, time, expected):
    actuator = _actuator(environment=EnvironmentConfig(**environment))
    for _ in range(round(time / PERIOD)):
        actuator.step(0.0)
    assert actuator.time == pytest.approx(time)
    assert actuator.external_torque() == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize('duration, period, match', [
    (0.0, 0.5, r'environment\.torque_duration = 0 s must be > 0 and < '
               r'environment\.torque_period = 0\.5 s'),
    (0.5, 0.5, r'environment\.torque_duration = 0\.5 s must be > 0 and < '
               r'environment\.torque_period = 0\.5 s'),
    (2.0, 0.5, r'environment\.torque_duration = 2 s must be > 0 and < '
               r'environment\.torque_period = 0\.5 s'),
])
def test_repeating_profile_must_end_before_it_restarts(duration, period, match):
    with pytest.raises(SeaParameterError, match=match):
        EnvironmentConfig(torque_profile='mass_drop', torque_duration=duration,
                          torque_period=period)
    with pytest.raises(SeaParameterError, match=match):
        environment_from_mapping({'environment.torque_duration': duration,
                                  'environment.torque_period': period})
    with pytest.raises(SeaParameterError, match=match):
        EnvironmentConfig().replace(torque_duration=duration, torque_period=period)


def test_single_pulse_and_range_of_the_window_parameters():
    assert EnvironmentConfig(torque_duration=0.3).torque_period == 0.0  # a pulse, no period
    with pytest.raises(SeaParameterError, match=(
            r'environment\.torque_period = -1\.0 is out of range \[0, 1e\+06\] s')):
        EnvironmentConfig(torque_period=-1.0)
    with pytest.raises(SeaParameterError,
                       match=r'environment\.torque_duration = nan must be finite'):
        environment_from_mapping({'environment.torque_duration': math.nan})


HAND = EnvironmentConfig(hand_enabled=True, hand_stiffness=1000.0, hand_damping=200.0,
                         hand_amplitude=0.05, hand_frequency_hz=0.6, hand_start=0.01)


def test_hand_torque_is_the_spring_damper_law_at_every_sample():
    truths, _ = _run(_actuator(environment=HAND), 2000)
    w = 2.0 * math.pi * HAND.hand_frequency_hz
    for truth in truths:
        if truth.time < HAND.hand_start - 1e-12:
            assert truth.external_torque == 0.0
            continue
        phase = w * (truth.time - HAND.hand_start)
        expected = (HAND.hand_stiffness * (HAND.hand_amplitude * math.sin(phase)
                                           - truth.load_position)
                    + HAND.hand_damping * (HAND.hand_amplitude * w * math.cos(phase)
                                           - truth.load_velocity))
        assert truth.external_torque == pytest.approx(expected, abs=1e-9)
    assert max(abs(truth.external_torque) for truth in truths) > 1.0


def test_hand_steady_sinusoid_against_a_held_motor():
    """Motor held: the output is J_L between the spring k and the hand (K_h, B_h), so
    theta_L / theta_h = (K_h + j w B_h) / (-J_L w^2 + j w B_h + K_h + k)."""
    nonideal = NonIdealities(motor_coulomb=1.0,
                             friction_smoothing_velocity=_smoothing_for(1.0, PLANT.Jm))
    truths, _ = _run(_actuator(nonideal, HAND), 5 * 5000)  # 5 s, 3 periods of 0.6 Hz
    w = 2.0 * math.pi * HAND.hand_frequency_hz
    time = _field(truths, 'time')
    last = time >= time[-1] - 2.0 / HAND.hand_frequency_hz  # last two periods
    basis = np.column_stack([np.sin(w * (time[last] - HAND.hand_start)),
                             np.cos(w * (time[last] - HAND.hand_start)),
                             np.ones(np.sum(last))])

    def phasor(values):
        coefficients, *_ = np.linalg.lstsq(basis, values[last], rcond=None)
        return complex(coefficients[0], coefficients[1])

    hand = HAND.hand_stiffness + 1j * w * HAND.hand_damping
    expected = hand / (-PLANT.JL * w ** 2 + 1j * w * HAND.hand_damping + HAND.hand_stiffness
                       + PLANT.k)
    measured = phasor(_field(truths, 'load_position')) / HAND.hand_amplitude
    assert abs(measured - expected) < 0.01 * abs(expected), (measured, expected)
    torque = phasor(_field(truths, 'external_torque')) / HAND.hand_amplitude
    assert abs(torque - hand * (1 - expected)) < 0.01 * abs(hand * (1 - expected))


# -- parameters -------------------------------------------------------------------------------


@pytest.mark.parametrize('name, value, match', [
    ('motor_coulomb', -0.1, r'nonideal\.motor_coulomb = -0.1 is out of range \[0, 100\] N\*m'),
    ('motor_viscous', math.nan, r'nonideal\.motor_viscous = nan must be finite, in \[0, 100\]'),
    ('output_coulomb', -1.0, r'nonideal\.output_coulomb = -1.0 is out of range \[0, 10000\]'),
    ('friction_smoothing_velocity', 0.0,
     r'nonideal\.friction_smoothing_velocity = 0.0 is out of range \(0, 1000\] rad/s'),
    ('torque_noise_std', 'loud', r"nonideal\.torque_noise_std = 'loud' must be a number"),
    ('encoder_resolution', math.inf, r'nonideal\.encoder_resolution = inf must be finite'),
    ('amplifier_current_limit', 0.0,
     r'nonideal\.amplifier_current_limit = 0.0 is out of range \(0, 100000\] A'),
    ('amplifier_bandwidth_hz', -10.0, r'nonideal\.amplifier_bandwidth_hz = -10.0 is out of'),
    ('measurement_delay_steps', 1.5,
     r'nonideal\.measurement_delay_steps = 1.5 must be an integer in \[0, 1000\]'),
    ('measurement_delay_steps', -1, r'nonideal\.measurement_delay_steps = -1 is out of range'),
])
def test_bad_nonideal_values_name_parameter_and_range(name, value, match):
    with pytest.raises(SeaParameterError, match=match):
        nonidealities_from_mapping({f'nonideal.{name}': value})
    with pytest.raises(SeaParameterError, match=match):
        NonIdealities(**{name: value})


@pytest.mark.parametrize('name, value, match', [
    ('torque_profile', 'square', r"environment\.torque_profile = 'square' must be one of "
                                 r"'none', 'step', 'ramp', 'sine', 'chirp', 'mass_drop'"),
    ('torque_profile', 3, r'environment\.torque_profile = 3 must be one of'),
    ('hand_enabled', 1, r'environment\.hand_enabled = 1 must be a bool'),
    ('hand_stiffness', -5.0, r'environment\.hand_stiffness = -5.0 is out of range '
                             r'\[0, 1e\+06\] N\*m/rad'),
    ('drop_mass', math.nan, r'environment\.drop_mass = nan must be finite, in \[0, 1000\] kg'),
    ('chirp_duration', 0.0, r'environment\.chirp_duration = 0.0 is out of range \(0, 1e\+06\] s'),
    ('torque_amplitude', True, r'environment\.torque_amplitude = True must be a number'),
    ('gravity', -9.81, r'environment\.gravity = -9.81 is out of range \[0, 100\] m/s\^2'),
])
def test_bad_environment_values_name_parameter_and_range(name, value, match):
    with pytest.raises(SeaParameterError, match=match):
        environment_from_mapping({f'environment.{name}': value})
    with pytest.raises(SeaParameterError, match=match):
        EnvironmentConfig(**{name: value})


def test_mappings_take_their_group_only():
    values = {'plant.Jm': 0.0002, 'nonideal.motor_coulomb': 0.05, 'environment.hand_enabled': True,
              'sim.nonideal.torque_bias': 0.2, 'nonideal.measurement_delay_steps': 2.0}
    nonideal = nonidealities_from_mapping(values)
    assert nonideal == NonIdealities(motor_coulomb=0.05, measurement_delay_steps=2)
    assert type(nonideal.measurement_delay_steps) is int
    assert environment_from_mapping(values) == EnvironmentConfig(hand_enabled=True)
    assert nonidealities_from_mapping(values, 'sim.nonideal').torque_bias == 0.2
    with pytest.raises(SeaParameterError, match=r'sim\.nonideal\.torque_bias = -2000'):
        nonidealities_from_mapping({'sim.nonideal.torque_bias': -2000}, 'sim.nonideal')
    with pytest.raises(SeaParameterError,
                       match=r'unknown parameter\(s\) nonideal\.motor_colomb; known: '):
        nonidealities_from_mapping({'nonideal.motor_colomb': 0.1})


@pytest.mark.parametrize('table, config', [(ACTUATOR_TABLE, NonIdealities),
                                           (ENVIRONMENT_TABLE, EnvironmentConfig)])
def test_tables_are_complete_and_documented(table, config):
    assert [spec.name for spec in table] == list(config.__dataclass_fields__)
    defaults = config()
    for spec in table:
        assert isinstance(spec, ParameterSpec)
        assert spec.unit and spec.description and spec.read_only
        assert spec.validate(spec.default) == spec.default == getattr(defaults, spec.name)
        if spec.type in (float, int):
            assert math.isfinite(spec.low) and math.isfinite(spec.high)


def test_defaults_are_off():
    ideal = NonIdealities()
    for name in ('motor_coulomb', 'motor_stribeck', 'motor_viscous', 'output_coulomb',
                 'output_viscous', 'torque_noise_std', 'torque_bias', 'torque_quantization',
                 'encoder_resolution', 'amplifier_bandwidth_hz', 'measurement_delay_steps'):
        assert getattr(ideal, name) == 0
    assert ideal.amplifier_current_limit == 1e5
    environment = EnvironmentConfig()
    assert environment.torque_profile == 'none' and not environment.hand_enabled
    profile = ENVIRONMENT_TABLE[0]
    assert isinstance(profile, ChoiceSpec) and profile.choices == TORQUE_PROFILES
    assert profile.range_text().startswith("one of 'none', 'step'")


def test_wrong_configuration_types_are_refused():
    with pytest.raises(SeaParameterError, match=r'nonideal = .* must be NonIdealities'):
        SimulatedActuator(PLANT, PERIOD, SUBSTEPS, nonideal={'motor_coulomb': 0.1})
    with pytest.raises(ValueError, match=r'substeps = 0 must be an integer >= 1'):
        SimulatedActuator(PLANT, PERIOD, 0)
    with pytest.raises(ValueError, match=r'seed = -1 must be an integer >= 0'):
        SimulatedActuator(PLANT, PERIOD, seed=-1)


@pytest.mark.process
def test_sea_core_actuator_imports_no_ros():
    code = ('import sys, sea_core.actuator; '
            'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "sea_msgs", '
            '"std_msgs", "builtin_interfaces")]; '
            'sys.exit(", ".join(bad) or None)')
    subprocess.run([sys.executable, '-c', code], check=True, env=dict(os.environ))
