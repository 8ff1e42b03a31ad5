<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>usv_arm_common</name>
  <version>0.1.0</version>
  <description>The Kinova Gen3 7-DoF model (URDF, kinematics, dynamics, limits, joint lag), rotations, geodesy, base-motion samples and node plumbing that every package shares.</description>
  <maintainer email="maintainers@usv-arm.invalid">USV arm stabilisation maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- node_utils: parameters, QoS, stamps, diagnostics (imported by the nodes only; the model needs none) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <!-- joint_state_batch: the lockstep sim's joint-state batch -->
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- PyPI-only dependency (no rosdep key): installed from requirements.txt -->
  <exec_depend>python3-pymap3d</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
