"""ActuatorBank (N SEAs in numpy) against N SimulatedActuators with the same seeds.

Every measurement and ground-truth field, every step, to RTOL relative with a floor of RTOL
times the peak magnitude of that signal on that joint (for values through 0).
"""

import array
import math

import numpy as np
import pytest

from sea_core.actuator import EnvironmentConfig, NonIdealities, SimulatedActuator
from sea_core.actuator_bank import ActuatorBank, joint_seeds
from sea_core.params import PlantParameters, SeaParameterError

PERIOD = 2e-4  # [s]
SUBSTEPS = 10
STEPS = 2000
RTOL = 1e-12
MEASURED = ('position', 'velocity', 'spring_torque')
TRUE = ('motor_position', 'motor_velocity', 'load_position', 'load_velocity', 'spring_torque',
        'external_torque', 'motor_friction_torque', 'output_friction_torque',
        'applied_current')


def _log_uniform(rng, low, high):
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


def _maybe(rng, value, chance=0.5):
    return value if rng.random() < chance else 0.0


def _random_joint(rng):
    """A plant, non-idealities and environment SimulatedActuator accepts (redrawn if not)."""
    while True:
        base = PlantParameters()
        plant = base.replace(**{name: getattr(base, name) * _log_uniform(rng, 0.3, 3.0)
                                for name in ('Jm', 'bm', 'JL', 'k', 'kt', 'N')})
        nonideal = NonIdealities(
            motor_coulomb=_maybe(rng, rng.uniform(0.0, 0.05)),
            motor_stribeck=_maybe(rng, rng.uniform(0.0, 0.03)),
            motor_stribeck_velocity=_log_uniform(rng, 0.1, 10.0),
            motor_viscous=_maybe(rng, rng.uniform(0.0, 0.01)),
            output_coulomb=_maybe(rng, rng.uniform(0.0, 2.0)),
            output_viscous=_maybe(rng, rng.uniform(0.0, 1.0)),
            torque_noise_std=_maybe(rng, rng.uniform(0.0, 0.1)),
            torque_bias=_maybe(rng, rng.uniform(-0.5, 0.5)),
            torque_quantization=_maybe(rng, rng.uniform(0.0, 0.01)),
            torque_hysteresis=_maybe(rng, rng.uniform(0.0, 0.5)),
            encoder_resolution=_maybe(rng, rng.uniform(0.0, 1e-4)),
            amplifier_current_limit=_log_uniform(rng, 2.0, 100.0),
            amplifier_bandwidth_hz=_maybe(rng, rng.uniform(500.0, 5000.0)),
            measurement_delay_steps=int(rng.integers(0, 4)))
        profile = str(rng.choice(['none', 'step', 'ramp', 'sine', 'chirp', 'mass_drop']))
        # Windows: none, one of a given length, or repeating (several edges within STEPS).
        duration, period = [(0.0, 0.0), (rng.uniform(0.01, 0.2), 0.0),
                            (rng.uniform(0.01, 0.05), rng.uniform(0.06, 0.12))][
                                int(rng.integers(0, 3))]
        environment = EnvironmentConfig(
            torque_profile=profile, torque_amplitude=rng.uniform(-5.0, 5.0),
            torque_start=_maybe(rng, rng.uniform(0.0, 0.2)),
            torque_duration=duration, torque_period=period,
            drop_mass=rng.uniform(0.1, 3.0), drop_arm_length=rng.uniform(0.05, 0.4),
            torque_ramp_time=_maybe(rng, rng.uniform(0.05, 0.3), 0.8),
            torque_frequency_hz=rng.uniform(0.5, 20.0), chirp_start_hz=rng.uniform(0.1, 2.0),
            chirp_end_hz=rng.uniform(5.0, 50.0), chirp_duration=rng.uniform(0.1, 0.5),
            hand_enabled=bool(rng.random() < 0.4), hand_stiffness=rng.uniform(10.0, 1000.0),
            hand_damping=rng.uniform(0.1, 10.0), hand_amplitude=rng.uniform(0.0, 0.3),
            hand_frequency_hz=rng.uniform(0.2, 5.0), hand_start=_maybe(rng, 0.1))
        try:
            SimulatedActuator(plant, PERIOD, SUBSTEPS, nonideal, environment)
        except SeaParameterError:
            continue
        return plant, nonideal, environment


