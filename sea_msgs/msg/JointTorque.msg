# Torques about the joint axes of N SEAs at one instant, laid out as sensor_msgs/JointState:
# torque[i] belongs to name[i]. Carried by spring_torque (the spring deflection sensors,
# tau_k = k (theta_m/N - theta_L), eq. (3)) and external_torque (tau_ext on the loads).
std_msgs/Header header  # stamp [s] of the measurement; frame_id unitless, empty
string[] name  # joint names, unitless
float64[] torque  # torque about each joint axis [N*m]
