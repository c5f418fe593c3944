"""sea_analysis: ``sea_analyze``, the offline analysis of a recorded SEA run.

Reads a rosbag2 bag with MCAP storage without ROS (no rclpy, no ROS graph: the bag library
``sea_bagfile``) and compares the recorded steps with the desired impedance and the
closed-loop model of the paper.

- :mod:`sea_analysis.recorded_run`: a recorded run, from a bag folder or an .mcap file (also one
  a crash cut short);
- :mod:`sea_analysis.segments`: steps, segments, parameters in force and their metrics;
- :mod:`sea_analysis.windows`, :mod:`~sea_analysis.impedance`: Figs. 8-9's hand, a torque chirp;
- :mod:`sea_analysis.report`: metrics.json, report.md with its table, and the plot;
- :mod:`sea_analysis.analyze`: the command line ``sea_analyze``;
- :mod:`sea_analysis.map`: the command line ``sea_map``, the stability and passivity map.
"""

__version__ = '0.1.0'
