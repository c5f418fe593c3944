<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sea_control_node</name>
  <version>0.1.0</version>
  <description>ROS 2 node running the SEA impedance + disturbance-observer controller of sea_core: spring torque and joint state in, motor current command and controller state out.</description>
  <maintainer email="maintainers@sea-stack.invalid">SEA stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sea_msgs</exec_depend>
  <exec_depend>sea_core</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sea_ros_common</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
