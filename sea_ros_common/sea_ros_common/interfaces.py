"""Topic names and QoS profiles of the SEA stack, in one place for both nodes.

Names are relative (no leading ``/``), so ``-r __ns:=/left_hip`` moves all of them; only
``/clock`` and ``/diagnostics`` are absolute, as ROS defines them.

QoS: every topic of the control loop is reliable, keep-last. In lockstep a lost command or
measurement would stall a step until the timeout. A reliable keep-last writer still drops
what a slow reader has not acknowledged once its history is full, so the depth (1000 samples,
0.2 s at 5 kHz) is what lets a recorder or a test on a busy 2-core machine keep every sample:
at 100 a recorder lost samples when three test runs shared the 2 cores.
"""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

__all__ = ['JOINT_STATES', 'SPRING_TORQUE', 'MOTOR_CURRENT_COMMAND', 'CONTROLLER_STATE',
           'IMPEDANCE_REFERENCE', 'EXTERNAL_TORQUE', 'GROUND_TRUTH', 'CLOCK', 'DIAGNOSTICS',
           'LOOP_QOS', 'REFERENCE_QOS', 'REFERENCE_SUBSCRIPTION_QOS', 'CLOCK_QOS']

JOINT_STATES = 'joint_states'                 # sensor_msgs/JointState
SPRING_TORQUE = 'spring_torque'               # sea_msgs/JointTorque
MOTOR_CURRENT_COMMAND = 'motor_current_command'  # sea_msgs/MotorCurrentCommand
CONTROLLER_STATE = 'controller_state'         # sea_msgs/ControllerState
IMPEDANCE_REFERENCE = 'impedance_reference'   # sea_msgs/ImpedanceReference
EXTERNAL_TORQUE = 'external_torque'           # sea_msgs/JointTorque
GROUND_TRUTH = '~/ground_truth'               # sea_msgs/PlantGroundTruth (private)
CLOCK = '/clock'                              # rosgraph_msgs/Clock
DIAGNOSTICS = '/diagnostics'                  # diagnostic_msgs/DiagnosticArray

#: Measurements, commands, per-tick state.
LOOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: References are few and each matters: a publisher keeps them for late joiners (a recorder
#: started after the first reference still gets it).
REFERENCE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The controller's subscription: volatile, so that it matches what ``ros2 topic pub``
#: offers by default (its 'default' profile: reliable, volatile, keep-last 10); a
#: transient-local subscription is incompatible with a volatile publisher and the message
#: never arrives. A transient-local publisher still matches it: a runner that must deliver a
#: reference published ahead waits for the match first (``publisher.get_subscription_count()``).
REFERENCE_SUBSCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                        reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.VOLATILE)
#: /clock: reliable so both rclpy's best-effort time source and a reliable recorder match;
#: as deep as the loop's topics so that a lagging recorder keeps every tick of it too.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

