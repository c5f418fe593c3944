"""sea_analysis: ``sea_analyze``, the offline analysis of a recorded SEA run.

Reads a rosbag2 bag with MCAP storage without ROS (no rclpy, no ROS graph: the bag library
``sea_bagfile``) and compares the recorded steps with the desired impedance and the
closed-loop model of the paper.

- :mod:`sea_analysis.bag`: open a bag folder or an .mcap file, decode the topics the
  analysis needs into numpy arrays (also from a file a crash cut short);
- :mod:`sea_analysis.segments`: the run's steps and segments, the controller parameters in
  force, and the metrics of each segment (pure numpy and python-control);
- :mod:`sea_analysis.report`: metrics.json, report.md with its table, and the plot;
- :mod:`sea_analysis.analyze`: the command line ``sea_analyze``;
- :mod:`sea_analysis.map`: the command line ``sea_map``, the stability and passivity map over
  the impedance gains (the numerics in :mod:`sea_core.stability_map`).
"""

__version__ = '0.1.0'
