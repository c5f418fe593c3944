# Joint impedance reference: desired load position and velocity, plus optional feed-forward torque.
std_msgs/Header header  # stamp [s] at which the reference holds; frame_id unitless
float64 position  # theta_ref [rad]
float64 velocity  # d theta_ref/dt [rad/s]
float64 feedforward_torque  # added to the impedance torque [N*m], 0 for none
