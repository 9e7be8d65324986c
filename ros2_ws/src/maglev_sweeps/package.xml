<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_sweeps</name>
  <version>0.1.0</version>
  <description>Parameter sweeps of the numeric loop on dask.distributed: axes and points, the resumable store, execution, the table (Parquet/CSV), figures, the Markdown summary, the ROS 2 check (no rclpy of its own).</description>
  <maintainer email="maglev-sim@example.org">maglev-sim maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>maglev_sim</exec_depend>
  <exec_depend>maglev_analysis</exec_depend>
  <exec_depend>maglev_bringup</exec_depend>
  <exec_depend>maglev_numeric</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-filelock</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
