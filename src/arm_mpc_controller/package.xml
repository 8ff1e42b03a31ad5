<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>arm_mpc_controller</name>
  <version>0.1.0</version>
  <description>MPC (paper eqs. 5-8, OSQP), Jacobian-transpose and damped-least-squares IK baselines, and the base-motion predictor.</description>
  <maintainer email="maintainers@usv-arm.invalid">USV arm stabilisation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>usv_arm_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-osqp</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- the oracle reads its bag with the player's reader -->
  <exec_depend>usv_motion_player</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
