<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sea_bag</name>
  <version>0.1.0</version>
  <description>sea_record and sea_bag (info, play, replay: ros2 bag's verbs for the stack's bags); sea_record is a recorder of the SEA stack's topics (rosbag2 is not installable from PyPI): serialized messages written with the bag library sea_bagfile as a rosbag2 bag with MCAP storage, laid out as rosbag2 on Jazzy lays it out (ros2 profile, ros2msg schemas with every nested definition, QoS and type hashes in the channel metadata, metadata.yaml version 9).</description>
  <maintainer email="maintainers@sea-stack.invalid">SEA stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sea_msgs</exec_depend>
  <exec_depend>sea_core</exec_depend>
  <exec_depend>sea_ros_common</exec_depend>
  <exec_depend>sea_bagfile</exec_depend>
  <exec_depend>sea_control_node</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
