<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_bench</name>
  <version>0.1.0</version>
  <description>Benchmarks of the maglev loop (scripts/bench_loop.py): the naive baseline loop and the floor (a bare ping-pong), the project's graph and numeric loop measured beside them, the per-step micro costs, the table, the verdicts and the figure.</description>
  <maintainer email="maglev-sim@example.org">maglev-sim maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>maglev_msgs</exec_depend>
  <exec_depend>maglev_sim</exec_depend>
  <exec_depend>maglev_control</exec_depend>
  <exec_depend>maglev_bringup</exec_depend>
  <exec_depend>maglev_numeric</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-websockets</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
