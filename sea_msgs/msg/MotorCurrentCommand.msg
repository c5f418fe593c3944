# Motor current commands from the SEA controller to the motor drivers (or the simulator), one per
# joint, laid out as sensor_msgs/JointState: current[i] belongs to name[i].
std_msgs/Header header  # stamp [s] of the sample the commands answer; frame_id unitless, empty
string[] name  # joint names, unitless
float64[] current  # motor current command i_m [A]
