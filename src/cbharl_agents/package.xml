<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cbharl_agents</name>
  <version>0.1.0</version>
  <description>Learning agents of the CB-HAQL reproduction (Q-learning, HAQL, CB-HAQL; pure core) and their ROS 2 nodes.</description>

  <maintainer email="maintainers@cbharl.dev">cbharl maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>cbharl_framework</exec_depend>
  <exec_depend>cbharl_msgs</exec_depend>
  <exec_depend>cbharl_sim</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
