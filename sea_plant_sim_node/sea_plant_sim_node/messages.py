"""The messages of one simulator step, built from the simulated actuator(s).

Apart from the node so that the node and the bench (which writes bags of simulated steps
without DDS) build them one way, without importing the node module. Every float64[] field
is an ``array.array('d')`` the message keeps, filled in place (rclpy takes it without a
check per element).
"""

from __future__ import annotations

from typing import Sequence

from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from sea_core.actuator import SimulatedActuator
from sea_core.actuator_bank import ActuatorBank
from sea_msgs.msg import JointTorque, PlantGroundTruth
from sea_ros_common.interfaces import float_fields

__all__ = ['StepMessages', 'step_messages', 'TRUTH_FIELDS']

#: The ground-truth fields of PlantGroundTruth (GroundTruth's and BankGroundTruth's names).
TRUTH_FIELDS = ('motor_position', 'motor_velocity', 'load_position', 'load_velocity',
                'spring_torque', 'external_torque', 'motor_friction_torque',
                'output_friction_torque', 'applied_current')


class StepMessages:
    """The four messages of a step, made once with the joints' names and filled each step.

    The node publishes them at once (rclpy's publish converts a message when called, so the
    next step may refill it); :func:`step_messages` makes a new set per step.

    Parameters
    ----------
    names : sequence of str, length N, or str
        The joints' names, in the actuator's order (a tuple is stored as is); a str is the
        name of a single joint.
    """

    def __init__(self, names: Sequence[str] | str):
        if isinstance(names, str):
            names = (names,)
        self.messages = joint_state, torque, external, truth = (
            JointState(name=names), JointTorque(name=names), JointTorque(name=names),
            PlantGroundTruth(name=names))
        # Filled in place (float_fields): a 25-joint step had 13 new arrays and setters.
        n = len(names)
        self._measured = float_fields(joint_state, ('position', 'velocity', 'effort'), n)
        torque.torque = joint_state.effort          # the same readings: one array for both
        self._external = float_fields(external, ('torque',), n)[0]
        self._truth = float_fields(truth, TRUTH_FIELDS, n)

    def fill(self, actuator: ActuatorBank | SimulatedActuator, header: Header,
             monitor: bool = True) -> tuple:
        """The messages of the present step of ``actuator`` (see :func:`step_messages`)."""
        joint_state, torque, external, truth = self.messages
        if isinstance(actuator, ActuatorBank) and actuator.single is not None:
            actuator = actuator.single           # one joint: its floats, no arrays of one
        sample = actuator.measurement()
        position, velocity, effort = self._measured
        position[...] = sample.position
        velocity[...] = sample.velocity
        effort[...] = sample.spring_torque
        joint_state.header = header
        torque.header = header
        if not monitor:
            return joint_state, torque, None, None
        ground = actuator.ground_truth()
        self._external[...] = ground.external_torque
        external.header = header
        truth.header = header
        for view, field in zip(self._truth, TRUTH_FIELDS):
            view[...] = getattr(ground, field)
        return self.messages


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
    return StepMessages(names).fill(actuator, header, monitor)
