"""ROS 2 wiring of the SEA controller: will hold the controller node, which turns messages and parameters into sea_core calls and publishes the motor current command and the controller state."""
