<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>plant_sim</name>
  <version>0.1.0</version>
  <description>
    Plant simulation of a hybrid-electric aircraft for the energy manager: publishes the aircraft
    state and /clock every sample interval of simulated time and applies the power-split
    setpoints, in lockstep or free-running; the physics (prediction model or point-mass dynamics
    with model mismatch and sensor noise) is the ROS-free hybrid_em core library.
  </description>
  <maintainer email="hybrid-em@example.com">hybrid-em maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>hybrid_em_msgs</exec_depend>
  <!-- message conversions, QoS, parameter tables, main() -->
  <exec_depend>hybrid_em_ros</exec_depend>
  <!-- the hybrid_em core library (pip-installed, see README.md) needs these -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