def _compare(name, got, want, peak):
    error = np.abs(got - want)
    bad = np.flatnonzero(error > RTOL * np.abs(want) + RTOL * peak)
    assert bad.size == 0, (f'{name} differs at joint {bad[0]}: bank {got[bad[0]]!r}, '
                           f'single {want[bad[0]]!r}')


def _run(seed, n, vectorized=None):
    rng = np.random.default_rng(seed)
    joints = [_random_joint(rng) for _ in range(n)]
    plants, nonideals, environments = zip(*joints)
    seeds = [int(s) for s in rng.integers(0, 1000, n)]
    bank = ActuatorBank(plants, PERIOD, SUBSTEPS, nonideals, environments, seeds,
                        vectorized=vectorized)
    singles = [SimulatedActuator(p, PERIOD, SUBSTEPS, ni, env, s)
               for (p, ni, env), s in zip(joints, seeds)]
    t = np.arange(STEPS) * PERIOD
    commands = np.stack([3.0 * np.sin(2 * np.pi * rng.uniform(1, 30) * t + rng.uniform(0, 6))
                         + rng.normal(0.0, 1.0, STEPS) for _ in range(n)], axis=1)
    commands[rng.random((STEPS, n)) < 0.01] *= 100.0      # past the amplifier's limit
    # Keyed 'measured.<field>' and 'true.<field>' (both have a spring_torque).
    keys = [f'measured.{name}' for name in MEASURED] + [f'true.{name}' for name in TRUE]
    got = {key: np.empty((STEPS + 1, n)) for key in keys}
    want = {key: np.empty((STEPS + 1, n)) for key in keys}
    for step in range(STEPS + 1):
        if step:
            bank.step(commands[step - 1])
            for j, single in enumerate(singles):
                single.step(commands[step - 1, j])
        measured, truth = bank.measurement(), bank.ground_truth()
        assert measured.time == truth.time == singles[0].time
        for name in MEASURED:
            got[f'measured.{name}'][step] = getattr(measured, name)
        for name in TRUE:
            got[f'true.{name}'][step] = getattr(truth, name)
        for j, single in enumerate(singles):
            m, g = single.measurement(), single.ground_truth()
            for name in MEASURED:
                want[f'measured.{name}'][step, j] = getattr(m, name)
            for name in TRUE:
                want[f'true.{name}'][step, j] = getattr(g, name)
    return bank, singles, got, want


@pytest.mark.parametrize('seed, n, vectorized', [(0, 6, None), (1, 6, None), (2, 1, True),
                                                 (3, 8, None), (4, 1, None)])
def test_bank_equals_simulated_actuators(seed, n, vectorized):
    _, _, got, want = _run(seed, n, vectorized)
    assert len(got) == len(MEASURED) + len(TRUE)
    for key in got:
        peak = np.max(np.abs(want[key]), axis=0)
        for step in range(STEPS + 1):
            _compare(f'{key} at step {step}', got[key][step], want[key][step], peak)


def test_ideal_bank_steps_a_period_at_once_as_the_simulated_actuators_do():
    """No friction, amplifier or environment: the bank takes a period's sub-steps as one
    map (Ad^S, sum of Ad^j Bd); the single actuators sub-step. Equal to rounding: 1e-12 of
    each signal's peak over 2000 steps of a plant whose load drifts freely (bL = 0)."""
    plants = [PlantParameters(), PlantParameters(k=2.0e4, N=160.0, kt=0.1)]
    bank = ActuatorBank(plants, PERIOD, SUBSTEPS)
    assert not bank._nonlinear
    singles = [SimulatedActuator(p, PERIOD, SUBSTEPS) for p in plants]
    bank_values, single_values = [], []
    for step in range(2000):
        command = np.array([math.sin(step * 0.01), 2.0 * math.cos(step * 0.02)])
        bank.step(command)
        measured = bank.measurement()
        bank_values.append(np.concatenate((bank.state, [measured.spring_torque,
                                                        measured.position])))
        for j, single in enumerate(singles):
            single.step(command[j])
            single_values.append(single._x + (single.measurement().spring_torque,
                                              single.measurement().position))
    bank_values = np.array(bank_values)                            # (step, signal, joint)
    single_values = np.array(single_values).reshape(2000, 2, 6).transpose(0, 2, 1)
    peak = np.abs(single_values).max(axis=0)
    assert np.all(np.abs(bank_values - single_values) <= 1e-12 * peak)
    assert np.abs(single_values[-1]).min() > 0.0          # every signal moved


