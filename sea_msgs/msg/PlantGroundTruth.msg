# Ground truth of the simulated SEA plants (eqs. 1-3), published by the simulator only, one entry
# per joint, laid out as sensor_msgs/JointState: entry i of each array belongs to name[i].
std_msgs/Header header  # stamp [s] of the simulation step; frame_id unitless, empty
string[] name  # joint names, unitless
float64[] motor_position  # theta_m, motor side, before the gear [rad]
float64[] motor_velocity  # d theta_m/dt, motor side [rad/s]
float64[] load_position  # theta_L [rad]
float64[] load_velocity  # d theta_L/dt [rad/s]
float64[] spring_torque  # true spring torque tau_k [N*m]
float64[] external_torque  # external torque on the load tau_ext [N*m]
float64[] motor_friction_torque  # friction torque, motor side [N*m]
float64[] output_friction_torque  # friction torque, output (load) side [N*m]
float64[] applied_current  # motor current the plant applied [A]
