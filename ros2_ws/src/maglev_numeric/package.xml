<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_numeric</name>
  <version>0.1.0</version>
  <description>The numeric path of maglev runs: the graph's control loop (maglev_sim.runner) with the controller classes called in process, no DDS and no rclpy; the run's arrays in memory, or a run directory and bag like a graph run's.</description>
  <maintainer email="maglev-sim@example.org">maglev-sim maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>maglev_msgs</exec_depend>
  <exec_depend>maglev_sim</exec_depend>
  <exec_depend>maglev_control</exec_depend>
  <exec_depend>maglev_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
