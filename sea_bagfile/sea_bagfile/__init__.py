"""sea_bagfile: rosbag2 bags with MCAP storage, written and read without ROS (no rclpy).

One library under the recorder (``sea_bag``), the analysis (``sea_analysis``) and the bench:

- :mod:`sea_bagfile.definitions`: message definitions and type hashes from the installed
  interface files (``ament_index_python`` only), and the parser of .msg text;
- :mod:`sea_bagfile.layout`: where each field lies in a message's CDR bytes (the one layout
  finder: the columnar reader, the stamps and sea_ros_common's serialized messages use it);
- :mod:`sea_bagfile.bagformat`: QoS profiles and metadata.yaml as rosbag2 on Jazzy writes them;
- :mod:`sea_bagfile.writer`: the bag writer (MCAP, chunked, crash-tolerant);
- :mod:`sea_bagfile.cutfile`: reading the records of a file a crash cut short;
- :mod:`sea_bagfile.stamps`: the leading ``builtin_interfaces/Time`` of CDR bytes;
- :mod:`sea_bagfile.reader`: locating a bag's files, and a file's messages by channel;
- :mod:`sea_bagfile.columnar`: a channel's messages decoded in bulk into numpy arrays.
"""

__version__ = '0.1.0'
