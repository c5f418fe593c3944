"""The series elastic actuator of Fig. 3, equations (1)-(3), as a state-space model.

State ``x = [theta_m, omega_m, theta_L, omega_L]``: motor angle and velocity on the motor side
of the gear [rad, rad/s], load (output) angle and velocity [rad, rad/s].
Inputs ``u = [i_m, tau_ext, tau_dm, tau_dL]``: motor current [A], external torque at the output
[N*m], and two disturbance torques the paper's model leaves out, acting on the motor shaft
(e.g. friction, motor side) and on the output [N*m]. Outputs ``y = [theta_L, tau_k]``: the two
measurements the controller uses, output angle [rad] and spring torque (3) [N*m].

Between control ticks the inputs are held (zero-order hold), so the linear dynamics are
integrated exactly with the matrix exponential; a state-dependent disturbance such as friction
is re-evaluated at each of ``substeps`` sub-steps of the period.

:class:`SeaPlant` computes the discretized matrices every simulated actuator steps with
(:func:`sea_core.actuator.actuator_coefficients`), and its :meth:`SeaPlant.step` is the
readable reference, ``Ad @ x + Bd @ u`` per sub-step, that the simulator's fast path
(:class:`~sea_core.actuator.SimulatedActuator`, and through it
:class:`~sea_core.actuator_bank.ActuatorBank`) is tested against. The closed-loop model's
ideal plant (:func:`sea_core.closed_loop.simulate`, Fig. 5) steps it too: any input
sequence and a disturbance callback, which the simulator's plant does not take.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .params import PlantParameters

__all__ = ['state_space', 'SeaPlant', 'spring_torque']

#: Index of each state in ``x``.
THETA_M, OMEGA_M, THETA_L, OMEGA_L = range(4)


def state_space(p: PlantParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous matrices ``A (4x4), B (4x4), C (2x4)`` of eqs. (1)-(3).

    Parameters
    ----------
    p : PlantParameters
        Physical parameters (SI).

    Returns
    -------
    A, B, C : ndarray
        ``dx/dt = A x + B u``, ``y = C x`` with x, u, y as in the module docstring.
    """
    n = p.N
    # (1): Jm th_m'' + bm th_m' + (k/N)(th_m/N - th_L) = kt i + tau_dm
    # (2): JL th_L'' + bL th_L' - k(th_m/N - th_L) = tau_ext + tau_dL
    a = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-p.k / (n * n * p.Jm), -p.bm / p.Jm, p.k / (n * p.Jm), 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [p.k / (n * p.JL), 0.0, -p.k / p.JL, -p.bL / p.JL],
    ])
    b = np.array([
        [0.0, 0.0, 0.0, 0.0],
        [p.kt / p.Jm, 0.0, 1.0 / p.Jm, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 1.0 / p.JL, 0.0, 1.0 / p.JL],
    ])
    c = np.array([
        [0.0, 0.0, 1.0, 0.0],
        [p.k / n, 0.0, -p.k, 0.0],   # (3): tau_k = k (th_m/N - th_L)
    ])
    return a, b, c


def spring_torque(p: PlantParameters, x) -> float:
    """Spring torque tau_k = k (theta_m / N - theta_L), eq. (3) [N*m]."""
    return p.k * (x[THETA_M] / p.N - x[THETA_L])


class SeaPlant:
    """Exact zero-order-hold integration of eqs. (1)-(2) over one control period.

    Parameters
    ----------
    params : PlantParameters
        Physical parameters.
    period : float > 0
        Control period [s] over which the current command is held.
    substeps : int >= 1
        Sub-steps per period; a disturbance callback is evaluated once per sub-step.
    """

    def __init__(self, params: PlantParameters, period: float, substeps: int = 1):
        if not period > 0.0:
            raise ValueError(f'period = {period!r} s must be > 0')
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f'substeps = {substeps!r} must be an integer >= 1')
        self.params = params
        self.period = float(period)
        self.substeps = int(substeps)
        a, b, self.C = state_space(params)
        h = self.period / self.substeps
        # exp([[A, B], [0, 0]] h) gives the exact ZOH pair (Ad, Bd) in one call.
        block = np.zeros((8, 8))
        block[:4, :4] = a
        block[:4, 4:] = b
        phi = scipy.linalg.expm(block * h)
        self.Ad = phi[:4, :4]
        self.Bd = phi[:4, 4:]

    def step(self, x: np.ndarray, current: float, external_torque: float = 0.0,
             motor_disturbance: float = 0.0, load_disturbance: float = 0.0,
             disturbance=None) -> np.ndarray:
        """Advance the state by one period with the inputs held.

        Parameters
        ----------
        x : ndarray, shape (4,)
            State at the start of the period.
        current : float
            Applied motor current i_m [A].
        external_torque : float
            tau_ext [N*m].
        motor_disturbance, load_disturbance : float
            Constant disturbance torques on motor shaft and output [N*m].
        disturbance : callable, optional
            ``disturbance(x) -> (tau_dm, tau_dL)`` evaluated at each sub-step and added to
            the constant ones (friction models use it).

        Returns
        -------
        ndarray, shape (4,)
            State at the end of the period.
        """
        u = np.array([current, external_torque, motor_disturbance, load_disturbance])
        for _ in range(self.substeps):
            if disturbance is None:
                x = self.Ad @ x + self.Bd @ u
            else:
                tau_dm, tau_dl = disturbance(x)
                x = self.Ad @ x + self.Bd @ (u + np.array([0.0, 0.0, tau_dm, tau_dl]))
        return x

    def measure(self, x: np.ndarray) -> tuple[float, float]:
        """Return the measurements ``(theta_L [rad], tau_k [N*m])`` of state ``x``.

        What an ideal encoder and torque sensor read: the tests drive a controller with it
        (the simulator's sensors, with their non-idealities, are SimulatedActuator's).
        """
        return float(x[THETA_L]), spring_torque(self.params, x)
