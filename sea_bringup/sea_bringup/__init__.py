"""Brings the SEA stack up without ros2 launch: processes, a client node, demo, benchmark."""