def test_a_common_delay_and_no_environment_read_as_the_single_actuators():
    """Every joint delayed alike (the sensors read one slot of the ring), no profile, hand
    or mass, viscous friction only: the bank's shortcuts give the single actuators' values
    (to rounding: the viscous plant is linear, so the bank steps a period at once)."""
    plants = [PlantParameters(), PlantParameters(k=2.0e4, N=160.0, kt=0.1),
              PlantParameters(Jm=1.0e-5, k=200.0, N=50.0, kt=0.02)]
    nonideal = NonIdealities(measurement_delay_steps=2, motor_viscous=0.004,
                             output_viscous=0.3)
    bank = ActuatorBank(plants, PERIOD, SUBSTEPS, [nonideal] * 3)
    assert bank._common_delay == 2 and not bank._environment
    singles = [SimulatedActuator(p, PERIOD, SUBSTEPS, nonideal) for p in plants]
    kept, got, want = [], [], []
    for step in range(400):
        command = np.array([math.sin(step * 0.01), 2.0 * math.cos(step * 0.02), 0.5])
        bank.step(command)
        measured, truth = bank.measurement(), bank.ground_truth()
        kept.append((measured, measured.position.copy()))
        got.append([getattr(measured, name) for name in MEASURED]
                   + [getattr(truth, name) for name in TRUE])
        for j, single in enumerate(singles):
            single.step(command[j])
            m, g = single.measurement(), single.ground_truth()
            want.append([getattr(m, name) for name in MEASURED]
                        + [getattr(g, name) for name in TRUE])
    # (step, signal, joint); within 1e-12 of each signal's peak (a spring torque is the
    # small difference k (theta_m / N - theta_L) of two large angles).
    got = np.array(got)
    want = np.array(want).reshape(400, 3, -1).transpose(0, 2, 1)
    assert np.all(np.abs(got - want) <= RTOL * np.abs(want).max(axis=0))
    # A measurement is not a view of the ring: later steps leave it as it was.
    for measured, position in kept:
        np.testing.assert_array_equal(measured.position, position)


def _pair(plant, nonideal, environment, steps, commands, seed=3):
    """(bank, single) of one joint stepped with ``commands(step)``; yields after each step.
    The bank runs its arrays (vectorized): one joint would step a SimulatedActuator."""
    bank = ActuatorBank([plant], PERIOD, SUBSTEPS, [nonideal], [environment], [seed],
                        vectorized=True)
    single = SimulatedActuator(plant, PERIOD, SUBSTEPS, nonideal, environment, seed)
    for step in range(steps + 1):
        if step:
            bank.step([commands(step)])
            single.step(commands(step))
        yield bank, single


@pytest.mark.parametrize('profile, changes, edges', [
    ('mass_drop', {'torque_start': 0.01, 'torque_duration': 0.05, 'torque_period': 0.08}, 7),
    ('mass_drop', {}, 0),                       # dropped at t = 0 (reset takes the edge)
    ('step', {'torque_duration': 0.1}, 1),
    ('sine', {'torque_duration': 0.07, 'torque_period': 0.1, 'torque_start': 0.013}, 5),
    ('chirp', {'torque_duration': 0.06, 'torque_period': 0.075, 'chirp_duration': 0.06}, 7)])
def test_windows_and_dropped_mass_follow_the_single_actuator(profile, changes, edges):
    """Each edge at the sub-step the single actuator takes it: the external torque switches,
    a dropped mass changes the dynamics (and omega_L at landing), all to rounding."""
    env = EnvironmentConfig(torque_profile=profile, torque_amplitude=2.0, drop_mass=1.8,
                            drop_arm_length=0.25, **changes)
    nonideal = NonIdealities(motor_coulomb=0.02, torque_hysteresis=0.1)
    external, truth, measured = [], [], []
    for bank, single in _pair(PlantParameters(), nonideal, env, 1500,
                              lambda step: 0.5 * math.sin(step * 0.01)):
        external.append((bank.ground_truth().external_torque[0],
                         single.ground_truth().external_torque))
        truth.append((bank.state[:, 0], np.array(single._x)))
        measured.append((bank.measurement().spring_torque[0],
                         single.measurement().spring_torque))
    got, want = np.array(external).T
    switches = np.flatnonzero(np.diff(want != 0.0))
    if edges:
        assert switches.size >= edges, switches
    else:
        assert np.all(want != 0.0)                     # on from t = 0
    assert np.array_equal(got != 0.0, want != 0.0)     # every edge at the same step
    peak = np.max(np.abs(want))
    assert np.all(np.abs(got - want) <= 1e-12 * (np.abs(want) + peak))
    for b, s in truth:
        assert np.all(np.abs(b - s) <= 1e-10 * (np.abs(s) + 1e-6)), (b, s)
    got, want = np.array(measured).T
    assert np.all(np.abs(got - want) <= 1e-10 * (np.abs(want) + 1.0))


