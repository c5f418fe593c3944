"""N simulated SEAs (:class:`~sea_core.actuator.SimulatedActuator`) stepped together, in numpy.

Each joint has its own plant, non-idealities, environment and noise seed (one generator per
joint, drawn in the single actuator's blocks); the control period and the number of sub-steps
are common. A sub-step updates all joints with the single actuator's arithmetic term by term,
in the same order (eq. (1)-(2)'s ZOH sums, friction, amplifier, hand, torque profile): the
linear part is bit for bit the same. numpy's tanh and exp round differently from the C
library's in the last bit for some arguments, so with friction the two agree to rounding.

Not vectorized (refused with a one-line error): the ``mass_drop`` profile and profiles with
``torque_duration`` or ``torque_period`` (the windows and the matrix switch of a dropped mass
are event logic per joint); run those joints with SimulatedActuator.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from .actuator import EnvironmentConfig, NonIdealities, SimulatedActuator
from .params import PlantParameters, SeaParameterError

__all__ = ['ActuatorBank', 'BankMeasurement', 'BankGroundTruth']

#: Values of environment.torque_profile the bank runs, with their code.
_PROFILES = {'none': 0, 'step': 1, 'ramp': 2, 'sine': 3, 'chirp': 4}
#: Gaussian draws per refill, per joint: SimulatedActuator's block.
_NOISE_BLOCK = 1024


class BankMeasurement(NamedTuple):
    """Sensor readings of all joints (the fields of Measurement; arrays of shape (N,))."""

    time: float
    position: np.ndarray
    velocity: np.ndarray
    spring_torque: np.ndarray


class BankGroundTruth(NamedTuple):
    """True values of all joints (the fields of GroundTruth; arrays of shape (N,))."""

    time: float
    motor_position: np.ndarray
    motor_velocity: np.ndarray
    load_position: np.ndarray
    load_velocity: np.ndarray
    spring_torque: np.ndarray
    external_torque: np.ndarray
    motor_friction_torque: np.ndarray
    output_friction_torque: np.ndarray
    applied_current: np.ndarray


def _quantized(value: np.ndarray, step: np.ndarray, quantizing: np.ndarray) -> np.ndarray:
    # actuator._quantized per joint: round half up where the step is > 0.
    return np.where(quantizing, np.floor(value / step + 0.5) * step, value)


class ActuatorBank:
    """N independent simulated SEAs with one period and one number of sub-steps.

    Parameters
    ----------
    plants : sequence of PlantParameters, length N >= 1
        Physical parameters of each joint.
    period : float > 0
        Control period [s]; the current commands are held over it.
    substeps : int >= 1
        Sub-steps per period.
    nonideals : sequence of NonIdealities, optional
        One per joint (default: all ideal).
    environments : sequence of EnvironmentConfig, optional
        One per joint (default: nothing at the outputs).
    seeds : sequence of int >= 0, optional
        Noise seed of each joint (default: 0, 1, ..., N - 1).

    Raises
    ------
    SeaParameterError
        If the sequences differ in length, a configuration is refused by SimulatedActuator
        (the message names the joint), or a joint uses a profile the bank does not run.

    Notes
    -----
    Each joint is first built as a SimulatedActuator, which validates it and computes its ZOH
    matrices and constants; the bank stacks those. State ``x`` of shape (4, N), rows as in
    :mod:`sea_core.plant`.
    """

    def __init__(self, plants: Sequence[PlantParameters], period: float, substeps: int = 10,
                 nonideals: Sequence[NonIdealities] | None = None,
                 environments: Sequence[EnvironmentConfig] | None = None,
                 seeds: Sequence[int] | None = None):
        plants = tuple(plants)
        n = len(plants)
        if n == 0:
            raise SeaParameterError('an actuator bank needs at least one joint (plants is '
                                    'empty)')
        nonideals = (NonIdealities(),) * n if nonideals is None else tuple(nonideals)
        environments = (EnvironmentConfig(),) * n if environments is None else \
            tuple(environments)
        seeds = tuple(range(n)) if seeds is None else tuple(seeds)
        for name, values in (('nonideals', nonideals), ('environments', environments),
                             ('seeds', seeds)):
            if len(values) != n:
                raise SeaParameterError(f'{name} has {len(values)} entries for {n} joints '
                                        '(one per joint)')
        singles = []
        for j in range(n):
            env = environments[j]
            if isinstance(env, EnvironmentConfig) and (
                    env.torque_profile not in _PROFILES or env.torque_duration > 0.0
                    or env.torque_period > 0.0):
                raise SeaParameterError(
                    f'joint {j}: environment.torque_profile = {env.torque_profile!r} with '
                    f'torque_duration = {env.torque_duration:g} s, torque_period = '
                    f'{env.torque_period:g} s is not vectorized (mass_drop and windowed '
                    'profiles need SimulatedActuator)')
            try:
                singles.append(SimulatedActuator(plants[j], period, substeps, nonideals[j],
                                                 env, seeds[j]))
            except SeaParameterError as error:
                raise SeaParameterError(f'joint {j}: {error}') from None
            except ValueError as error:
                raise ValueError(f'joint {j}: {error}') from None
        self.plants, self.nonideals, self.environments = plants, nonideals, environments
        self.seeds = tuple(int(s) for s in seeds)
        first = singles[0]
        self.period, self.substeps = first.period, first.substeps
        self._shape = (n,)
        self._h, self._eps = first._h, first._eps

        def stack(getter, dtype=float):
            return np.array([getter(s) for s in singles], dtype=dtype)

        # ZOH rows of each joint: A[r, c] and B[r, c] (c: current, load, motor torque) as
        # arrays over the joints, shape (4, 4, N) and (4, 3, N).
        rows = np.array([s._rows for s in singles])            # (N, 4, 7)
        # All seven columns, (col, row, N): a sub-step is sum over col of M[col] * z[col],
        # z = [x0, x1, x2, x3, current, tau_l, tau_m]. numpy reduces an outer axis in order,
        # so this is SimulatedActuator's sum a_r0 x0 + ... + b_r2 tau_m term by term.
        self._M = np.ascontiguousarray(rows.transpose(2, 1, 0))
        self._A, self._B = self._M[:4], self._M[4:]
        self._fc, self._fs = stack(lambda s: s._fc), stack(lambda s: s._fs)
        self._inv_vst, self._inv_vs = stack(lambda s: s._inv_vst), stack(lambda s: s._inv_vs)
        self._fc_out = stack(lambda s: s._fc_out)
        self._any_motor_friction = any(s._motor_friction for s in singles)
        self._any_stribeck = bool(self._fs.any())
        self._any_output_friction = any(s._output_friction for s in singles)
        self._limit = stack(lambda s: s._limit)
        # Without a bandwidth: decay = mean = 0, so current = applied = command exactly.
        self._decay = stack(lambda s: s._amp_decay or 0.0)
        self._mean = stack(lambda s: s._amp_mean or 0.0)
        self._any_amplifier = any(s._amp_decay is not None for s in singles)
        ni = nonideals
        self._motor_viscous = stack(lambda s: s.nonideal.motor_viscous)
        self._output_viscous = stack(lambda s: s.nonideal.output_viscous)
        self._k = np.array([p.k for p in plants])
        self._N = np.array([p.N for p in plants])
        self._bias = np.array([x.torque_bias for x in ni])
        self._noise_std = np.array([x.torque_noise_std for x in ni])
        self._noisy = [j for j in range(n) if ni[j].torque_noise_std > 0.0]
        self._tq = np.array([x.torque_quantization for x in ni])
        self._tq_on = self._tq > 0.0
        self._tq_safe = np.where(self._tq_on, self._tq, 1.0)
        self._any_tq = bool(self._tq_on.any())
        self._enc = np.array([x.encoder_resolution for x in ni])
        self._enc_on = self._enc > 0.0
        self._enc_safe = np.where(self._enc_on, self._enc, 1.0)
        self._any_enc = bool(self._enc_on.any())
        self._delay = np.array([x.measurement_delay_steps for x in ni], dtype=int)
        self._ring_length = int(self._delay.max()) + 1
        # Environment: profile code, parameters, hand; all 0 where unused.
        env = environments
        self._kind = np.array([_PROFILES[e.torque_profile] if s._has_profile else 0
                               for e, s in zip(env, singles)])
        self._any_profile = bool(self._kind.any())
        # Per profile code, the joints using it, or None if none does.
        self._kinds = [None] + [self._kind == code if (self._kind == code).any() else None
                                for code in range(1, len(_PROFILES))]
        self._amp = np.array([e.torque_amplitude for e in env])
        self._start = np.array([e.torque_start for e in env])
        self._rise = np.array([e.torque_ramp_time for e in env])
        self._rise_safe = np.where(self._rise > 0.0, self._rise, 1.0)
        self._w_sine = np.array([2.0 * math.pi * e.torque_frequency_hz for e in env])
        self._f0 = np.array([e.chirp_start_hz for e in env])
        self._chirp_duration = np.array([e.chirp_duration for e in env])
        self._chirp_rate = np.array([(e.chirp_end_hz - e.chirp_start_hz) / e.chirp_duration
                                     for e in env])
        self._hand = stack(lambda s: s._hand, bool)
        self._any_hand = bool(self._hand.any())
        self._hand_from = stack(lambda s: s._hand_from)
        law = np.array([s._hand_law for s in singles])       # (N, 5)
        (self._hand_k, self._hand_b, self._hand_amp, self._hand_w,
         self._hand_start) = law.T.copy()
        self._hand_amp_w = self._hand_amp * self._hand_w     # amplitude * w, as the single's
        self._nonlinear = (self._any_motor_friction or self._any_output_friction
                           or self._any_profile or self._any_hand or self._any_amplifier)
        self.reset()

    def __len__(self) -> int:
        return self._shape[0]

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
    def state(self) -> np.ndarray:
        """``[theta_m, omega_m, theta_L, omega_L]`` of every joint, shape (4, N) (a copy)."""
        return self._x.copy()

    def reset(self) -> None:
        """Back to t = 0 at rest, the sensor history at rest, the noise sequences restarted."""
        n = len(self)
        self._step_index = 0
        self._time = 0.0
        self._x = np.zeros((4, n))
        self._applied = np.zeros(n)
        self._rngs = {j: np.random.default_rng(self.seeds[j]) for j in self._noisy}
        self._noise = np.zeros((n, _NOISE_BLOCK))
        self._noise_next = _NOISE_BLOCK
        # Before t = 0 the sensors read the rest state: the bias, quantized, and no noise.
        rest = _quantized(self._bias, self._tq_safe, self._tq_on)
        self._ring = np.zeros((self._ring_length, 3, n))
        self._ring[:, 2] = rest
        self._ring_next = 0
        self._last_angle = np.zeros(n)
        self._sample()

    def _gaussian(self) -> np.ndarray:
        if self._noise_next == _NOISE_BLOCK:
            for j, rng in self._rngs.items():   # once per 1024 steps, joints with noise only
                self._noise[j] = rng.standard_normal(_NOISE_BLOCK)
            self._noise_next = 0
        value = self._noise[:, self._noise_next]
        self._noise_next += 1
        return value

    def _sample(self) -> None:
        x0, _, x2, x3 = self._x
        tau = self._k * (x0 / self._N - x2) + self._bias
        if self._noisy:
            tau = tau + self._noise_std * self._gaussian()
        if self._any_tq:
            tau = _quantized(tau, self._tq_safe, self._tq_on)
        if self._any_enc:
            angle = _quantized(x2, self._enc_safe, self._enc_on)
            velocity = np.where(self._enc_on, (angle - self._last_angle) / self.period, x3)
            self._last_angle = np.where(self._enc_on, angle, self._last_angle)
        else:
            angle, velocity = x2, x3
        slot = self._ring[self._ring_next]
        slot[0], slot[1], slot[2] = angle, velocity, tau
        self._ring_next = (self._ring_next + 1) % self._ring_length
        self._measurement = None

    # -- inputs and outputs -------------------------------------------------------------------

    def _time_terms(self, t):
        """The parts of tau_ext that depend on time alone, for time(s) ``t`` [s].

        ``t`` is a float or an array of shape (S, 1) (the sub-steps of a period); returns the
        profile torque [N*m], whether the hand grips, and its trajectory theta_h [rad],
        omega_h [rad/s], each of shape (N,) or (S, N), as SimulatedActuator computes them.
        """
        shape = np.broadcast_shapes(np.shape(t), self._shape)
        profile = np.zeros(shape)
        if self._any_profile:
            amp, start, eps = self._amp, self._start, self._eps
            since = t - start
            started = t > start
            # Only the kinds some joint uses are computed (np.where evaluates both sides).
            value = np.zeros(shape)
            kinds = self._kinds
            if kinds[1] is not None:
                np.copyto(value, amp, where=kinds[1])
            if kinds[2] is not None:
                ramp = np.where(self._rise == 0.0, amp, np.where(
                    started, amp * np.minimum(1.0, since / self._rise_safe), 0.0))
                np.copyto(value, ramp, where=kinds[2])
            if kinds[3] is not None:
                sine = np.where(started, amp * np.sin(self._w_sine * since), 0.0)
                np.copyto(value, sine, where=kinds[3])
            if kinds[4] is not None:
                in_chirp = (since > 0.0) & ~(since > self._chirp_duration + eps)
                chirp = np.where(in_chirp, amp * np.sin(2.0 * math.pi * (
                    self._f0 * since + 0.5 * self._chirp_rate * since * since)), 0.0)
                np.copyto(value, chirp, where=kinds[4])
            # The profile acts once its window has opened (t >= torque_start - eps).
            profile = np.where(t >= start - eps, value, profile)
        if not self._any_hand:
            return profile, None, None, None
        gripping = self._hand & (t >= self._hand_from)
        phase = self._hand_w * (t - self._hand_start)
        theta_h = self._hand_amp * np.sin(phase)
        omega_h = self._hand_amp_w * np.cos(phase)
        return profile, gripping, theta_h, omega_h

    def _external(self, terms, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Profile plus hand [N*m] for every joint, given :meth:`_time_terms` of the time."""
        profile, gripping, theta_h, omega_h = terms
        if gripping is None:
            return profile
        return np.where(gripping, profile + (self._hand_k * (theta_h - theta)
                                             + self._hand_b * (omega_h - omega)), profile)

    def _coulomb_stribeck(self, w: np.ndarray) -> np.ndarray:
        """Fc + Fs exp(-(w/v_st)^2) of each joint [N*m], motor velocity ``w`` [rad/s].

        Without a Stribeck excess on any joint this is Fc itself (Fs exp(...) adds exactly 0).
        The exponent is clamped at -700: past it the term is below 1e-302 N*m, and numpy's
        exp of subnormal results runs some 10x slower than of normal ones.
        """
        if not self._any_stribeck:
            return self._fc
        return self._fc + self._fs * np.exp(-np.minimum((w * self._inv_vst) ** 2, 700.0))

    def external_torque(self) -> np.ndarray:
        """tau_ext applied at the present time [N*m], shape (N,): profile plus hand."""
        return self._external(self._time_terms(self._time), self._x[2], self._x[3])

    def measurement(self) -> BankMeasurement:
        """Sensor readings at the present time (of ``measurement_delay_steps`` ago per joint)."""
        if self._measurement is None:
            # The slot written last is ring_next - 1; a delay of d reads d slots before it.
            slots = (self._ring_next - 1 - self._delay) % self._ring_length
            columns = np.arange(len(self))
            angle, velocity, tau = (self._ring[slots, row, columns] for row in range(3))
            self._measurement = BankMeasurement(self._time, angle, velocity, tau)
        return self._measurement

    def ground_truth(self) -> BankGroundTruth:
        """True state and torques of every joint at the present time."""
        x0, x1, x2, x3 = self._x
        motor_friction = -self._motor_viscous * x1 - self._coulomb_stribeck(x1) * \
            np.tanh(x1 * self._inv_vs)
        output_friction = -self._output_viscous * x3 - self._fc_out * np.tanh(x3 * self._inv_vs)
        return BankGroundTruth(
            self._time, x0.copy(), x1.copy(), x2.copy(), x3.copy(),
            self._k * (x0 / self._N - x2), self.external_torque(), motor_friction,
            output_friction, self._applied.copy())

    def step(self, current_commands) -> None:
        """Hold each joint's current command over one period (zero-order hold) and advance.

        Parameters
        ----------
        current_commands : array_like, shape (N,)
            Motor current commands [A]; each amplifier limits and filters its own.

        Raises
        ------
        ValueError
            If the commands are not one finite number per joint (the message names the
            joints; the node must hold a safe command instead).
        """
        try:
            command = np.array(current_commands, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f'current_commands = {current_commands!r:.80} must be numbers, '
                             f'one per joint ({len(self)})') from None
        if command.shape != self._shape:
            raise ValueError(f'current_commands has shape {command.shape}; expected one '
                             f'value per joint, shape ({len(self)},)')
        bad = ~np.isfinite(command)
        if bad.any():
            joints = ', '.join(f'{j} ({float(command[j])!r})' for j in np.flatnonzero(bad)[:5])
            raise ValueError(f'current_commands must be finite; not at joint(s) {joints} A')
        command = np.minimum(np.maximum(command, -self._limit), self._limit)

        A, M, add_reduce = self._A, self._M, np.add.reduce
        x = self._x
        if not self._nonlinear:
            # Nothing varies within the period: Ad x + Bd[:, 0] i per sub-step.
            drive = self._B[0] * command
            for _ in range(self.substeps):
                x = add_reduce(A * x[:, None, :], axis=0) + drive
            self._finish_step(x, command)
            return
        z = np.empty((7, len(self)))
        applied = self._applied
        decay, mean, h, t0 = self._decay, self._mean, self._h, self._time
        zero = np.zeros(self._shape)
        environment = self._any_profile or self._any_hand
        if environment:
            # What depends on time alone, for all sub-steps at once (t = t0 + j h).
            terms = self._time_terms(t0 + np.arange(self.substeps)[:, None] * h)
        for j in range(self.substeps):
            if self._any_amplifier:
                current = command + (applied - command) * mean
                applied = command + (applied - command) * decay
            else:
                current = command
            tau_m = zero
            if self._any_motor_friction:
                tau_m = -self._coulomb_stribeck(x[1]) * np.tanh(x[1] * self._inv_vs)
            tau_l = zero
            if self._any_output_friction:
                tau_l = -self._fc_out * np.tanh(x[3] * self._inv_vs)
            if environment:
                tau_l = tau_l + self._external(
                    [None if term is None else term[j] for term in terms], x[2], x[3])
            z[:4], z[4], z[5], z[6] = x, current, tau_l, tau_m
            x = add_reduce(M * z[:, None, :], axis=0)
        self._finish_step(x, applied if self._any_amplifier else command)

    def _finish_step(self, x: np.ndarray, applied: np.ndarray) -> None:
        self._x = x
        self._applied = applied
        self._step_index += 1
        self._time = self._step_index * self.period
        self._sample()
