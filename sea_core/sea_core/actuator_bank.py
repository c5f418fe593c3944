"""N simulated SEAs (:class:`~sea_core.actuator.SimulatedActuator`) stepped together, in numpy.

Each joint has its own plant, non-idealities, environment and noise seed (one generator per
joint, drawn in the single actuator's blocks); period and sub-steps are common. A sub-step
updates all joints with the single actuator's arithmetic term by term, in its order: the
linear part is bit for bit the same; numpy's tanh, exp and cos differ from the C library's
in the last bit for some arguments, so friction, hand and a dropped mass agree to rounding.
Every profile and window of SimulatedActuator runs here (a window's state is a function of
time alone; a dropped mass switches its joint's matrices at the edges). One joint steps its
SimulatedActuator itself unless told otherwise (``vectorized``): bit for bit, ~10x cheaper.
"""

from __future__ import annotations

import array
import math
from typing import NamedTuple, Sequence

import numpy as np

from .actuator import EnvironmentConfig, NonIdealities, SimulatedActuator
from .params import PlantParameters, SeaParameterError

__all__ = ['ActuatorBank', 'BankMeasurement', 'BankGroundTruth', 'joint_seeds']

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


def joint_seeds(seed: int, count: int) -> list[int]:
    """Noise seeds of ``count`` joints from one node-wide ``seed`` (>= 0).

    One joint keeps ``seed`` itself (its samples are a single actuator's of that seed);
    several get the first word of ``numpy.random.SeedSequence(seed).spawn(count)``'s
    children: independent streams, the same for the same seed and joint index.
    """
    if count == 1:
        return [int(seed)]
    return [int(child.generate_state(1)[0])
            for child in np.random.SeedSequence(int(seed)).spawn(count)]


