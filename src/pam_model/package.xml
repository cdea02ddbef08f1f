<?xml version="1.0"?>
<package format="3">
  <name>pam_model</name>
  <version>0.1.0</version>
  <description>Physics of pneumatic artificial muscles and planar arms (no rclpy).</description>
  <maintainer email="pam_arm@example.com">pam_arm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
