"""The closed loop of Fig. 4 without ROS: one controller tick per plant step, one trace.

Per tick k, as the two nodes in lockstep run it: the events due at k are applied, the plant's
measurement is read, the controller is primed on the first one (as ``sea_control_node``
primes) and ticks, a hook sees the tick, and the plant holds the current over the period.
:func:`simulate`, the offline player and the bench's synthesized bag all run this loop.

Signal names, once for every trace (the paper's symbols, SI units, one sample per tick):
``theta_ref``, ``omega_ref``, ``tau_ff`` (the reference), ``theta_L``, ``omega_L``, ``tau_k``
(the measurement), ``tau_ext`` (eq. 2), ``current``, ``current_unlimited``, ``tau_imp``
(eq. 11), ``d_hat``, ``tau_d`` (Fig. 4), ``saturated``, ``dob_enabled``. :data:`RECORDED_NAMES`
maps them to the topic fields of a recorded run (``sea_analysis.recorded_run.RecordedRun``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from .actuator import Measurement
from .controller import ControllerOutput, DobImpedanceController
from .params import ControllerConfig, PlantParameters
from .plant import SeaPlant, spring_torque

__all__ = ['Event', 'IdealPlant', 'RECORDED_NAMES', 'Trace', 'run_closed_loop', 'simulate',
           'step_signal', 'tick_at']

#: Trace signal -> (topic attribute of RecordedRun, field) recorded for it.
RECORDED_NAMES = {
    'time': ('joint_states', 'time'),
    'theta_L': ('joint_states', 'position'),
    'omega_L': ('joint_states', 'velocity'),
    'tau_k': ('joint_states', 'effort'),
    'tau_ext': ('external_torque', 'torque'),
    'theta_ref': ('controller_state', 'reference_position'),
    'current': ('controller_state', 'current_command'),
    'd_hat': ('controller_state', 'disturbance_estimate'),
    'saturated': ('controller_state', 'saturated'),
    'dob_enabled': ('controller_state', 'dob_enabled'),
}

_FLOATS = ('time', 'theta_ref', 'omega_ref', 'tau_ff', 'theta_L', 'omega_L', 'tau_k', 'tau_ext',
           'current', 'current_unlimited', 'tau_imp', 'd_hat', 'tau_d')


@dataclass(frozen=True)
class Trace:
    """Samples of one closed-loop run, one per tick (1-D arrays of equal length, SI units).

    Attributes
    ----------
    time : ndarray
        Tick times ``k * period`` [s].
    theta_ref, omega_ref, tau_ff : ndarray
        Reference angle [rad], velocity [rad/s] and feed-forward torque [N*m] in force.
    theta_L, omega_L, tau_k : ndarray
        Measured output angle [rad], its rate [rad/s] and spring torque [N*m].
    tau_ext : ndarray
        External torque at the output at the tick's start [N*m].
    current, current_unlimited : ndarray
        Current command after and before the limit [A].
    tau_imp, d_hat, tau_d : ndarray
        Impedance torque (11), DOB estimate and torque command after the DOB [N*m].
    saturated, dob_enabled : ndarray of bool
        The current limit was active; the DOB switch in force.
    """

    time: np.ndarray
    theta_ref: np.ndarray
    omega_ref: np.ndarray
    tau_ff: np.ndarray
    theta_L: np.ndarray
    omega_L: np.ndarray
    tau_k: np.ndarray
    tau_ext: np.ndarray
    current: np.ndarray
    current_unlimited: np.ndarray
    tau_imp: np.ndarray
    d_hat: np.ndarray
    tau_d: np.ndarray
    saturated: np.ndarray
    dob_enabled: np.ndarray


@dataclass(frozen=True)
class Event:
    """What changes at the start of tick ``tick``, before its measurement is read.

    Attributes
    ----------
    tick : int >= 0
        Tick index.
    reference : tuple of float or None
        ``(theta_ref [rad], omega_ref [rad/s], tau_ff [N*m])`` from this tick on.
    parameters : mapping or None
        Controller parameters (:class:`ControllerConfig` fields) to set, as the node's
        parameter callback does: ``reconfigure`` on the new config (which switches the DOB
        when ``dob_enabled`` is among them).
    dob_enabled : bool or None
        A DOB switch request alone (the config is left as it is).
    """

    tick: int
    reference: tuple[float, float, float] | None = None
    parameters: Mapping | None = None
    dob_enabled: bool | None = None

    def __post_init__(self):
        if isinstance(self.tick, bool) or not isinstance(self.tick, (int, np.integer)) \
                or self.tick < 0:
            raise ValueError(f'event tick = {self.tick!r} must be an integer >= 0')


def tick_at(time: float, period: float) -> int:
    """The first tick at or after ``time`` [s] (a float tolerance of 1e-9 periods)."""
    return int(math.ceil(time / period - 1e-9))


class IdealPlant:
    """Eqs. (1)-(2) alone (:class:`SeaPlant`) behind the interface of ``SimulatedActuator``.

    Exact sensors, the command applied as given, and inputs given per tick, so any tau_ext
    signal can drive it. SimulatedActuator with its default NonIdealities is the same plant
    to rounding only (about 1e-12 relative, another summation order), hence this path.

    Parameters
    ----------
    plant : PlantParameters
    period : float > 0
        [s].
    substeps : int >= 1
    tau_ext, motor_disturbance : ndarray
        Torque at the output and on the motor shaft per tick [N*m].
    disturbance : callable, optional
        ``disturbance(x) -> (tau_dm, tau_dL)`` per sub-step (see :meth:`SeaPlant.step`).
    """

    def __init__(self, plant: PlantParameters, period: float, substeps: int,
                 tau_ext: np.ndarray, motor_disturbance: np.ndarray,
                 disturbance: Callable | None = None):
        self._sea = SeaPlant(plant, period, substeps)
        self.period = self._sea.period
        self._tau_ext = tau_ext
        self._motor_disturbance = motor_disturbance
        self._disturbance = disturbance
        self._x = np.zeros(4)
        self._k = 0

    def measurement(self) -> Measurement:
        """Exact theta_L [rad], omega_L [rad/s] and tau_k (3) [N*m] at the present tick."""
        x = self._x
        return Measurement(self._k * self.period, float(x[2]), float(x[3]),
                           spring_torque(self._sea.params, x))

    def external_torque(self) -> float:
        """tau_ext over the present tick [N*m]."""
        return float(self._tau_ext[self._k])

    def step(self, current: float) -> None:
        """Hold ``current`` [A] over one period."""
        k = self._k
        self._x = self._sea.step(self._x, current, self._tau_ext[k],
                                 self._motor_disturbance[k], disturbance=self._disturbance)
        self._k = k + 1


def run_closed_loop(controller: DobImpedanceController, plant, ticks: int,
                    events: Sequence[Event] = (), prime: bool = True,
                    hook: Callable | None = None) -> Trace:
    """Run ``ticks`` ticks of the controller on the plant.

    Parameters
    ----------
    controller : DobImpedanceController
        Ticked in place (its state is the loop's at the end).
    plant : SimulatedActuator or IdealPlant
        Anything with ``measurement()``, ``external_torque()`` and ``step(current)``.
    ticks : int >= 0
        Number of ticks.
    events : sequence of Event
        Applied at their ticks, in the given order among those of one tick.
    prime : bool
        Prime the controller on the first measurement and reference, as the node does (no
        derivative kick); False starts its filters at zero, the model's "at rest".
    hook : callable, optional
        ``hook(k, measurement, output, reference)`` after the controller's tick and before
        the plant's step (the bench writes the tick's messages there).

    Returns
    -------
    Trace
    """
    if isinstance(ticks, bool) or not isinstance(ticks, (int, np.integer)) or ticks < 0:
        raise ValueError(f'ticks = {ticks!r} must be an integer >= 0')
    pending = sorted(events, key=lambda e: e.tick)
    columns = np.zeros((ticks, len(_FLOATS)))
    flags = np.zeros((ticks, 2), dtype=bool)
    reference = (0.0, 0.0, 0.0)
    next_event = 0
    for k in range(ticks):
        while next_event < len(pending) and pending[next_event].tick <= k:
            event = pending[next_event]
            if event.reference is not None:
                reference = event.reference
            if event.parameters is not None:
                controller.reconfigure(controller.config.replace(**event.parameters))
            if event.dob_enabled is not None:
                controller.set_dob_enabled(event.dob_enabled)
            next_event += 1
        m = plant.measurement()
        tau_ext = plant.external_torque()
        theta_ref, omega_ref, tau_ff = reference
        if prime and k == 0:
            controller.prime(m.position, m.spring_torque, theta_ref, tau_ff)
        out: ControllerOutput = controller.step(m.position, m.spring_torque, theta_ref,
                                                tau_ff=tau_ff)
        columns[k] = (m.time, theta_ref, omega_ref, tau_ff, m.position, m.velocity,
                      m.spring_torque, tau_ext, out.current, out.current_unlimited,
                      out.impedance_torque, out.disturbance_estimate, out.torque_command)
        flags[k] = (out.saturated, out.dob_enabled)
        if hook is not None:
            hook(k, m, out, reference)
        plant.step(out.current)
    return Trace(**dict(zip(_FLOATS, columns.T)), saturated=flags[:, 0],
                 dob_enabled=flags[:, 1])


def step_signal(time: np.ndarray, amplitude: float, start: float = 0.0) -> np.ndarray:
    """``amplitude`` from ``start`` [s] on, 0 before: a step sampled at ``time``."""
    return np.where(np.asarray(time) >= start - 1e-12, float(amplitude), 0.0)


def _samples(signal, time: np.ndarray, name: str) -> np.ndarray:
    if signal is None:
        return np.zeros_like(time)
    values = signal(time) if callable(signal) else signal
    values = np.broadcast_to(np.asarray(values, dtype=float), time.shape)
    if not np.all(np.isfinite(values)):
        raise ValueError(f'{name} has non-finite samples')
    return np.array(values, dtype=float)


def simulate(plant: PlantParameters, config: ControllerConfig, duration: float,
             theta_ref=None, tau_ext=None, motor_disturbance=None,
             dob_switches: Sequence[tuple[float, bool]] = (), substeps: int = 1,
             disturbance: Callable | None = None,
             controller: DobImpedanceController | None = None) -> Trace:
    """The loop from rest on the ideal plant, with signals given as functions of time.

    Parameters
    ----------
    plant : PlantParameters
        The simulated actuator.
    config : ControllerConfig
        Controller configuration (its rate sets the tick period).
    duration : float > 0
        Length of the run [s]; ``round(duration / period) + 1`` ticks, both ends included.
    theta_ref, tau_ext, motor_disturbance : callable or array_like or float, optional
        Reference angle [rad], external torque [N*m] and a torque on the motor shaft [N*m],
        as a function of time [s] or samples per tick; zero when omitted.
    dob_switches : sequence of (time [s], enabled)
        DOB switch requests, applied at the first tick at or after each time.
    substeps : int >= 1
        Plant sub-steps per period.
    disturbance : callable, optional
        State-dependent disturbance passed to :meth:`SeaPlant.step` (friction).
    controller : DobImpedanceController, optional
        Controller to run (a fresh one from ``config`` when omitted), not primed.

    Returns
    -------
    Trace
    """
    if not duration > 0.0:
        raise ValueError(f'duration = {duration!r} s must be > 0')
    dt = config.period
    count = int(round(duration / dt)) + 1
    time = np.arange(count) * dt
    ref = _samples(theta_ref, time, 'theta_ref')
    # The reference as events where it changes (a step is one event).
    changes = np.flatnonzero(np.diff(ref, prepend=0.0))
    events = [Event(int(k), reference=(float(ref[k]), 0.0, 0.0)) for k in changes]
    events += [Event(tick_at(t, dt), dob_enabled=bool(on)) for t, on in dob_switches]
    sea = IdealPlant(plant, dt, substeps, _samples(tau_ext, time, 'tau_ext'),
                     _samples(motor_disturbance, time, 'motor_disturbance'), disturbance)
    ctrl = controller if controller is not None else DobImpedanceController(config)
    return run_closed_loop(ctrl, sea, count, events, prime=False)
