# Motor current command from the SEA controller to the motor driver (or the simulator).
std_msgs/Header header  # stamp [s] of the control tick it was computed in; frame_id unitless
float64 current  # motor current command i_m [A]
