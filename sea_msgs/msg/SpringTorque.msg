# Spring torque measured by the SEA's spring deflection sensor.
std_msgs/Header header  # stamp [s] of the measurement; frame_id unitless
float64 torque  # measured spring torque tau_k = k (theta_m/N - theta_L), eq. (3) [N*m]
