<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fps_coords</name>
  <version>0.1.0</version>
  <description>
    Coordinate system of a robotic Focal Plane System (SDSS-V FPS): ICRS, observed, field,
    focal plane, wok, tangent, positioner and guide-camera frames, forward and inverse, and the
    ROS 2 node suite (pointing, field, robot, guider, design) that runs it on topics.
  </description>
  <maintainer email="fps-coords@example.org">fps_coords developers</maintainer>
  <license>BSD-3-Clause</license>

  <!-- ROS packages imported by fps_coords, fps_msgs_py and launch_scripts (grep of the imports). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <!-- Python libraries: rosdistro keys where they exist... -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- ...and pip-backed keys that ros/rosdistro lacks, defined in rosdep/fps_coords.yaml. -->
  <exec_depend>python3-pyerfa-pip</exec_depend>
  <exec_depend>python3-astropy-iers-data-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>mcap-ros2-support</test_depend>
  <test_depend>domain_coordinator</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
