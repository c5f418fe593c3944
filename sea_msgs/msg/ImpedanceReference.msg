# Joint impedance references: desired load position and velocity, plus optional feed-forward
# torque, laid out as sensor_msgs/JointState: entry i belongs to name[i].
# An empty name addresses the controller's joints in the order of its `joints` parameter (so
# `{position: [0.05]}` is a reference for a one-joint controller); an empty velocity or
# feedforward_torque means zero for every joint. Joints not named keep their reference.
std_msgs/Header header  # stamp [s] from which the references hold (0: at once); frame_id unitless
string[] name  # joint names, or empty for the controller's joints in order; unitless
float64[] position  # theta_ref [rad]
float64[] velocity  # d theta_ref/dt [rad/s], or empty for 0
float64[] feedforward_torque  # added to the impedance torque [N*m], or empty for 0
