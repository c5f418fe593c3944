# State of the SEA impedance + DOB controllers at one tick, one entry per joint, laid out as
# sensor_msgs/JointState (entry i of each array belongs to name[i]); the fields per joint are
# those of control_msgs/SingleDOFState's spirit, in the paper's terms.
std_msgs/Header header  # stamp [s] of the control tick; frame_id unitless, empty
float64 time_step  # period since the previous tick, common to all joints [s]
string[] name  # joint names, unitless
float64[] reference_position  # theta_ref [rad]
float64[] reference_velocity  # d theta_ref/dt [rad/s]
float64[] position  # measured load position theta_L [rad]
float64[] velocity  # measured load velocity d theta_L/dt [rad/s]
float64[] spring_torque  # measured spring torque tau_k [N*m]
float64[] position_error  # theta_ref - theta_L [rad]
float64[] impedance_torque  # output of I(s), eq. (11), plus feed-forward [N*m]
float64[] disturbance_estimate  # DOB disturbance estimate d_hat [N*m]
float64[] torque_command  # torque command after the DOB, tau_d [N*m]
float64[] current_command  # motor current command after the limit [A]
float64[] current_unlimited  # motor current command before the limit [A]
bool[] saturated  # true when the current limit clipped current_command, unitless
bool[] dob_enabled  # true when the DOB is in the loop, unitless
float64[] kpi  # impedance stiffness gain Kpi [N*m/rad]
float64[] kdi  # impedance damping gain Kdi [N*m*s/rad]
