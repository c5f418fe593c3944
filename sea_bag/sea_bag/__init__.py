"""sea_bag: ``sea_record``, the SEA stack's recorder node, writing rosbag2 bags with MCAP storage.

The node subscribes and times; the bag format, the writer and the definitions lookup are the
ROS-free library ``sea_bagfile`` (which the analysis uses without rclpy).

- :mod:`sea_bag.recorder`: the ``sea_recorder`` node and ``sea_record``'s ``main``.
"""

__version__ = '0.1.0'
