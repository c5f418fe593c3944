"""ROS 2 wiring of the SEA plant simulator: will hold the simulator node, which steps the sea_core plant model on motor current commands and publishes the sensor readings and the ground truth."""
