<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_studies</name>
  <version>0.1.0</version>
  <description>The study's recomputations run as parameter sweeps: Section 2.5's guideway figures (Figs. 3-17: reference formulas, configs, metrics, independent checks, the plan, verdicts, figures, summary) and the design toolkit's gain sweeps in the time domain (no rclpy).</description>
  <maintainer email="maglev-sim@example.org">maglev-sim maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>maglev_sim</exec_depend>
  <exec_depend>maglev_control</exec_depend>
  <exec_depend>maglev_bringup</exec_depend>
  <exec_depend>maglev_numeric</exec_depend>
  <exec_depend>maglev_sweeps</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
