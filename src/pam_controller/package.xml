<?xml version="1.0"?>
<package format="3">
  <name>pam_controller</name>
  <version>0.1.0</version>
  <description>AFFTSMC / ABFTSMC control laws for the PAM arm and the controller node.</description>
  <maintainer email="pam_arm@example.com">pam_arm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>pam_model</exec_depend>
  <exec_depend>pam_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
