<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ilc_topics</name>
  <version>0.1.0</version>
  <description>The topic contract of ilc-ros shared by plants, device drivers and the learner: topic names, QoS profiles, float64[] field conversion and Trial/Feedforward validation.</description>
  <maintainer email="maintainers@ilc-ros.org">ilc-ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ilc_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
