"""sea_bag: ``sea_record``, the SEA stack's recorder, writing rosbag2 bags with MCAP storage.

- :mod:`sea_bag.definitions`: complete message definitions and type hashes from the
  installed interface files;
- :mod:`sea_bag.bagformat`: QoS profiles and metadata.yaml as rosbag2 on Jazzy writes them;
- :mod:`sea_bag.writer`: the bag writer (MCAP, chunked, crash-tolerant), no ROS needed;
- :mod:`sea_bag.recorder`: the ``sea_recorder`` node and ``sea_record``'s ``main``.
"""

__version__ = '0.1.0'
