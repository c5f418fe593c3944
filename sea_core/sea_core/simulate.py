"""Discrete closed loop: the controller of Fig. 4 ticking against the plant of eqs. (1)-(2).

This is the same loop the two nodes run over ROS, without ROS: one controller tick per
control period, the current held over the period (zero-order hold), measurements taken at
the start of each period. It is the second route to the closed-loop response, sharing no code
with :mod:`sea_core.model` but the parameter types.

Time series follow one convention: 1-D arrays, one sample per tick, SI units, sample ``n``
at time ``n * period``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .controller import DobImpedanceController
from .params import ControllerConfig, PlantParameters
from .plant import SeaPlant

__all__ = ['SimulationResult', 'simulate', 'step_signal']


@dataclass(frozen=True)
class SimulationResult:
    """Samples of one closed-loop run, one per tick (arrays of equal length).

    Attributes
    ----------
    time : ndarray
        Tick times [s].
    theta_ref, theta_L : ndarray
        Reference and measured output angle [rad].
    tau_k : ndarray
        Measured spring torque [N*m].
    tau_ext : ndarray
        External torque applied during the tick [N*m].
    current : ndarray
        Current command (limited) [A].
    disturbance_estimate, torque_command, impedance_torque : ndarray
        DOB estimate d_hat, tau_d and the impedance torque [N*m].
    saturated, dob_enabled : ndarray of bool
    states : ndarray, shape (n, 4)
        Plant state at each tick.
    """

    time: np.ndarray
    theta_ref: np.ndarray
    theta_L: np.ndarray
    tau_k: np.ndarray
    tau_ext: np.ndarray
    current: np.ndarray
    disturbance_estimate: np.ndarray
    torque_command: np.ndarray
    impedance_torque: np.ndarray
    saturated: np.ndarray
    dob_enabled: np.ndarray
    states: np.ndarray


def step_signal(time: np.ndarray, amplitude: float, start: float = 0.0) -> np.ndarray:
    """``amplitude`` from ``start`` [s] on, 0 before: a step sampled at ``time``."""
    return np.where(np.asarray(time) >= start - 1e-12, float(amplitude), 0.0)


def _samples(signal, time: np.ndarray, name: str) -> np.ndarray:
    if signal is None:
        return np.zeros_like(time)
    if callable(signal):
        values = np.broadcast_to(np.asarray(signal(time), dtype=float), time.shape)
    else:
        values = np.broadcast_to(np.asarray(signal, dtype=float), time.shape)
    if not np.all(np.isfinite(values)):
        raise ValueError(f'{name} has non-finite samples')
    return np.array(values, dtype=float)


def simulate(plant: PlantParameters, config: ControllerConfig, duration: float,
             theta_ref=None, tau_ext=None, motor_disturbance=None,
             dob_switches: Sequence[tuple[float, bool]] = (), substeps: int = 1,
             disturbance: Callable | None = None,
             controller: DobImpedanceController | None = None) -> SimulationResult:
    """Run the discrete closed loop from rest.

    Parameters
    ----------
    plant : PlantParameters
        The simulated actuator.
    config : ControllerConfig
        Controller configuration (its rate sets the tick period).
    duration : float > 0
        Length of the run [s].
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
        Controller to run (a fresh one from ``config`` when omitted).

    Returns
    -------
    SimulationResult
    """
    if not duration > 0.0:
        raise ValueError(f'duration = {duration!r} s must be > 0')
    dt = config.period
    count = int(round(duration / dt)) + 1
    time = np.arange(count) * dt
    ref = _samples(theta_ref, time, 'theta_ref')
    ext = _samples(tau_ext, time, 'tau_ext')
    dist = _samples(motor_disturbance, time, 'motor_disturbance')
    switch_ticks = {int(np.ceil(t / dt - 1e-9)): bool(on) for t, on in dob_switches}

    sea = SeaPlant(plant, dt, substeps)
    ctrl = controller if controller is not None else DobImpedanceController(config)
    x = np.zeros(4)
    out = {name: np.zeros(count) for name in (
        'theta_L', 'tau_k', 'current', 'disturbance_estimate', 'torque_command',
        'impedance_torque')}
    saturated = np.zeros(count, dtype=bool)
    dob = np.zeros(count, dtype=bool)
    states = np.zeros((count, 4))
    for n in range(count):
        if n in switch_ticks:
            ctrl.set_dob_enabled(switch_ticks[n])
        theta_L, tau_k = sea.measure(x)
        result = ctrl.step(theta_L, tau_k, theta_ref=ref[n])
        states[n] = x
        out['theta_L'][n] = theta_L
        out['tau_k'][n] = tau_k
        out['current'][n] = result.current
        out['disturbance_estimate'][n] = result.disturbance_estimate
        out['torque_command'][n] = result.torque_command
        out['impedance_torque'][n] = result.impedance_torque
        saturated[n] = result.saturated
        dob[n] = result.dob_enabled
        x = sea.step(x, result.current, ext[n], dist[n], disturbance=disturbance)
    return SimulationResult(time=time, theta_ref=ref, tau_ext=ext, saturated=saturated,
                            dob_enabled=dob, states=states, **out)
