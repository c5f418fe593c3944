<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sea_analysis</name>
  <version>0.1.0</version>
  <description>sea_analyze: offline analysis of a recorded SEA run (a rosbag2 bag with MCAP storage, read without ROS: no rclpy, no ROS graph). Finds the steps of the run, measures rise time, overshoot, settling time, steady-state error and the error to the desired impedance (eqs. 12-13) per segment, puts the closed-loop model (eqs. 14-15) beside them, and writes metrics.json, report.md and a plot laid out like the paper's Fig. 5.</description>
  <maintainer email="maintainers@sea-stack.invalid">SEA stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>sea_core</exec_depend>
  <exec_depend>sea_bagfile</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-control</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
