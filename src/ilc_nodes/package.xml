<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ilc_nodes</name>
  <version>0.1.0</version>
  <description>ROS 2 nodes of ilc-ros (learner, pulse_server, trial_logger, replay) and the ilc command line.</description>
  <maintainer email="maintainers@ilc-ros.org">ilc-ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ilc_core</exec_depend>
  <exec_depend>sim_plants</exec_depend>
  <exec_depend>ilc_msgs</exec_depend>
  <exec_depend>ilc_topics</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip: mcap zstandard lz4 foxglove-sdk dask distributed -->
  <!-- (no rosdep keys: install with pip, pinned in requirements/common.txt; docs/install.md) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
