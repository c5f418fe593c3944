"""The messages of one simulator step, built from a :class:`sea_core.actuator.SimulatedActuator`.

Apart from the node so that the node and the bench (which writes bags of simulated steps
without DDS) build them one way, without importing the node module.
"""

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from sea_core.actuator import SimulatedActuator
from sea_msgs.msg import PlantGroundTruth, SpringTorque

__all__ = ['step_messages']


def step_messages(actuator: SimulatedActuator, header: Header, joint_name: str,
                  monitor: bool = True) -> tuple:
    """The messages of one step: what the sensors read and what really happened.

    Parameters
    ----------
    monitor : bool
        False: only the two messages that close the loop (the others are None).

    Returns
    -------
    tuple
        ``(JointState, SpringTorque, WrenchStamped, PlantGroundTruth)``, all with ``header``:
        the joint's position [rad], velocity [rad/s] and spring torque as effort [N*m]; the
        spring torque [N*m]; the external torque about the joint axis as torque.z [N*m]; the
        ground truth.
    """
    sample = actuator.measurement()
    loop = (JointState(header=header, name=[joint_name], position=[sample.position],
                       velocity=[sample.velocity], effort=[sample.spring_torque]),
            SpringTorque(header=header, torque=sample.spring_torque))
    if not monitor:
        return loop + (None, None)
    truth = actuator.ground_truth()
    external = WrenchStamped(header=header)
    external.wrench.torque.z = truth.external_torque
    return (*loop,
            external,
            PlantGroundTruth(
                header=header, motor_position=truth.motor_position,
                motor_velocity=truth.motor_velocity, load_position=truth.load_position,
                load_velocity=truth.load_velocity, spring_torque=truth.spring_torque,
                external_torque=truth.external_torque,
                motor_friction_torque=truth.motor_friction_torque,
                output_friction_torque=truth.output_friction_torque,
                applied_current=truth.applied_current))
