<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sea_bringup</name>
  <version>0.1.0</version>
  <description>Brings the SEA stack up as a user would, without ros2 launch (not installable from PyPI): node processes found through the ament index, a client node for topics and the parameter services, the lockstep demo (sea_demo) and the benchmark (sea_bench).</description>
  <maintainer email="maintainers@sea-stack.invalid">SEA stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>sea_msgs</exec_depend>
  <exec_depend>sea_core</exec_depend>
  <exec_depend>sea_ros_common</exec_depend>
  <exec_depend>sea_control_node</exec_depend>
  <exec_depend>sea_plant_sim_node</exec_depend>
  <exec_depend>sea_bagfile</exec_depend>
  <exec_depend>sea_bag</exec_depend>
  <exec_depend>sea_analysis</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <!-- sea_foxglove: foxglove-sdk from PyPI (requirements.txt; no rosdep key), and the
       independent client of its tests, websockets (rosdep: python3-websockets). -->
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
