"""The simulated hardware of the paper's single-axis testbed (Fig. 2), sensors and all.

:class:`SimulatedActuator` is one joint of what ``sea_plant_sim_node`` runs (several:
:class:`~sea_core.actuator_bank.ActuatorBank`, which steps one joint as its
SimulatedActuator): the SEA of eqs. (1)-(2)
integrated exactly (zero-order hold, :class:`~sea_core.plant.SeaPlant`) with the
non-idealities the paper's model leaves out (:class:`NonIdealities`, all off by default),
and the environment its experiments put at the output (:class:`EnvironmentConfig`: torque
profiles, Fig. 7's dropped mass, Fig. 8/9's hand). One :meth:`~SimulatedActuator.step` per
control period holds the current command; :meth:`~SimulatedActuator.measurement` is what
the encoder and the torque sensor report, :meth:`~SimulatedActuator.ground_truth` what
really happened. :class:`ActuatorCoefficients` holds what a step computes with, shared with
the bank.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .params import ChoiceSpec, ParameterSpec, PlantParameters, SeaParameterError, TableConfig
from .plant import SeaPlant

__all__ = [
    'ACTUATOR_TABLE',
    'ENVIRONMENT_TABLE',
    'TORQUE_PROFILES',
    'NonIdealities',
    'EnvironmentConfig',
    'nonidealities_from_mapping',
    'environment_from_mapping',
    'Measurement',
    'GroundTruth',
    'ActuatorCoefficients',
    'actuator_coefficients',
    'SimulatedActuator',
]


#: Smoothing velocity of the friction sign [rad/s]. Friction is explicit (evaluated at the
#: start of a sub-step, held over it), so its slope at standstill, (Fc + Fs)/v_s, must not stop
#: and reverse the shaft within one sub-step h: (Fc + Fs) h / (J v_s) <= 1, or it chatters.
#: At the paper's 5 kHz with 10 sub-steps (h = 20 us) 0.02 rad/s allows Fc + Fs up to
#: Jm v_s / h = 0.13 N*m on the motor (15.6 N*m at the output, more than the friction behind
#: Figs. 6-7's steady-state errors) and 150 N*m at the output bearing, while creep below
#: 0.02 rad/s at the motor (1.7e-4 rad/s at the output) stays invisible. SimulatedActuator
#: checks the bound and names the smallest v_s that passes.
DEFAULT_SMOOTHING_VELOCITY = 0.02

#: Non-idealities of the simulated actuator, as ``nonideal.<name>``; every default is "off".
ACTUATOR_TABLE: tuple[ParameterSpec, ...] = (
    ParameterSpec('motor_coulomb', float, default=0.0, unit='N*m', low=0.0, high=100.0,
                  read_only=True, description='Coulomb friction Fc on the motor shaft (motor '
                  'side of the gear)'),
    ParameterSpec('motor_stribeck', float, default=0.0, unit='N*m', low=0.0, high=100.0,
                  read_only=True, description='Stribeck breakaway excess Fs on the motor shaft '
                  '(breakaway = Fc + Fs)'),
    ParameterSpec('motor_stribeck_velocity', float, default=1.0, unit='rad/s', low=0.0, high=1.0e4,
                  read_only=True, description='Stribeck velocity v_st of the motor friction, '
                  'motor side', low_open=True),
    ParameterSpec('motor_viscous', float, default=0.0, unit='N*m*s/rad', low=0.0, high=100.0,
                  read_only=True, description='viscous friction Fv on the motor shaft, on top '
                  'of plant.bm'),
    ParameterSpec('output_coulomb', float, default=0.0, unit='N*m', low=0.0, high=1.0e4,
                  read_only=True, description='Coulomb friction at the output bearing (outside '
                  'the spring torque sensor)'),
    ParameterSpec('output_viscous', float, default=0.0, unit='N*m*s/rad', low=0.0, high=1.0e4,
                  read_only=True, description='viscous friction at the output bearing, on top '
                  'of plant.bL'),
    ParameterSpec('friction_smoothing_velocity', float, default=DEFAULT_SMOOTHING_VELOCITY,
                  unit='rad/s', low=0.0, high=1.0e3, read_only=True,
                  description='v_s of the smooth friction sign tanh(w/v_s), at each shaft; (Fc '
                  '+ Fs) h / (J v_s) must stay <= 1', low_open=True),
    ParameterSpec('torque_noise_std', float, default=0.0, unit='N*m', low=0.0, high=1.0e3,
                  read_only=True, description='standard deviation of the Gaussian noise on the '
                  'spring torque sensor'),
    ParameterSpec('torque_bias', float, default=0.0, unit='N*m', low=-1.0e3, high=1.0e3,
                  read_only=True, description='bias of the spring torque sensor'),
    ParameterSpec('torque_quantization', float, default=0.0, unit='N*m', low=0.0, high=1.0e3,
                  read_only=True, description='quantization step of the spring torque sensor '
                  '(0: none)'),
    ParameterSpec('torque_hysteresis', float, default=0.0, unit='N*m', low=0.0, high=1.0e3,
                  read_only=True, description='width b of the spring torque sensor\'s '
                  'hysteresis band (play): the reading moves only once the true torque is b/2 '
                  'away from it (0: none)'),
    ParameterSpec('encoder_resolution', float, default=0.0, unit='rad', low=0.0, high=1.0,
                  read_only=True, description='quantization step of the output encoder (0: none)'),
    ParameterSpec('amplifier_current_limit', float, default=1.0e5, unit='A', low=0.0, high=1.0e5,
                  read_only=True, description='largest current magnitude the amplifier applies',
                  low_open=True),
    ParameterSpec('amplifier_bandwidth_hz', float, default=0.0, unit='Hz', low=0.0, high=1.0e6,
                  read_only=True, description='first-order bandwidth of the current loop (0: '
                  'applied current = command)'),
    ParameterSpec('measurement_delay_steps', int, default=0, unit='-', low=0, high=1000,
                  read_only=True, description='sensors report the values of this many periods '
                  'ago'),
)

#: Values of ``environment.torque_profile``.
TORQUE_PROFILES = ('none', 'step', 'ramp', 'sine', 'chirp', 'mass_drop')

#: Environment at the output, as ``environment.<name>``; by default nothing is applied.
ENVIRONMENT_TABLE: tuple[ParameterSpec, ...] = (
    ChoiceSpec('torque_profile', str, default='none', unit='-', read_only=True,
               description='external torque profile at the output', choices=TORQUE_PROFILES),
    ParameterSpec('torque_amplitude', float, default=0.0, unit='N*m', low=-1.0e4, high=1.0e4,
                  read_only=True, description='amplitude of the step, ramp, sine and chirp '
                  'profiles (positive along theta_L)'),
    ParameterSpec('torque_start', float, default=0.0, unit='s', low=0.0, high=1.0e6,
                  read_only=True, description='time the profile starts (the mass drops); the '
                  'first start if torque_period > 0'),
    ParameterSpec('torque_duration', float, default=0.0, unit='s', low=0.0, high=1.0e6,
                  read_only=True, description='the profile is removed (the mass lifted) this '
                  'long after each start (0: never)'),
    ParameterSpec('torque_period', float, default=0.0, unit='s', low=0.0, high=1.0e6,
                  read_only=True, description='the profile starts again (the mass drops again) '
                  'every torque_period from torque_start (0: once); needs 0 < torque_duration < '
                  'torque_period'),
    ParameterSpec('torque_ramp_time', float, default=1.0, unit='s', low=0.0, high=1.0e6,
                  read_only=True, description='ramp: time from 0 to the amplitude (0: a step)'),
    ParameterSpec('torque_frequency_hz', float, default=1.0, unit='Hz', low=0.0, high=1.0e5,
                  read_only=True, description='sine: frequency'),
    ParameterSpec('chirp_start_hz', float, default=0.1, unit='Hz', low=0.0, high=1.0e5,
                  read_only=True, description='chirp: frequency at torque_start (linear sweep)'),
    ParameterSpec('chirp_end_hz', float, default=10.0, unit='Hz', low=0.0, high=1.0e5,
                  read_only=True, description='chirp: frequency at torque_start + chirp_duration'),
    ParameterSpec('chirp_duration', float, default=10.0, unit='s', low=0.0, high=1.0e6,
                  read_only=True, description='chirp: sweep length; the torque is 0 after it',
                  low_open=True),
    ParameterSpec('drop_mass', float, default=1.8, unit='kg', low=0.0, high=1000.0, read_only=True,
                  description='mass_drop: mass dropped on the lever (Fig. 7: 1.8 kg)'),
    ParameterSpec('drop_arm_length', float, default=0.25, unit='m', low=0.0, high=100.0,
                  read_only=True, description='mass_drop: lever arm, horizontal at theta_L = 0 '
                  '(Fig. 7: 0.25 m)'),
    ParameterSpec('gravity', float, default=9.81, unit='m/s^2', low=0.0, high=100.0,
                  read_only=True, description='mass_drop: gravitational acceleration'),
    ParameterSpec('hand_enabled', bool, default=False, unit='-', read_only=True,
                  description='a hand (spring-damper) pulls the output along a sinusoid (Figs. '
                  '8-9)'),
    ParameterSpec('hand_stiffness', float, default=1000.0, unit='N*m/rad', low=0.0, high=1.0e6,
                  read_only=True, description='hand: stiffness K_h between the trajectory and '
                  'the output'),
    ParameterSpec('hand_damping', float, default=10.0, unit='N*m*s/rad', low=0.0, high=1.0e4,
                  read_only=True, description='hand: damping B_h between the trajectory and the '
                  'output'),
    ParameterSpec('hand_amplitude', float, default=0.3, unit='rad', low=0.0, high=10.0,
                  read_only=True, description='hand: amplitude of the trajectory theta_h (Fig. '
                  '9: +-30 N*m at Kpi = 100 N*m/rad)'),
    ParameterSpec('hand_frequency_hz', float, default=0.6, unit='Hz', low=0.0, high=100.0,
                  read_only=True, description='hand: frequency of the trajectory (Fig. 8: about '
                  '0.6 Hz)'),
    ParameterSpec('hand_start', float, default=0.0, unit='s', low=0.0, high=1.0e6, read_only=True,
                  description='hand: time it grips the output and starts moving (no torque '
                  'before)'),
)


class NonIdealities(TableConfig, table=ACTUATOR_TABLE, prefix='nonideal.'):
    """Non-idealities of the simulated actuator (:data:`ACTUATOR_TABLE`); defaults are off.

    The fields, their defaults and ranges are the rows of :data:`ACTUATOR_TABLE`.

    Attributes
    ----------
    motor_coulomb : float >= 0
        Coulomb friction Fc on the motor shaft [N*m].
    motor_stribeck : float >= 0
        Stribeck excess Fs on the motor shaft [N*m]; breakaway torque Fc + Fs.
    motor_stribeck_velocity : float > 0
        Stribeck velocity v_st, motor side [rad/s].
    motor_viscous : float >= 0
        Viscous friction on the motor shaft on top of b_m [N*m*s/rad].
    output_coulomb : float >= 0
        Coulomb friction at the output bearing [N*m].
    output_viscous : float >= 0
        Viscous friction at the output bearing on top of b_L [N*m*s/rad].
    friction_smoothing_velocity : float > 0
        v_s of the friction sign tanh(w/v_s) [rad/s].
    torque_noise_std : float >= 0
        Noise standard deviation of the spring torque sensor [N*m].
    torque_bias : float
        Bias of the spring torque sensor [N*m].
    torque_quantization : float >= 0
        Quantization step of the spring torque sensor [N*m], 0 for none.
    torque_hysteresis : float >= 0
        Width b of the torque sensor's hysteresis band [N*m], 0 for none; see Notes.
    encoder_resolution : float >= 0
        Quantization step of the output encoder [rad], 0 for none.
    amplifier_current_limit : float > 0
        Largest applied current magnitude [A].
    amplifier_bandwidth_hz : float >= 0
        First-order current-loop bandwidth [Hz], 0 for an ideal amplifier.
    measurement_delay_steps : int >= 0
        Sensor delay [periods].

    Notes
    -----
    The parameters are ``nonideal.<name>``; ``NonIdealities()`` is the ideal profile.

    - motor-side friction on the motor shaft, before the gear [N*m at the motor]:
      ``tau_fm = -(Fc + Fs exp(-(w/v_st)^2)) tanh(w/v_s) - Fv w``;
    - output-side friction at the output bearing: ``tau_fL = -Fc_L tanh(w_L/v_s) - Fv_L w_L``.
      It acts on the load, outside the spring, so the spring-torque sensor does not see it
      directly (Fig. 9's hysteresis is read by an external load cell);
    - spring-torque sensor: a hysteresis band (play, below), bias, Gaussian noise,
      quantization; encoder: quantization of theta_L, velocity as the backward difference of
      the quantized angle;
    - amplifier: current limit and a first-order bandwidth;
    - a measurement delay of whole periods.

    ``torque_hysteresis`` models what the paper names as a hysteresis source of an SEA (Sec.
    III-D): the mounting of the spring and of its deflection sensor. Play or sticking where the
    sensor reads the spring's ends lets the spring deflect a little before the reading follows.
    It is Prandtl's play operator (the elementary hysteron of the Prandtl-Ishlinskii models used
    for piezo hysteresis, the paper's ref. [19]), rate-independent and deterministic, applied to
    the true spring torque tau_k once per period, before bias, noise and quantization::

        r[n] = min(max(r[n-1], tau_k[n] - b/2), tau_k[n] + b/2),    r = 0 at rest

    While tau_k rises the reading lags it by b/2, while it falls it leads by b/2: in a slow
    sweep, measured against true torque is a loop of width b. The controller (with or without
    the DOB) makes the *reading* follow its command, so the true torque, and the load cell's
    tau_ext, keep that band: the DOB sees only the reading and cannot remove it (Fig. 9's
    residual with the DOB): the true torque is off by up to half the band, whichever way the
    torque last moved.
    """


class EnvironmentConfig(TableConfig, table=ENVIRONMENT_TABLE, prefix='environment.'):
    """What the environment does at the output (:data:`ENVIRONMENT_TABLE`); default nothing.

    The fields, their defaults and ranges are the rows of :data:`ENVIRONMENT_TABLE`.

    Attributes
    ----------
    torque_profile : str
        One of :data:`TORQUE_PROFILES`.
    torque_amplitude : float
        Step, ramp, sine and chirp amplitude [N*m].
    torque_start : float >= 0
        Start of the profile, time the mass drops [s]; the first start if ``torque_period``
        is set.
    torque_duration : float >= 0
        Time the profile stays on after each start [s]; then it is removed (the mass is
        lifted off the lever). 0: on until the end of the run.
    torque_period : float >= 0
        The profile starts again every ``torque_period`` from ``torque_start`` [s], its own
        time restarted (the ramp rises again, sine and chirp from phase 0, the mass drops
        again). 0: a single start. If > 0, ``0 < torque_duration < torque_period``.
    torque_ramp_time : float >= 0
        Ramp rise time [s].
    torque_frequency_hz : float >= 0
        Sine frequency [Hz].
    chirp_start_hz, chirp_end_hz : float >= 0
        Chirp frequencies at its start and end [Hz].
    chirp_duration : float > 0
        Chirp length [s].
    drop_mass : float >= 0
        Dropped mass [kg].
    drop_arm_length : float >= 0
        Lever arm of the dropped mass [m].
    gravity : float >= 0
        Gravitational acceleration [m/s^2].
    hand_enabled : bool
        The hand pulls the output.
    hand_stiffness : float >= 0
        Hand stiffness K_h [N*m/rad].
    hand_damping : float >= 0
        Hand damping B_h [N*m*s/rad].
    hand_amplitude : float >= 0
        Amplitude of the hand trajectory [rad].
    hand_frequency_hz : float >= 0
        Frequency of the hand trajectory [Hz].
    hand_start : float >= 0
        Time the hand grips and starts moving [s].

    Raises
    ------
    SeaParameterError
        If a value is of the wrong type or out of its range, or ``torque_period > 0`` without
        ``0 < torque_duration < torque_period``; the message names the parameters and values.

    Notes
    -----
    The parameters are ``environment.<name>``; the default is nothing at the output. An
    external torque profile (step, ramp, sine, linear chirp, or Fig. 7's mass dropped on a
    lever), and Fig. 8/9's person as a spring-damper pulling the output along a sinusoid.
    Positive tau_ext acts along positive theta_L. The external torque reported
    (``tau_ext``) is the sum of the profile and the hand: what an external load cell would
    read. Windows give Fig. 7 in one run: drop, lift, switch the DOB on, drop again.

    With ``torque_duration = d`` and ``torque_period = T``, the k-th window (k = 0, 1, ...;
    only k = 0 if T = 0) is ``[torque_start + k T, torque_start + k T + d)``, or open-ended if
    d = 0. The hand is not windowed: it follows ``hand_start`` alone. Each edge of a window,
    like every time threshold of the simulator, is taken at the first sub-step whose time is
    at or past it (less a tolerance of 1e-6 sub-steps).
    """


    def __post_init__(self):
        super().__post_init__()
        duration, period = self.torque_duration, self.torque_period
        if period > 0.0 and not 0.0 < duration < period:
            # Else the profile would never be removed before it starts again.
            raise SeaParameterError(
                f'environment.torque_duration = {duration:g} s must be > 0 and < '
                f'environment.torque_period = {period:g} s (a repeating profile must end '
                f'before it starts again; torque_period = 0 starts it once)')


def nonidealities_from_mapping(values: Mapping[str, Any],
                               group: str = 'nonideal') -> NonIdealities:
    """Build :class:`NonIdealities` from flat ``<group>.<name>`` entries (others ignored).

    Raises
    ------
    SeaParameterError
        If a value is invalid or a name unknown; the message names ``<group>.<name>``, the
        value and the allowed range.
    """
    return NonIdealities.from_mapping(values, group)


def environment_from_mapping(values: Mapping[str, Any],
                             group: str = 'environment') -> EnvironmentConfig:
    """Build :class:`EnvironmentConfig` from flat ``<group>.<name>`` entries (others ignored).

    Raises
    ------
    SeaParameterError
        If a value is invalid or a name unknown; the message names ``<group>.<name>``, the
        value and the allowed range (or values).
    """
    return EnvironmentConfig.from_mapping(values, group)


@dataclass(frozen=True)
class Measurement:
    """What the sensors report at one step.

    Attributes
    ----------
    time : float
        Time of the step the sample is reported at [s] (with a delay, the values are older).
    position : float
        Output angle theta_L from the encoder [rad].
    velocity : float
        Output velocity [rad/s]: backward difference of the quantized angle over one period
        when the encoder quantizes, else the true velocity.
    spring_torque : float
        Spring torque tau_k from the torque sensor [N*m].
    """

    time: float
    position: float
    velocity: float
    spring_torque: float


@dataclass(frozen=True)
class GroundTruth:
    """True values at one instant (the fields of the ``PlantGroundTruth`` message).

    Attributes
    ----------
    time : float
        [s].
    motor_position, motor_velocity : float
        theta_m [rad] and its rate [rad/s], motor side of the gear.
    load_position, load_velocity : float
        theta_L [rad] and its rate [rad/s].
    spring_torque : float
        True tau_k = k (theta_m/N - theta_L), eq. (3) [N*m].
    external_torque : float
        tau_ext on the load: profile plus hand [N*m].
    motor_friction_torque : float
        Friction on the motor shaft, motor side [N*m]: Coulomb, Stribeck and ``motor_viscous``
        (not the plant's b_m, which is part of the model of eq. 1).
    output_friction_torque : float
        Friction at the output bearing [N*m]: Coulomb and ``output_viscous`` (not b_L).
    applied_current : float
        Current the amplifier applies [A].
    """

    time: float
    motor_position: float
    motor_velocity: float
    load_position: float
    load_velocity: float
    spring_torque: float
    external_torque: float
    motor_friction_torque: float
    output_friction_torque: float
    applied_current: float


def _quantized(value: float, step: float) -> float:
    # Round half up rather than Python's round-half-even: a real ADC has no parity rule.
    return math.floor(value / step + 0.5) * step if step > 0.0 else value


def _matrix_rows(plant: SeaPlant) -> tuple:
    # 4x4 Ad and the three Bd columns used (current, load torque, motor torque) as plain floats:
    # a sub-step in Python floats is about 5x faster than Ad @ x + Bd @ u on 4-vectors.
    ad = plant.Ad.tolist()
    bd = plant.Bd.tolist()
    return tuple(tuple(ad[row]) + (bd[row][0], bd[row][1], bd[row][2]) for row in range(4))


@dataclass(frozen=True, slots=True)
class ActuatorCoefficients:
    """What one simulated actuator steps with: its ZOH matrices and non-ideality constants.

    Built once by :func:`actuator_coefficients`; :class:`SimulatedActuator` (the one-joint
    path, in Python floats) and :class:`~sea_core.actuator_bank.ActuatorBank` (any number of
    joints, in numpy) both step with it, so the two never compute a coefficient twice.

    Attributes
    ----------
    period : float > 0
        Control period [s].
    substeps : int >= 1
        Sub-steps per period.
    h : float
        Sub-step ``period / substeps`` [s].
    eps : float
        Tolerance of every time threshold, ``1e-6 h`` [s].
    rows : tuple of 4 tuples of 7 floats
        Row r of the exact ZOH ``Ad`` (4 entries) and of ``Bd``'s current, load-torque and
        motor-torque columns (3), of the plant with ``bm + motor_viscous`` and
        ``bL + output_viscous`` (the viscous friction is linear: exact in the matrices).
    rows_dropped : tuple or None
        The same with the dropped mass on the lever (``JL + m L^2``); None without one.
    mass_drop : bool
        The profile is Fig. 7's dropped mass.
    drop_velocity_ratio : float
        ``JL / (JL + m L^2)``: omega_L's factor as the mass lands (1 without one).
    drop_torque : float
        ``m g L`` [N*m] (0 without a mass).
    fc, fs : float
        Coulomb friction Fc and Stribeck excess Fs on the motor shaft [N*m].
    inv_vst, inv_vs : float
        ``1 / v_st`` and ``1 / v_s`` [s/rad].
    fc_out : float
        Coulomb friction at the output bearing [N*m].
    motor_friction, output_friction : bool
        Some Coulomb/Stribeck friction at the motor, Coulomb at the output.
    limit : float
        The amplifier's current limit [A].
    amp_decay, amp_mean : float or None
        The current loop's first-order response over a sub-step, ``exp(-a h)``, and its mean
        over it (the charge the held-input plant gets); None for an ideal amplifier.
    has_profile : bool
        A torque profile other than the mass acts (step, ramp, sine, chirp; non-zero).
    windowed : bool
        ``has_profile or mass_drop``: something switches at window edges.
    hand : bool
        The hand pulls the output.
    hand_from : float
        ``hand_start - eps`` [s].
    hand_law : tuple
        ``(K_h [N*m/rad], B_h [N*m*s/rad], amplitude [rad], w [rad/s], start [s])``.
    environment_active : bool
        Something acts at the output (a window or the hand).
    """

    period: float
    substeps: int
    h: float
    eps: float
    rows: tuple
    rows_dropped: tuple | None
    mass_drop: bool
    drop_velocity_ratio: float
    drop_torque: float
    fc: float
    fs: float
    inv_vst: float
    inv_vs: float
    fc_out: float
    motor_friction: bool
    output_friction: bool
    limit: float
    amp_decay: float | None
    amp_mean: float | None
    has_profile: bool
    windowed: bool
    hand: bool
    hand_from: float
    hand_law: tuple
    environment_active: bool


def _linear_plant(plant: PlantParameters, **changes) -> PlantParameters:
    try:
        return plant.replace(**changes)
    except SeaParameterError as error:
        # e.g. plant.bm + nonideal.motor_viscous beyond plant.bm's range.
        raise SeaParameterError(
            f'plant with the non-ideal viscous friction or dropped mass added: {error}') \
            from None


def _check_explicit_terms(plant: PlantParameters, ni: NonIdealities, env: EnvironmentConfig,
                          h: float) -> None:
    vs = ni.friction_smoothing_velocity
    checks = (
        ('nonideal.motor_coulomb + nonideal.motor_stribeck',
         ni.motor_coulomb + ni.motor_stribeck, plant.Jm, 'Jm'),
        ('nonideal.output_coulomb', ni.output_coulomb, plant.JL, 'JL'),
    )
    for names, force, inertia, inertia_name in checks:
        ratio = force * h / (inertia * vs)
        if ratio > 1.0:
            raise SeaParameterError(
                f'nonideal.friction_smoothing_velocity = {vs:g} rad/s is too small for '
                f'{names} = {force:g} N*m at the sub-step h = {h:g} s: '
                f'F h / ({inertia_name} v_s) = {ratio:.3g} must be <= 1 (else the friction '
                f'reverses the shaft within a sub-step and chatters); use '
                f'friction_smoothing_velocity >= {force * h / inertia:.3g} rad/s or more '
                f'substeps')
    if env.hand_enabled:
        # Same bound for the hand's damping, held over a sub-step like friction. Its
        # stiffness, held too, adds a negative damping of only K_h h / 2 (0.01 N*m*s/rad
        # at K_h = 1000 N*m/rad and h = 20 us).
        ratio = env.hand_damping * h / plant.JL
        if ratio > 1.0:
            raise SeaParameterError(
                f'environment.hand_damping = {env.hand_damping:g} N*m*s/rad is too large '
                f'for the sub-step h = {h:g} s: B_h h / JL = {ratio:.3g} must be <= 1; use '
                f'hand_damping <= {plant.JL / h:g} N*m*s/rad or more substeps')


def actuator_coefficients(plant: PlantParameters, period: float, substeps: int = 10,
                          nonideal: NonIdealities = NonIdealities(),
                          environment: EnvironmentConfig = EnvironmentConfig()
                          ) -> ActuatorCoefficients:
    """The :class:`ActuatorCoefficients` of one actuator, its configuration checked.

    Parameters and Raises are :class:`SimulatedActuator`'s (but ``seed``).
    """
    if not isinstance(plant, PlantParameters):
        raise SeaParameterError(f'plant = {plant!r} must be PlantParameters')
    if not isinstance(nonideal, NonIdealities):
        raise SeaParameterError(f'nonideal = {nonideal!r} must be NonIdealities')
    if not isinstance(environment, EnvironmentConfig):
        raise SeaParameterError(f'environment = {environment!r} must be EnvironmentConfig')
    ni, env = nonideal, environment
    # The viscous friction is linear: exact in the ZOH matrices, never a stability limit.
    linear = _linear_plant(plant, bm=plant.bm + ni.motor_viscous,
                           bL=plant.bL + ni.output_viscous)
    sea = SeaPlant(linear, period, substeps)
    h = sea.period / sea.substeps
    mass_drop = env.torque_profile == 'mass_drop'
    rows_dropped, ratio, drop_torque = None, 1.0, 0.0
    if mass_drop:
        lever_inertia = env.drop_mass * env.drop_arm_length ** 2
        dropped = _linear_plant(linear, JL=linear.JL + lever_inertia)
        rows_dropped = _matrix_rows(SeaPlant(dropped, period, substeps))
        ratio = plant.JL / (plant.JL + lever_inertia)
        drop_torque = env.drop_mass * env.gravity * env.drop_arm_length
    _check_explicit_terms(plant, ni, env, h)
    if ni.amplifier_bandwidth_hz > 0.0:
        a_h = 2.0 * math.pi * ni.amplifier_bandwidth_hz * h
        # Exact first-order response over a sub-step, and its mean over the sub-step,
        # which is the current the (held-input) plant gets: the charge is exact.
        decay, mean = math.exp(-a_h), -math.expm1(-a_h) / a_h
    else:
        decay = mean = None
    # Tolerance on time thresholds: k * period is not exactly the decimal start time.
    eps = 1e-6 * h
    has_profile = (env.torque_profile not in ('none', 'mass_drop')
                   and env.torque_amplitude != 0.0)
    windowed = has_profile or mass_drop
    return ActuatorCoefficients(
        period=sea.period, substeps=sea.substeps, h=h, eps=eps, rows=_matrix_rows(sea),
        rows_dropped=rows_dropped, mass_drop=mass_drop, drop_velocity_ratio=ratio,
        drop_torque=drop_torque,
        # Friction at the start of a sub-step; viscous parts already in the matrices.
        fc=ni.motor_coulomb, fs=ni.motor_stribeck, inv_vst=1.0 / ni.motor_stribeck_velocity,
        inv_vs=1.0 / ni.friction_smoothing_velocity, fc_out=ni.output_coulomb,
        motor_friction=ni.motor_coulomb > 0.0 or ni.motor_stribeck > 0.0,
        output_friction=ni.output_coulomb > 0.0, limit=ni.amplifier_current_limit,
        amp_decay=decay, amp_mean=mean, has_profile=has_profile, windowed=windowed,
        hand=env.hand_enabled, hand_from=env.hand_start - eps,
        hand_law=(env.hand_stiffness, env.hand_damping, env.hand_amplitude,
                  2.0 * math.pi * env.hand_frequency_hz, env.hand_start),
        environment_active=windowed or env.hand_enabled)


class SimulatedActuator:
    """The testbed SEA of Fig. 2: plant of eqs. (1)-(2), non-idealities, sensors, environment.

    Parameters
    ----------
    plant : PlantParameters
        Physical parameters of eqs. (1)-(2).
    period : float > 0
        Control period [s]; the current command is held over it.
    substeps : int >= 1
        Sub-steps per period; friction, hand and gravity are re-evaluated at each.
    nonideal : NonIdealities
        Friction, sensor, amplifier and delay non-idealities (default: none).
    environment : EnvironmentConfig
        External torque profile and hand (default: nothing at the output).
    seed : int >= 0
        Seed of ``numpy.random.default_rng`` for the sensor noise.

    Raises
    ------
    SeaParameterError
        If a configuration is of the wrong type, or a term held over a sub-step is too steep
        for it (friction ``(Fc + Fs) h / (J v_s) > 1``, hand ``B_h h / J_L > 1``); the message
        names the parameters and both numbers.
    ValueError
        If ``period``, ``substeps`` or ``seed`` is invalid.

    Notes
    -----
    State ``[theta_m, omega_m, theta_L, omega_L]`` as in :mod:`sea_core.plant`, starting at
    rest. A dropped mass lands without velocity of its own: theta_L is kept and omega_L scales
    by J_L/(J_L + m L^2) (angular momentum of a plastic impact); from then on its gravity
    torque m g L cos(theta_L) pulls the output (the lever is horizontal at theta_L = 0, and
    positive theta_L points down). Lifted off at the end of a ``torque_duration`` window, it
    leaves with the lever's velocity: theta_L and omega_L are kept, the plant is the bare
    lever's again. The hand exerts no torque before ``hand_start``.

    How the sub-steps are integrated: viscous terms are linear and go into the exact ZOH
    matrices (plant with ``bm + motor_viscous``, ``bL + output_viscous``, and ``JL + m L^2``
    while a mass is on the lever). Everything else (Coulomb/Stribeck friction, hand, gravity
    of the dropped mass, the torque profile) is evaluated at the start of each of the
    ``substeps`` sub-steps and held over it, the way ``SeaPlant.step``'s ``disturbance``
    callback is.

    With the ideal profile and no environment a step is ``SeaPlant.step`` term by term, in
    Python floats: equal to rounding (about 1e-12 relative; numpy's matrix product sums in
    another order), and about 5x faster.
    """

    def __init__(self, plant: PlantParameters, period: float, substeps: int = 10,
                 nonideal: NonIdealities = NonIdealities(),
                 environment: EnvironmentConfig = EnvironmentConfig(), seed: int = 0):
        c = actuator_coefficients(plant, period, substeps, nonideal, environment)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f'seed = {seed!r} must be an integer >= 0')
        #: The ZOH matrices and constants it steps with (:class:`ActuatorCoefficients`).
        self.coefficients = c
        self.plant = plant
        self.nonideal = nonideal
        self.environment = environment
        self.seed = int(seed)
        self.period = c.period
        self.substeps = c.substeps
        self.reset()

    def _profile_function(self, env: EnvironmentConfig, start: float):
        # The profile of one window, as a function of the absolute time t [s]; its own time
        # is t - start [s], so every repetition restarts it.
        kind, amp, eps = env.torque_profile, env.torque_amplitude, self.coefficients.eps
        if kind == 'step':
            return lambda t: amp if t >= start - eps else 0.0
        if kind == 'ramp':
            rise = env.torque_ramp_time
            if rise == 0.0:
                return lambda t: amp if t >= start - eps else 0.0
            return lambda t: amp * min(1.0, (t - start) / rise) if t > start else 0.0
        if kind == 'sine':
            w = 2.0 * math.pi * env.torque_frequency_hz
            return lambda t: amp * math.sin(w * (t - start)) if t > start else 0.0
        # chirp: linear sweep, phase 2 pi (f0 tau + (f1 - f0) tau^2 / (2 D)), 0 outside it.
        f0, duration = env.chirp_start_hz, env.chirp_duration
        rate = (env.chirp_end_hz - f0) / duration

        def chirp(t):
            tau = t - start
            if tau <= 0.0 or tau > duration + eps:
                return 0.0
            return amp * math.sin(2.0 * math.pi * (f0 * tau + 0.5 * rate * tau * tau))
        return chirp

    # -- state ---------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Present simulation time [s], ``step_index * period``."""
        return self._time

    @property
    def step_index(self) -> int:
        """Number of steps taken since the start (or the last reset)."""
        return self._step_index

    @property
    def state(self) -> tuple[float, float, float, float]:
        """``(theta_m, omega_m, theta_L, omega_L)`` now [rad, rad/s, rad, rad/s]."""
        return self._x

    def reset(self) -> None:
        """Back to t = 0 at rest, the sensor history at rest, the noise sequence restarted."""
        self._step_index = 0
        self._time = 0.0
        self._x = (0.0, 0.0, 0.0, 0.0)
        self._applied = 0.0
        self._rng = np.random.default_rng(self.seed)
        self._noise = None
        self._noise_next = 0
        self._dropped = False
        self._active_rows = self.coefficients.rows
        self._profile = None
        self._window = -1          # index k of the last window entered (-1: none yet)
        self._window_on = False
        # Time of the next window edge, less the tolerance; inf: nothing more to switch.
        c = self.coefficients
        self._next_switch = (self.environment.torque_start - c.eps if c.windowed else math.inf)
        if 0.0 >= self._next_switch:
            self._update_window(0.0)
        ni = self.nonideal
        # Before t = 0 the sensors read the rest state: the bias, quantized, and no noise.
        rest = (0.0, 0.0, _quantized(ni.torque_bias, ni.torque_quantization))
        self._history = collections.deque([rest] * ni.measurement_delay_steps,
                                          maxlen=ni.measurement_delay_steps + 1)
        self._last_angle = 0.0
        self._sensor_reading = 0.0    # the hysteresis band's output, at rest on tau_k = 0
        self._sample()

    def _update_window(self, t: float) -> None:
        """Switch the profile (or the dropped mass) on or off for the time ``t`` [s].

        Called only once ``t >= self._next_switch``, so a profile without windows costs nothing
        per sub-step. Like every time threshold here, an edge at time s is taken at the first
        sub-step with ``t >= s - eps``.
        """
        env, eps = self.environment, self.coefficients.eps
        start, duration, period = env.torque_start, env.torque_duration, env.torque_period
        # k: the last window started by t (start + k period - eps <= t), -1 if none yet.
        if t < start - eps:
            k = -1
        elif period > 0.0:
            # floor() of a rounded quotient can miss an edge by one: settle it with the same
            # comparison as the thresholds.
            k = max(0, math.floor((t - start) / period))
            while t >= start + (k + 1) * period - eps:
                k += 1
            while k > 0 and t < start + k * period - eps:
                k -= 1
        else:
            k = 0
        window_start = start + k * period
        on = k >= 0 and (duration == 0.0 or t < window_start + duration - eps)
        restart = on and k != self._window
        if self._window_on and (not on or restart):
            self._end_window()
        if restart:
            self._begin_window(window_start)
        self._window, self._window_on = k, on
        if k < 0:
            self._next_switch = start - eps
        elif on and duration > 0.0:
            self._next_switch = window_start + duration - eps
        elif period > 0.0:
            self._next_switch = start + (k + 1) * period - eps
        else:
            self._next_switch = math.inf

    def _begin_window(self, window_start: float) -> None:
        if self.coefficients.has_profile:
            self._profile = self._profile_function(self.environment, window_start)
        if self.coefficients.mass_drop:
            # Plastic impact: the mass lands without velocity of its own, angular momentum kept.
            self._dropped = True
            self._active_rows = self.coefficients.rows_dropped
            x0, x1, x2, x3 = self._x
            self._x = (x0, x1, x2, x3 * self.coefficients.drop_velocity_ratio)

    def _end_window(self) -> None:
        self._profile = None
        if self.coefficients.mass_drop:
            # Lifted off with the lever's velocity: the state is kept, only JL changes back.
            self._dropped = False
            self._active_rows = self.coefficients.rows

    def _gaussian(self) -> float:
        # Blocks of draws: one rng call per 1024 steps instead of one per step.
        if self._noise is None or self._noise_next == len(self._noise):
            self._noise = self._rng.standard_normal(1024).tolist()
            self._noise_next = 0
        value = self._noise[self._noise_next]
        self._noise_next += 1
        return value

    def _sample(self) -> None:
        # Sensors at the present time: drawn once per step, so measurement() is repeatable.
        ni, p = self.nonideal, self.plant
        x0, _, x2, x3 = self._x
        tau = p.k * (x0 / p.N - x2)
        if ni.torque_hysteresis > 0.0:
            # Play operator (NonIdealities notes): the reading moves only when the true torque
            # leaves the band of half-width b/2 around it.
            half = 0.5 * ni.torque_hysteresis
            tau = min(max(self._sensor_reading, tau - half), tau + half)
            self._sensor_reading = tau
        tau += ni.torque_bias
        if ni.torque_noise_std > 0.0:
            tau += ni.torque_noise_std * self._gaussian()
        tau = _quantized(tau, ni.torque_quantization)
        if ni.encoder_resolution > 0.0:
            angle = _quantized(x2, ni.encoder_resolution)
            velocity = (angle - self._last_angle) / self.period
            self._last_angle = angle
        else:
            angle, velocity = x2, x3
        self._history.append((angle, velocity, tau))
        self._measurement = None

    # -- inputs and outputs -------------------------------------------------------------------

    def _external(self, t: float, theta: float, omega: float) -> float:
        tau = 0.0
        if self._profile is not None:
            tau = self._profile(t)
        c = self.coefficients
        if self._dropped:
            tau += c.drop_torque * math.cos(theta)
        if c.hand and t >= c.hand_from:
            stiffness, damping, amplitude, w, start = c.hand_law
            phase = w * (t - start)
            theta_h = amplitude * math.sin(phase)
            omega_h = amplitude * w * math.cos(phase)
            tau += stiffness * (theta_h - theta) + damping * (omega_h - omega)
        return tau

    def external_torque(self) -> float:
        """tau_ext applied at the present time [N*m]: profile plus hand."""
        if not self.coefficients.environment_active:
            return 0.0
        return self._external(self._time, self._x[2], self._x[3])

    def measurement(self) -> Measurement:
        """Sensor readings at the present time (the values of ``measurement_delay_steps`` ago).

        Returns
        -------
        Measurement
            Stamped with the present time; the same object until the next :meth:`step`.
        """
        if self._measurement is None:
            self._measurement = Measurement(self._time, *self._history[0])
        return self._measurement

    def ground_truth(self) -> GroundTruth:
        """True state and torques at the present time."""
        ni, p, c = self.nonideal, self.plant, self.coefficients
        x0, x1, x2, x3 = self._x
        motor_friction = -ni.motor_viscous * x1
        if c.motor_friction:
            motor_friction += self._motor_coulomb_stribeck(x1)
        output_friction = -ni.output_viscous * x3 - c.fc_out * math.tanh(x3 * c.inv_vs)
        return GroundTruth(
            time=self._time, motor_position=x0, motor_velocity=x1, load_position=x2,
            load_velocity=x3, spring_torque=p.k * (x0 / p.N - x2),
            external_torque=self.external_torque(), motor_friction_torque=motor_friction,
            output_friction_torque=output_friction, applied_current=self._applied)

    def _motor_coulomb_stribeck(self, w: float) -> float:
        c = self.coefficients
        return -(c.fc + c.fs * math.exp(-(w * c.inv_vst) ** 2)) * math.tanh(w * c.inv_vs)

    def step(self, current_command: float) -> None:
        """Hold ``current_command`` over one period (zero-order hold) and advance.

        Parameters
        ----------
        current_command : float
            Motor current command [A]; the amplifier limits and filters it.

        Notes
        -----
        The amplifier does what a servo drive does with its current command. Beyond
        ``nonideal.amplifier_current_limit`` (its peak current) it saturates: it applies
        the limit with the command's sign and goes on. A command that is not finite it
        cannot use: it trips to zero current for the period (a fault, as the simulator
        node's :class:`~sea_core.simulator.AmplifierFailSafe` counts it), through its
        current loop like any zero command. The node, the bank and an offline run thus
        apply the same current for the same command sequence.
        """
        c = self.coefficients
        command = float(current_command)
        limit = c.limit
        if not math.isfinite(command):
            command = 0.0
        command = limit if command > limit else -limit if command < -limit else command

        x0, x1, x2, x3 = self._x
        applied = self._applied
        decay, mean = c.amp_decay, c.amp_mean
        motor_friction, output_friction = c.motor_friction, c.output_friction
        environment, next_switch = c.environment_active, self._next_switch
        fc, fs, inv_vst, inv_vs, fc_out = c.fc, c.fs, c.inv_vst, c.inv_vs, c.fc_out
        h, t0 = c.h, self._time
        tanh, exp = math.tanh, math.exp
        ((a00, a01, a02, a03, b00, b01, b02), (a10, a11, a12, a13, b10, b11, b12),
         (a20, a21, a22, a23, b20, b21, b22), (a30, a31, a32, a33, b30, b31, b32)) = \
            self._active_rows
        if not (motor_friction or output_friction or environment or decay is not None):
            # Nothing varies within the period: Ad x + Bd[:, 0] i per sub-step, as SeaPlant.
            for _ in range(self.substeps):
                x0, x1, x2, x3 = (a00 * x0 + a01 * x1 + a02 * x2 + a03 * x3 + b00 * command,
                                  a10 * x0 + a11 * x1 + a12 * x2 + a13 * x3 + b10 * command,
                                  a20 * x0 + a21 * x1 + a22 * x2 + a23 * x3 + b20 * command,
                                  a30 * x0 + a31 * x1 + a32 * x2 + a33 * x3 + b30 * command)
            self._finish_step((x0, x1, x2, x3), command)
            return
        for j in range(self.substeps):
            t = t0 + j * h
            if t >= next_switch:
                # A window edge: the mass drops or is lifted (new matrices, maybe a new
                # omega_L), or the profile starts or stops.
                self._x = (x0, x1, x2, x3)
                self._update_window(t)
                next_switch = self._next_switch
                x0, x1, x2, x3 = self._x
                ((a00, a01, a02, a03, b00, b01, b02), (a10, a11, a12, a13, b10, b11, b12),
                 (a20, a21, a22, a23, b20, b21, b22), (a30, a31, a32, a33, b30, b31, b32)) = \
                    self._active_rows
            if decay is None:
                current = command
            else:
                current = command + (applied - command) * mean
                applied = command + (applied - command) * decay
            tau_m = 0.0
            if motor_friction:
                tau_m = -(fc + fs * exp(-(x1 * inv_vst) ** 2)) * tanh(x1 * inv_vs)
            tau_l = 0.0
            if output_friction:
                tau_l = -fc_out * tanh(x3 * inv_vs)
            if environment:
                tau_l += self._external(t, x2, x3)
            x0, x1, x2, x3 = (
                a00 * x0 + a01 * x1 + a02 * x2 + a03 * x3 + b00 * current + b01 * tau_l
                + b02 * tau_m,
                a10 * x0 + a11 * x1 + a12 * x2 + a13 * x3 + b10 * current + b11 * tau_l
                + b12 * tau_m,
                a20 * x0 + a21 * x1 + a22 * x2 + a23 * x3 + b20 * current + b21 * tau_l
                + b22 * tau_m,
                a30 * x0 + a31 * x1 + a32 * x2 + a33 * x3 + b30 * current + b31 * tau_l
                + b32 * tau_m)
        self._finish_step((x0, x1, x2, x3), command if decay is None else applied)

    def _finish_step(self, x: tuple, applied: float) -> None:
        self._x = x
        self._applied = applied
        self._step_index += 1
        self._time = self._step_index * self.period
        if self._time >= self._next_switch:
            self._update_window(self._time)
        self._sample()
