"""ROS glue shared by the SEA nodes: parameters from sea_core's tables, topic names, QoS."""
