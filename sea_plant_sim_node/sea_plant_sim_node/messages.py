"""The messages of one simulator step, built from the simulated actuator(s).

Apart from the node so that the node and the bench (which writes bags of simulated steps
without DDS) build them one way, without importing the node module. Each message is kept
serialized (:class:`sea_ros_common.cdr.FixedLayout`): a step writes the numbers and the
stamp into its bytes, which the node publishes as they are.
"""

from __future__ import annotations

import functools
from typing import Sequence

from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from sea_core.actuator import SimulatedActuator
from sea_core.actuator_bank import ActuatorBank
from sea_msgs.msg import JointTorque, PlantGroundTruth
from sea_ros_common.cdr import FixedLayout

__all__ = ['StepMessages', 'step_messages', 'TRUTH_FIELDS']

#: The ground-truth fields of PlantGroundTruth (GroundTruth's and BankGroundTruth's names).
TRUTH_FIELDS = ('motor_position', 'motor_velocity', 'load_position', 'load_velocity',
                'spring_torque', 'external_torque', 'motor_friction_torque',
                'output_friction_torque', 'applied_current')
_MEASURED = ('position', 'velocity', 'effort')


class StepMessages:
    """The four messages of a step, laid out once with the joints' names and filled each step.

    Parameters
    ----------
    names : sequence of str, length N, or str
        The joints' names, in the actuator's order; a str is the name of a single joint.
    """

    def __init__(self, names: Sequence[str] | str):
        if isinstance(names, str):
            names = (names,)
        zeros = [0.0] * len(names)
        self.layouts = (
            FixedLayout(JointState(name=names, **{f: zeros for f in _MEASURED}), _MEASURED),
            FixedLayout(JointTorque(name=names, torque=zeros), ('torque',)),
            FixedLayout(JointTorque(name=names, torque=zeros), ('torque',)),
            FixedLayout(PlantGroundTruth(name=names, **{f: zeros for f in TRUTH_FIELDS}),
                        TRUTH_FIELDS))

    def fill(self, actuator: ActuatorBank | SimulatedActuator, monitor: bool = True) -> tuple:
        """The present step of ``actuator`` written into the layouts (stamps not written).

        Returns
        -------
        tuple of FixedLayout
            ``(joint_states, spring_torque, external_torque, ground_truth)``, the last two
            None when not ``monitor`` (see :func:`step_messages` for the contents).
        """
        joint_state, torque, external, truth = self.layouts
        if isinstance(actuator, ActuatorBank) and actuator.single is not None:
            actuator = actuator.single           # one joint: its floats, no arrays of one
        sample = actuator.measurement()
        position, velocity, effort = joint_state.views
        position[...] = sample.position
        velocity[...] = sample.velocity
        effort[...] = sample.spring_torque
        torque.views[0][...] = sample.spring_torque
        if not monitor:
            return joint_state, torque, None, None
        ground = actuator.ground_truth()
        external.views[0][...] = ground.external_torque
        for view, field in zip(truth.views, TRUTH_FIELDS):
            view[...] = getattr(ground, field)
        return self.layouts


@functools.lru_cache(maxsize=8)
def _step_messages(names: tuple) -> StepMessages:
    # Laid out once per set of names (a layout is found by serializing probes).
    return StepMessages(names)


def step_messages(actuator: ActuatorBank | SimulatedActuator, header: Header,
                  names: Sequence[str], monitor: bool = True) -> tuple:
    """The messages of one step: what the sensors read and what really happened.

    Parameters
    ----------
    actuator : ActuatorBank or SimulatedActuator
        The N simulated joints (a SimulatedActuator is one joint).
    header : std_msgs/Header
        Stamp of the step, given to all four messages (frame_id is empty).
    names : sequence of str, length N, or str
        The joints' names, in the actuator's order; a str is the name of a single joint.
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
    stamp = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
    out = []
    for layout in _step_messages((names,) if isinstance(names, str) else tuple(names)).fill(
            actuator, monitor):
        if layout is not None:
            layout.set_stamp(stamp)
        out.append(None if layout is None else layout.message())
    return tuple(out)
