<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ilc_core</name>
  <version>0.1.0</version>
  <description>Pure-Python ILC maths: lifted models, learning laws, stable inversion, Q-filters, pulse design. Never imports rclpy.</description>
  <maintainer email="maintainers@ilc-ros.org">ilc-ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip: casadi cvxpy clarabel threadpoolctl -->
  <!-- (no rosdep keys: install with pip, pinned in requirements/common.txt; docs/install.md) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
