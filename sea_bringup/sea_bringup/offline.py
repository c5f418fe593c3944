"""Play an experiment file without ROS: the lockstep nodes' loop in one process, about 60x faster.

:func:`play_offline` builds the simulated actuator as the simulator node does
(:func:`sea_core.simulator.actuator_bank_from_mapping`, one joint: its SimulatedActuator,
stepped at the simulator's ``rate_hz``) and the controller from the experiment's parameter
files and overrides, turns its events into the schedule of
:func:`sea_core.closed_loop.run_closed_loop` (each from the first tick at or after its
``at``; over ROS a parameter change lands a few ticks later: the service call is answered
between ticks) and runs it. The friction calibration (``tools/calibrate_testbed.py``)
iterates on it; the recorded runs stay the measurement.
"""

from __future__ import annotations

from sea_core.closed_loop import Event, Trace, run_closed_loop, tick_at
from sea_core.controller import DobImpedanceController
from sea_core.params import CONTROLLER_TABLE, controller_from_mapping
from sea_core.simulator import actuator_bank_from_mapping

from .experiment import Experiment, ExperimentError, merged_parameters

__all__ = ['play_offline']

_CONTROLLER_NAMES = {spec.name for spec in CONTROLLER_TABLE}


def _controller_values(experiment: Experiment, simulator_overrides=None) -> tuple[dict, dict]:
    controller = {**merged_parameters(experiment.params_files, 'sea_control_node'),
                  **experiment.controller}
    simulator = {**merged_parameters(experiment.params_files, 'sea_plant_sim_node'),
                 'seed': experiment.seed, **experiment.simulator, **(simulator_overrides or {})}
    model = {name: value for name, value in controller.items()
             if name in _CONTROLLER_NAMES or name.startswith('nominal.')}
    return model, simulator


def play_offline(experiment: Experiment, simulator_overrides=None,
                 duration: float | None = None) -> Trace:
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
    Trace
        :class:`sea_core.closed_loop.Trace`, one sample per tick.

    Raises
    ------
    SeaParameterError
        If a parameter is invalid (the message names it).
    ExperimentError
        If the experiment runs several joints (this loop is one joint's).
    """
    if len(experiment.joints) != 1:
        raise ExperimentError(
            f'{experiment.path}: play_offline runs one joint; this experiment runs '
            f'{len(experiment.joints)} ({", ".join(experiment.joints)}): run it on the nodes '
            '(sea_experiment)')
    model, simulator = _controller_values(experiment, simulator_overrides)
    config = controller_from_mapping(model)
    controller = DobImpedanceController(config)
    # One joint: the bank steps its SimulatedActuator, whose floats the loop reads.
    actuator = actuator_bank_from_mapping(simulator).single
    count = int(round((duration if duration is not None else experiment.duration)
                      / config.period))
    # Each event from the first tick at or after its time, as the lockstep nodes apply it.
    events = [Event(tick_at(e.at, config.period), reference=e.reference,
                    parameters=e.parameters)
              for e in experiment.events if e.reference is not None or e.parameters is not None]
    return run_closed_loop(controller, actuator, count, events)
