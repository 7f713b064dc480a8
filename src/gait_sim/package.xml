<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gait_sim</name>
  <version>0.1.0</version>
  <description>Simulated walkers with exact ground truth (synthetic walker, mocap loaders) and the bundled-bag generator. Used by tests and evaluation, never by the runtime.</description>
  <maintainer email="gait@example.org">gait developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>gait_msgs</exec_depend>
  <exec_depend>gait_common</exec_depend>
  <exec_depend>gait_fitter</exec_depend>
  <exec_depend>gait_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