def _plain_float(values) -> float | None:
    """``values`` as a float if it is one float (numpy's float64 too), a tuple, list or
    array.array of one, or a float64 ndarray of shape (1,); else None."""
    kind = type(values)
    if kind is float:
        return values
    if kind is tuple or kind is list or kind is array.array:
        if len(values) == 1 and isinstance(values[0], float):
            return float(values[0])
        return None
    if kind is np.ndarray:
        if values.shape == (1,) and values.dtype == np.float64:
            return float(values[0])
        return None
    return float(values) if isinstance(values, float) else None     # numpy's float64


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
        Noise seed of each joint (default: 0, 1, ..., N - 1; see :func:`joint_seeds`).
    vectorized : bool, optional
        False steps the one joint as its SimulatedActuator (N = 1 only); True runs numpy's
        arrays whatever N (the tests' way to check them at N = 1). Default: False for one
        joint, True for several.

    Raises
    ------
    SeaParameterError
        If the sequences differ in length, or a configuration is refused by SimulatedActuator
        (the message names the joint by its index, ``joint 2: ...``).
    ValueError
        If ``vectorized`` is False for several joints.

    Notes
    -----
    Each joint is first built as a SimulatedActuator, which validates it and computes its ZOH
    matrices and constants (its public :class:`~sea_core.actuator.ActuatorCoefficients`); the
    bank stacks those. One joint steps that SimulatedActuator: in Python floats it takes a
    fraction of numpy's time for arrays of one (4.9 against 8.2 us a step ideal, 10 against
    90 us with friction, noise and a hand); several step in numpy, and the vectorized path
    at N = 1 is what the tests compare bit for bit with the single one. State ``x`` of shape
    (4, N), rows as in :mod:`sea_core.plant`.
    """

    def __init__(self, plants: Sequence[PlantParameters], period: float, substeps: int = 10,
                 nonideals: Sequence[NonIdealities] | None = None,
                 environments: Sequence[EnvironmentConfig] | None = None,
                 seeds: Sequence[int] | None = None, vectorized: bool | None = None):
        plants = tuple(plants)
        n = len(plants)
        if vectorized is False and n != 1:
            raise ValueError(f'vectorized = False steps one SimulatedActuator: it needs one '
                             f'joint, not {n}')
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
        # N = 1 (by default): the single actuator steps; the arrays below stay at rest.
        self._single = first if (vectorized is None and n == 1) or vectorized is False \
            else None
        self.period, self.substeps = first.period, first.substeps
        self._shape = (n,)
        self._h, self._eps = first.coefficients.h, first.coefficients.eps

        # Each joint's ZOH matrices and constants (SimulatedActuator's own), stacked.
        coefficients = [single.coefficients for single in singles]

        def stack(getter, dtype=float):
            return np.array([getter(c) for c in coefficients], dtype=dtype)

        # ZOH rows of each joint: A[r, c] and B[r, c] (c: current, load, motor torque) as
        # arrays over the joints, shape (4, 4, N) and (4, 3, N).
        rows = np.array([c.rows for c in coefficients])            # (N, 4, 7)
        # All seven columns, (col, row, N): a sub-step is sum over col of M[col] * z[col],
        # z = [x0, x1, x2, x3, current, tau_l, tau_m]. numpy reduces an outer axis in order,
        # so this is SimulatedActuator's sum a_r0 x0 + ... + b_r2 tau_m term by term.
        self._M = np.ascontiguousarray(rows.transpose(2, 1, 0))
        self._fc, self._fs = stack(lambda c: c.fc), stack(lambda c: c.fs)
        self._inv_vst, self._inv_vs = stack(lambda c: c.inv_vst), stack(lambda c: c.inv_vs)
        self._fc_out = stack(lambda c: c.fc_out)
        self._any_motor_friction = any(c.motor_friction for c in coefficients)
        self._any_stribeck = bool(self._fs.any())
        self._any_output_friction = any(c.output_friction for c in coefficients)
        self._limit = stack(lambda c: c.limit)
        # Without a bandwidth: decay = mean = 0, so current = applied = command exactly.
        self._decay = stack(lambda c: c.amp_decay or 0.0)
        self._mean = stack(lambda c: c.amp_mean or 0.0)
        self._any_amplifier = any(c.amp_decay is not None for c in coefficients)
        ni = nonideals
        self._motor_viscous = np.array([x.motor_viscous for x in ni])
        self._output_viscous = np.array([x.output_viscous for x in ni])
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
        # One delay for all joints (the usual case): the sensors read one slot of the ring.
        self._common_delay = int(self._delay[0]) if (self._delay == self._delay[0]).all() \
            else None
        # Environment: profile code, parameters, hand; all 0 where unused.
        env = environments
        self._kind = np.array([_PROFILES[e.torque_profile] if c.has_profile else 0
                               for e, c in zip(env, coefficients)])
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
        self._hand = stack(lambda c: c.hand, bool)
        self._any_hand = bool(self._hand.any())
        self._hand_from = stack(lambda c: c.hand_from)
        law = np.array([c.hand_law for c in coefficients])       # (N, 5)
        (self._hand_k, self._hand_b, self._hand_amp, self._hand_w,
         self._hand_start) = law.T.copy()
        self._hand_amp_w = self._hand_amp * self._hand_w     # amplitude * w, as the single's
        # Windows (torque_duration, torque_period) and the dropped mass: joints with window
        # logic of their own ("events"); the others' window is [torque_start, inf).
        self._duration = np.array([e.torque_duration for e in env])
        self._torque_period = np.array([e.torque_period for e in env])
        self._period_safe = np.where(self._torque_period > 0.0, self._torque_period, 1.0)
        self._drop = stack(lambda c: c.mass_drop, bool)
        self._any_drop = bool(self._drop.any())
        self._any_events = self._any_drop or bool(
            ((self._duration > 0.0) | (self._torque_period > 0.0))[self._kind != 0].any())
        self._drop_torque = stack(lambda c: c.drop_torque if c.mass_drop else 0.0)
        self._drop_ratio = stack(lambda c: c.drop_velocity_ratio if c.mass_drop else 1.0)
        self._M_lever = self._M.copy()        # the bare lever's matrices, (7, 4, N)
        self._M_dropped = self._M.copy()      # with the mass on it (drop joints only)
        for j, c in enumerate(coefficients):
            if c.mass_drop:
                self._M_dropped[:, :, j] = np.array(c.rows_dropped).T
        self._hysteresis_half = np.array([0.5 * x.torque_hysteresis for x in ni])
        self._any_hysteresis = bool(self._hysteresis_half.any())
        self._environment = self._any_profile or self._any_hand or self._any_drop
        self._nonlinear = (self._any_motor_friction or self._any_output_friction
                           or self._environment or self._any_amplifier)
        if not self._nonlinear:
            # Nothing varies within the period, so its sub-steps compose into one map,
            # x_{k+1} = Ad^S x_k + (I + Ad + ... + Ad^(S-1)) Bd[:, 0] i: 4 numpy calls a
            # step instead of 3 per sub-step (the sum in another order than the single
            # actuator's: equal to rounding, not bit for bit).
            ad = rows[:, :, :4]                                    # (N, 4, 4)
            phi, gamma = np.broadcast_to(np.eye(4), ad.shape).copy(), rows[:, :, 4].copy()
            drive = np.zeros_like(gamma)
            for _ in range(self.substeps):
                drive = np.einsum('nrc,nc->nr', ad, drive) + gamma
                phi = ad @ phi
            self._period_A = np.ascontiguousarray(phi.transpose(2, 1, 0))   # (col, row, N)
            self._period_B = np.ascontiguousarray(drive.T)                   # (row, N)
        self.reset()

    def __len__(self) -> int:
        return self._shape[0]

    @property
    def single(self) -> SimulatedActuator | None:
        """The SimulatedActuator that steps the one joint (not vectorized), else None: what
        reads its floats directly (the simulator's messages) skips the arrays of one."""
        return self._single

    # -- state ---------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Present simulation time [s], ``step_index * period``."""
        return self._time if self._single is None else self._single.time

    @property
    def step_index(self) -> int:
        """Number of steps taken since the start (or the last reset)."""
        return self._step_index if self._single is None else self._single.step_index

    @property
    def state(self) -> np.ndarray:
        """``[theta_m, omega_m, theta_L, omega_L]`` of every joint, shape (4, N) (a copy).

        For inspection and the tests (the node publishes :meth:`ground_truth`)."""
        if self._single is not None:
            return np.array(self._single.state).reshape(4, 1)
        return self._x.copy()

    def reset(self) -> None:
        """Back to t = 0 at rest, the sensor history at rest, the noise sequences restarted."""
        if self._single is not None:
            self._single.reset()
            self._measurement = None
            return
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
        self._reading = np.zeros(n)          # the hysteresis band's output, at rest on 0
        self._M[...] = self._M_lever
        self._window_k = np.full(n, -1.0)    # index of the last window entered (-1: none)
        self._window_on = np.zeros(n, dtype=bool)
        if self._any_events:
            k, on, _ = self._windows(0.0)
            self._cross_edges(k, on, self._x)
        self._sample()

    def _windows(self, t):
        """Window index k, whether it is on, and its start [s], for time(s) ``t`` [s].

        SimulatedActuator._update_window as a function of time (it is one: the single
        actuator holds what it found at the last edge, and nothing changes between edges),
        with the same comparisons; shapes as :meth:`_time_terms`.
        """
        start, period, eps = self._start, self._torque_period, self._eps
        before = t < start - eps
        repeating = period > 0.0
        k = np.where(repeating, np.maximum(0.0, np.floor((t - start) / self._period_safe)),
                     0.0)
        # floor() of a rounded quotient can miss an edge by one: settle it as the single does.
        while True:
            up = repeating & ~before & (t >= start + (k + 1) * period - eps)
            if not up.any():
                break
            k = k + up
        while True:
            down = (k > 0) & (t < start + k * period - eps)
            if not down.any():
                break
            k = k - down
        k = np.where(before, -1.0, k)
        window_start = start + k * period
        duration = self._duration
        on = ~before & ((duration == 0.0) | (t < window_start + duration - eps))
        return k, on, window_start

    def _cross_edges(self, k: np.ndarray, on: np.ndarray, x: np.ndarray) -> None:
        """Take the window edges between the last state and (``k``, ``on``) of shape (N,):
        a dropped mass lands (matrices with m L^2; omega_L scaled, angular momentum kept) or
        is lifted (the lever's matrices), as SimulatedActuator's _begin/_end_window."""
        restart = on & (k != self._window_k)
        ended = self._window_on & (~on | restart)
        self._window_k, self._window_on = k, on
        if not self._any_drop:
            return
        lifted = np.flatnonzero(ended & self._drop)
        if lifted.size:
            self._M[:, :, lifted] = self._M_lever[:, :, lifted]
        dropped = np.flatnonzero(restart & self._drop)
        if dropped.size:
            self._M[:, :, dropped] = self._M_dropped[:, :, dropped]
            x[3, dropped] = x[3, dropped] * self._drop_ratio[dropped]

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
        tau = self._k * (x0 / self._N - x2)
        if self._any_hysteresis:
            # Play operator (NonIdealities notes); a half-width of 0 leaves tau exactly.
            half = self._hysteresis_half
            tau = np.minimum(np.maximum(self._reading, tau - half), tau + half)
            self._reading = tau
        tau = tau + self._bias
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
        profile torque [N*m], whether the hand grips, its trajectory theta_h [rad] and
        omega_h [rad/s] (None without a hand), whether a mass hangs on the lever (None
        without one), and the windows' k and on (None without window logic), each of shape
        (N,) or (S, N), as SimulatedActuator computes them.
        """
        shape = np.broadcast_shapes(np.shape(t), self._shape)
        profile = np.zeros(shape)
        k = on = None
        if self._any_events:
            k, on, start = self._windows(t)
        if self._any_profile:
            amp, eps = self._amp, self._eps
            if on is None:
                # One window, [torque_start, inf): open once t >= torque_start - eps.
                start = self._start
                on = t >= start - eps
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
            # The profile acts while its window is on.
            profile = np.where(on, value, profile)
        hanging = on & self._drop if self._any_drop else None
        windows = (k, on) if self._any_events else (None, None)
        if not self._any_hand:
            return (profile, None, None, None, hanging) + windows
        gripping = self._hand & (t >= self._hand_from)
        phase = self._hand_w * (t - self._hand_start)
        theta_h = self._hand_amp * np.sin(phase)
        omega_h = self._hand_amp_w * np.cos(phase)
        return (profile, gripping, theta_h, omega_h, hanging) + windows

    def _external(self, terms, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Profile, dropped mass and hand [N*m] for every joint, given :meth:`_time_terms` of
        the time (the single actuator's sum, in its order)."""
        profile, gripping, theta_h, omega_h, hanging = terms[:5]
        if hanging is not None:
            # m g L cos(theta_L): the lever is horizontal at theta_L = 0 (actuator notes).
            profile = profile + np.where(hanging, self._drop_torque * np.cos(theta), 0.0)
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
        if self._single is not None:
            return np.array([self._single.external_torque()])
        if not self._environment:
            return np.zeros(self._shape)        # no profile, hand or mass on any joint
        return self._external(self._time_terms(self._time), self._x[2], self._x[3])

    def measurement(self) -> BankMeasurement:
        """Sensor readings at the present time (of ``measurement_delay_steps`` ago per joint)."""
        if self._measurement is None and self._single is not None:
            m = self._single.measurement()
            self._measurement = BankMeasurement(m.time, np.array([m.position]),
                                                np.array([m.velocity]),
                                                np.array([m.spring_torque]))
        elif self._measurement is None and self._common_delay is not None:
            # A copy: the slot is written again by a later step.
            slot = (self._ring_next - 1 - self._common_delay) % self._ring_length
            angle, velocity, tau = self._ring[slot].copy()
            self._measurement = BankMeasurement(self._time, angle, velocity, tau)
        elif self._measurement is None:
            # The slot written last is ring_next - 1; a delay of d reads d slots before it.
            slots = (self._ring_next - 1 - self._delay) % self._ring_length
            columns = np.arange(len(self))
            angle, velocity, tau = (self._ring[slots, row, columns] for row in range(3))
            self._measurement = BankMeasurement(self._time, angle, velocity, tau)
        return self._measurement

    def ground_truth(self) -> BankGroundTruth:
        """True state and torques of every joint at the present time."""
        if self._single is not None:
            g = self._single.ground_truth()
            return BankGroundTruth(g.time, *(np.array([getattr(g, name)])
                                             for name in BankGroundTruth._fields[1:]))
        x0, x1, x2, x3 = self._x
        # As the single actuator: the Coulomb-Stribeck part only where some joint has one.
        motor_friction = -self._motor_viscous * x1
        if self._any_motor_friction:
            motor_friction = motor_friction - self._coulomb_stribeck(x1) * \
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
        current_commands : array_like, shape (N,), or float
            Motor current commands [A]; each amplifier saturates, trips and filters its own
            as :meth:`SimulatedActuator.step <sea_core.actuator.SimulatedActuator.step>`
            does (beyond its limit: the limit; not finite: zero). A float is taken for the
            one joint of a bank that is not vectorized.

        Raises
        ------
        ValueError
            If the commands are not numbers, one per joint (the message gives the shape).
        """
        single = self._single
        if single is not None:
            # One joint: a plain float without numpy (np.array, isfinite, any: ~10 us of a
            # lockstep step); anything else goes through the checks below.
            value = _plain_float(current_commands)
            if value is not None:
                single.step(value)
                self._measurement = None
                return
        try:
            command = np.array(current_commands, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f'current_commands = {current_commands!r:.80} must be numbers, '
                             f'one per joint ({len(self)})') from None
        if command.shape != self._shape:
            raise ValueError(f'current_commands has shape {command.shape}; expected one '
                             f'value per joint, shape ({len(self)},)')
        if single is not None:
            single.step(command[0])
            self._measurement = None
            return
        # The amplifiers: a command that is not finite trips its joint to zero, one beyond
        # the limit saturates (SimulatedActuator.step's notes).
        finite = np.isfinite(command)
        if not finite.all():
            command = np.where(finite, command, 0.0)
        command = np.minimum(np.maximum(command, -self._limit), self._limit)

        M, add_reduce = self._M, np.add.reduce
        x = self._x
        if not self._nonlinear:
            self._finish_step(add_reduce(self._period_A * x[:, None, :], axis=0)
                              + self._period_B * command, command)
            return
        z = np.empty((7, len(self)))
        applied = self._applied
        decay, mean, h, t0 = self._decay, self._mean, self._h, self._time
        zero = np.zeros(self._shape)
        environment = self._environment
        edges = ()
        if environment:
            # What depends on time alone, for all sub-steps at once (t = t0 + j h).
            terms = self._time_terms(t0 + np.arange(self.substeps)[:, None] * h)
            if self._any_drop:
                # Sub-steps at which some dropped mass lands or is lifted (rare).
                k, on = terms[5], terms[6]
                before_k = np.vstack((self._window_k, k[:-1]))
                before_on = np.vstack((self._window_on, on[:-1]))
                changed = ((on & (k != before_k)) | (before_on & ~on)) & self._drop
                edges = set(np.flatnonzero(changed.any(axis=1)).tolist())
        for j in range(self.substeps):
            if j in edges:
                x = x.copy()
                self._cross_edges(terms[5][j], terms[6][j], x)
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
                    [None if term is None else term[j] for term in terms[:5]], x[2], x[3])
            z[:4], z[4], z[5], z[6] = x, current, tau_l, tau_m
            x = add_reduce(M * z[:, None, :], axis=0)
        if self._any_events:
            self._window_k, self._window_on = terms[5][-1], terms[6][-1]
        self._finish_step(x, applied if self._any_amplifier else command)

    def _finish_step(self, x: np.ndarray, applied: np.ndarray) -> None:
        self._x = x
        self._applied = applied
        self._step_index += 1
        self._time = self._step_index * self.period
        if self._any_events:
            # The edges at the new time itself, before the sensors read it (as the single).
            k, on, _ = self._windows(self._time)
            self._cross_edges(k, on, self._x)
        self._sample()
