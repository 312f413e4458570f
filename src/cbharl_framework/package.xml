<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cbharl_framework</name>
  <version>0.1.0</version>
  <description>The cbharl project's framework: settings declared once with their ranges, atomic result files, bounded input readers, the numba compile cache, the ROS environment, and the ROS plumbing of every node (start-up, parameters, the container, writers, the graph's names and QoS).</description>

  <maintainer email="maintainers@cbharl.dev">cbharl maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
