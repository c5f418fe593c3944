"""sea_bag: the SEA stack's bags on the ROS graph: ``sea_record`` and ``ros2 bag``'s verbs.

The nodes subscribe, publish and time; the bag format, the reader, the writer and the
definitions lookup are the ROS-free library ``sea_bagfile`` (which the analysis uses without
rclpy).

- :mod:`sea_bag.recorder`: the ``sea_recorder`` node and ``sea_record``'s ``main``.
- :mod:`sea_bag.cli`: ``sea_bag VERB``, importing only the verb that runs.
- :mod:`sea_bag.info`: ``sea_bag info``, what ``ros2 bag info`` prints.
- :mod:`sea_bag.play` and :mod:`sea_bag.player`: ``sea_bag play``, its options and plan, and
  the ``rosbag2_player`` node with its services.
- :mod:`sea_bag.replay` and :mod:`sea_bag.replay_report`: ``sea_bag replay``, a recorded run
  fed through a fresh ``sea_control_node``, and the comparison of its commands.
"""

__version__ = '0.1.0'