def test_hysteresis_band_is_the_single_actuators():
    """A slow torque sweep through the play band: the readings equal the single's (to the
    rounding of the linear plant's period map; the play operator adds none) and lag the true
    torque by up to b/2."""
    nonideal = NonIdealities(torque_hysteresis=0.4, torque_bias=0.1)
    lags = []
    for bank, single in _pair(PlantParameters(), nonideal, EnvironmentConfig(), 2000,
                              lambda step: 2.0 * math.sin(step * 0.005)):
        assert bank.measurement().spring_torque[0] == pytest.approx(
            single.measurement().spring_torque, rel=RTOL, abs=1e-12)
        lags.append(single.measurement().spring_torque - 0.1
                    - single.ground_truth().spring_torque)
    assert 0.19 < max(np.abs(lags)) <= 0.2 + 1e-12


def test_one_joint_is_its_simulated_actuator_bit_for_bit():
    """N = 1 (by default): every sample exactly the single actuator's, so a one-joint
    simulator gives the samples it gave before there were banks."""
    nonideal = NonIdealities(motor_coulomb=0.0535, torque_noise_std=0.02,
                             encoder_resolution=4.79e-5)
    env = EnvironmentConfig(hand_enabled=True, hand_frequency_hz=0.15, hand_amplitude=0.33)
    bank = ActuatorBank([PlantParameters()], PERIOD, SUBSTEPS, [nonideal], [env], [9])
    single = SimulatedActuator(PlantParameters(), PERIOD, SUBSTEPS, nonideal, env, 9)
    # Every form of one command the bank takes without numpy, and some it converts.
    forms = (lambda c: [c], lambda c: c, lambda c: (c,), lambda c: np.array([c]),
             lambda c: array.array('d', (c,)), np.float64, lambda c: [np.float64(c)],
             lambda c: np.array([[c, 0.0]])[:, 0], lambda c: [str(c)])
    for step in range(300):
        command = 2.0 * math.sin(step * 0.03)
        bank.step(forms[step % len(forms)](command))
        single.step(command)
        m, g = single.measurement(), single.ground_truth()
        assert tuple(bank.measurement()) == (m.time, m.position, m.velocity, m.spring_torque)
        truth = bank.ground_truth()
        assert all(getattr(truth, name)[0] == getattr(g, name) for name in TRUE)
    assert bank.step_index == single.step_index == 300
    assert np.array_equal(bank.state[:, 0], single._x)
    bank.reset()
    assert bank.step_index == 0 and bank.time == 0.0


def test_joint_seeds_are_independent_and_reproducible():
    assert joint_seeds(7, 1) == [7]                  # one joint: the node's seed itself
    seeds = joint_seeds(7, 5)
    assert seeds == joint_seeds(7, 5) and len(set(seeds)) == 5
    assert seeds != joint_seeds(8, 5)
    noise = NonIdealities(torque_noise_std=1.0)
    bank = ActuatorBank([PlantParameters()] * 5, PERIOD, SUBSTEPS, [noise] * 5, seeds=seeds)
    samples = []
    for _ in range(400):
        bank.step(np.zeros(5))
        samples.append(bank.measurement().spring_torque)
    correlation = np.corrcoef(np.array(samples).T)
    assert np.max(np.abs(correlation - np.eye(5))) < 0.2


