"""ROS-free numerical core of the SEA stack: parameters, plant (eqs. 1-3), DOB controller
(Fig. 4), closed-loop model (eqs. 12-15), the simulated actuators and their amplifiers
(sea_core.simulator)."""

__all__ = []
