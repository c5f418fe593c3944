<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sea_bagfile</name>
  <version>0.1.0</version>
  <description>The SEA stack's bag library, free of ROS (no rclpy, no message package): rosbag2 bags with MCAP storage as Jazzy lays them out (metadata.yaml version 9, ros2 profile, ros2msg schemas), written and read; files a crash cut short read up to their last complete chunk; leading stamps decoded from the CDR bytes; and a columnar reader that decodes a channel's fixed-layout messages in bulk into numpy arrays (mcap-ros2-support for any other).</description>
  <maintainer email="maintainers@sea-stack.invalid">SEA stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- mcap and mcap-ros2-support are on PyPI only: rosdep keys python3-mcap-pip and
       python3-mcap-ros2-support-pip. -->
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