def test_bad_input_is_refused_in_one_line():
    with pytest.raises(SeaParameterError, match='seeds has 1 entries for 2 joints'):
        ActuatorBank([PlantParameters()] * 2, PERIOD, SUBSTEPS, seeds=[0])
    with pytest.raises(SeaParameterError, match='at least one joint'):
        ActuatorBank([], PERIOD, SUBSTEPS)
    with pytest.raises(SeaParameterError, match=r'joint 1: nonideal = None must be'):
        ActuatorBank([PlantParameters()] * 2, PERIOD, SUBSTEPS, nonideals=[NonIdealities(), None])
    with pytest.raises(ValueError, match='vectorized = False steps one SimulatedActuator'):
        ActuatorBank([PlantParameters()] * 2, PERIOD, SUBSTEPS, vectorized=False)
    bank = ActuatorBank([PlantParameters()] * 3, PERIOD, SUBSTEPS)
    with pytest.raises(ValueError, match=r'current_commands has shape \(2,\); expected one '
                       r'value per joint, shape \(3,\)'):
        bank.step([0.0, 1.0])
    assert bank.step_index == 0


@pytest.mark.parametrize('vectorized', [False, True])
@pytest.mark.parametrize('command, message', [
    ((0.0, 1.0), r'current_commands has shape \(2,\); expected one value per joint, shape '
                 r'\(1,\)'),
    ([], r'current_commands has shape \(0,\)'),
    (np.zeros((1, 1)), r'current_commands has shape \(1, 1\)'),
    (['x'], r"current_commands = \['x'\] must be numbers, one per joint \(1\)"),
    (None, r'current_commands has shape \(\)'),
], ids=['two', 'none', '2-d', 'text', 'None'])
def test_one_joint_refuses_what_several_do(vectorized, command, message):
    """The single actuator's lane (floats, no numpy) refuses with the bank's own errors."""
    bank = ActuatorBank([PlantParameters()], PERIOD, SUBSTEPS, vectorized=vectorized)
    with pytest.raises(ValueError, match=message):
        bank.step(command)
    assert bank.step_index == 0


@pytest.mark.parametrize('vectorized', [False, True])
@pytest.mark.parametrize('command', [math.nan, [math.inf], np.array([-math.inf]), [1.0e3]],
                         ids=['nan', 'inf', 'ndarray -inf', 'beyond the limit'])
def test_one_joint_amplifier_trips_and_saturates_as_the_single_actuator(vectorized, command):
    """Not finite: zero current for the step; beyond the limit: the limit. Both lanes of one
    joint as SimulatedActuator itself, bit for bit (the ideal, linear case)."""
    nonideal = NonIdealities(amplifier_current_limit=5.0)
    bank = ActuatorBank([PlantParameters()], PERIOD, SUBSTEPS, [nonideal],
                        vectorized=vectorized)
    single = SimulatedActuator(PlantParameters(), PERIOD, SUBSTEPS, nonideal)
    if vectorized and np.ndim(command) == 0:
        command = [command]              # (the arrays take no float: their shape is (1,))
    for k in range(12):
        bank.step(command if k % 3 == 1 else [0.5 * k])
        single.step(np.ravel(command)[0] if k % 3 == 1 else 0.5 * k)
        applied = bank.ground_truth().applied_current
        assert applied[0] == single.ground_truth().applied_current, k
        assert np.allclose(bank.state[:, 0], single.state, rtol=1e-12, atol=0.0), k
        if k % 3 == 1:
            assert applied[0] == (5.0 if np.isfinite(command).all() else 0.0), k


def test_several_joints_trip_and_saturate_each_on_their_own():
    """A NaN, an inf and a command beyond the limit, each at its joint only: zero, zero and
    the limit there, the command elsewhere; the same as each joint's SimulatedActuator."""
    limits = (5.0, 5.0, 5.0, 30.0)
    nonideals = [NonIdealities(amplifier_current_limit=limit) for limit in limits]
    bank = ActuatorBank([PlantParameters()] * 4, PERIOD, SUBSTEPS, nonideals)
    singles = [SimulatedActuator(PlantParameters(), PERIOD, SUBSTEPS, ni) for ni in nonideals]
    for k in range(10):
        command = [math.nan, math.inf, -1.0e6, 2.0] if k % 2 else [1.0, -1.0, 2.0, 3.0]
        bank.step(command)
        for single, value in zip(singles, command):
            single.step(value)
        applied = bank.ground_truth().applied_current
        assert list(applied) == [s.ground_truth().applied_current for s in singles], k
        assert np.allclose(bank.state, np.array([s.state for s in singles]).T, rtol=1e-9,
                           atol=1e-15), k
    assert list(applied) == [0.0, 0.0, -5.0, 2.0]
