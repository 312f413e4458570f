<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cbharl_bringup</name>
  <version>0.1.0</version>
  <description>The bringup of the cbharl graph: cbharl-launch, which starts the simulator, the retrieval service and the learners (or every node in one container), supervises and respawns them, watches the graph, and writes the run's results.</description>

  <maintainer email="maintainers@cbharl.dev">cbharl maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>cbharl_framework</exec_depend>
  <exec_depend>cbharl_msgs</exec_depend>
  <exec_depend>cbharl_sim</exec_depend>
  <exec_depend>cbharl_cbr</exec_depend>
  <exec_depend>cbharl_agents</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
