<?xml version="1.0"?>
<package format="3">
  <name>pam_sim</name>
  <version>0.1.0</version>
  <description>Plant simulation, experiments, figures, the pam-arm CLI and the sim / trajectory / valve-driver nodes.</description>
  <maintainer email="pam_arm@example.com">pam_arm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>pam_model</exec_depend>
  <exec_depend>pam_controller</exec_depend>
  <exec_depend>pam_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- pam-arm record/report use the pure-Python `rosbags` library (pip install rosbags); it has
       no rosdep key, so it is not declared here -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
