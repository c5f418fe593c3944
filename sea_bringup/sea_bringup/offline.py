"""Play an experiment file without ROS: the same loop in one process, about 60x faster.

The two nodes in lockstep run one controller tick per simulator step on the measurement of
that step, and hold the current over the step; :func:`play_offline` does the same with
:class:`sea_core.controller.DobImpedanceController` and
:class:`sea_core.actuator.SimulatedActuator` directly, from the experiment's parameter files
and overrides. A reference applies from the first tick at or after its time, a parameter
change from the first tick at or after its ``at`` (over ROS it lands a few ticks later: the
service call is answered between ticks). It is what the friction calibration
(``tools/calibrate_testbed.py``) iterates on; the recorded runs stay the measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sea_core.actuator import (SimulatedActuator, environment_from_mapping,
                               nonidealities_from_mapping)
from sea_core.controller import DobImpedanceController
from sea_core.params import CONTROLLER_TABLE, controller_from_mapping, plant_from_mapping

from .experiment import Experiment, merged_parameters

__all__ = ['OfflineRun', 'play_offline']

_CONTROLLER_NAMES = {spec.name for spec in CONTROLLER_TABLE}


@dataclass(frozen=True)
class OfflineRun:
    """One sample per tick (arrays of equal length, SI units).

    Attributes
    ----------
    time : ndarray
        [s].
    position, velocity : ndarray
        Measured theta_L [rad] and its rate [rad/s].
    spring_torque : ndarray
        Measured tau_k [N*m].
    external_torque : ndarray
        tau_ext at the output (profile and hand: the load cell) [N*m].
    reference : ndarray
        theta_ref [rad].
    current : ndarray
        Current command [A].
    dob_enabled : ndarray of bool
        The DOB switch in force.
    """

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    spring_torque: np.ndarray
    external_torque: np.ndarray
    reference: np.ndarray
    current: np.ndarray
    dob_enabled: np.ndarray


def _controller_values(experiment: Experiment, simulator_overrides=None) -> tuple[dict, dict]:
    controller = {**merged_parameters(experiment.params_files, 'sea_control_node'),
                  **experiment.controller}
    simulator = {**merged_parameters(experiment.params_files, 'sea_plant_sim_node'),
                 'seed': experiment.seed, **experiment.simulator, **(simulator_overrides or {})}
    model = {name: value for name, value in controller.items()
             if name in _CONTROLLER_NAMES or name.startswith('nominal.')}
    return model, simulator


def play_offline(experiment: Experiment, simulator_overrides=None,
                 duration: float | None = None) -> OfflineRun:
    """Run ``experiment`` through sea_core alone (no ROS, no bag).

    Parameters
    ----------
    experiment : Experiment
        From :func:`sea_bringup.experiment.load_experiment`.
    simulator_overrides : mapping, optional
        Simulator parameters on top of the experiment's (``nonideal.*``, ``environment.*``):
        what a calibration varies.
    duration : float, optional
        Sim time [s] to run (default: the experiment's).

    Returns
    -------
    OfflineRun

    Raises
    ------
    SeaParameterError
        If a parameter is invalid (the message names it).
    """
    model, simulator = _controller_values(experiment, simulator_overrides)
    config = controller_from_mapping(model)
    controller = DobImpedanceController(config)
    substeps = int(simulator.get('substeps', 10))
    actuator = SimulatedActuator(plant_from_mapping(simulator), config.period, substeps,
                                 nonidealities_from_mapping(simulator),
                                 environment_from_mapping(simulator),
                                 seed=int(simulator.get('seed', 0)))
    period = config.period
    count = int(round((duration if duration is not None else experiment.duration) / period))
    # Each event from the first tick at or after its time, as the lockstep nodes apply it.
    pending = sorted(((int(math.ceil(e.at / period - 1e-9)), n, e)
                      for n, e in enumerate(experiment.events)), key=lambda item: item[:2])
    columns = np.zeros((count, 7))
    dob = np.zeros(count, dtype=bool)
    reference = (0.0, 0.0, 0.0)
    next_event = 0
    for k in range(count):
        while next_event < len(pending) and pending[next_event][0] <= k:
            event = pending[next_event][2]
            if event.reference is not None:
                reference = event.reference
            elif event.parameters is not None:
                config = config.replace(**event.parameters)
                controller.set_dob_enabled(config.dob_enabled)
                controller.reconfigure(config)
            next_event += 1
        m = actuator.measurement()
        tau_ext = actuator.external_torque()
        if k == 0:
            # As the node does with its first sample: filters at rest on it, no kick.
            controller.prime(m.position, m.spring_torque, reference[0], reference[2])
        out = controller.step(m.position, m.spring_torque, reference[0], reference[1],
                              reference[2])
        columns[k] = (m.time, m.position, m.velocity, m.spring_torque, tau_ext, reference[0],
                      out.current)
        dob[k] = controller.dob_enabled
        actuator.step(out.current)
    return OfflineRun(*columns.T, dob_enabled=dob)
