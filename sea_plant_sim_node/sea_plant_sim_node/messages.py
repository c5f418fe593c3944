"""The messages of one simulator step, built from the simulated actuator(s).

Apart from the node so that the node and the bench (which writes bags of simulated steps
without DDS) build them one way, without importing the node module. Every array goes into
the message as an ``array.array('d')``, which rclpy takes without a check per element.
"""

from __future__ import annotations

import array
from typing import Sequence

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from sea_core.actuator import SimulatedActuator
from sea_core.actuator_bank import ActuatorBank
from sea_msgs.msg import JointTorque, PlantGroundTruth

__all__ = ['step_messages', 'TRUTH_FIELDS']

#: The ground-truth fields of PlantGroundTruth (GroundTruth's and BankGroundTruth's names).
TRUTH_FIELDS = ('motor_position', 'motor_velocity', 'load_position', 'load_velocity',
                'spring_torque', 'external_torque', 'motor_friction_torque',
                'output_friction_torque', 'applied_current')


def _doubles(values) -> array.array:
    # One joint's float or N joints' array, as the float64[] field's own type.
    if isinstance(values, np.ndarray):
        out = array.array('d')
        out.frombytes(np.ascontiguousarray(values, dtype=float).tobytes())
        return out
    return array.array('d', (values,))


def step_messages(actuator: ActuatorBank | SimulatedActuator, header: Header,
                  names: Sequence[str], monitor: bool = True) -> tuple:
    """The messages of one step: what the sensors read and what really happened.

    Parameters
    ----------
    actuator : ActuatorBank or SimulatedActuator
        The N simulated joints (a SimulatedActuator is one joint).
    header : std_msgs/Header
        Stamp of the step (frame_id empty); shared by all four messages.
    names : sequence of str, length N, or str
        The joints' names, in the actuator's order (a tuple is stored as is); a str is the
        name of a single joint.
    monitor : bool
        False: only the two messages that close the loop (the others are None).

    Returns
    -------
    tuple
        ``(JointState, JointTorque, JointTorque, PlantGroundTruth)``: the joints' positions
        [rad], velocities [rad/s] and spring torques as effort [N*m]; the measured spring
        torques on ``spring_torque`` [N*m]; the external torques about the joint axes on
        ``external_torque`` [N*m]; the ground truth. Entry i of every array is ``names[i]``.
    """
    if isinstance(names, str):
        names = (names,)
    if isinstance(actuator, ActuatorBank) and actuator.single is not None:
        actuator = actuator.single           # one joint: its floats, no arrays of one
    sample = actuator.measurement()
    effort = _doubles(sample.spring_torque)
    loop = (JointState(header=header, name=names, position=_doubles(sample.position),
                       velocity=_doubles(sample.velocity), effort=effort),
            JointTorque(header=header, name=names, torque=effort))
    if not monitor:
        return loop + (None, None)
    truth = actuator.ground_truth()
    return (*loop,
            JointTorque(header=header, name=names, torque=_doubles(truth.external_torque)),
            PlantGroundTruth(header=header, name=names,
                             **{field: _doubles(getattr(truth, field))
                                for field in TRUTH_FIELDS}))
