<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_em_node</name>
  <version>0.1.0</version>
  <description>
    Supervisory energy manager of a hybrid-electric aircraft as ROS 2 nodes: the flight plan
    (guidance profile and service), the shrinking-horizon MPC energy manager, and a rosbag2
    recorder; thin adapters over the ROS-free hybrid_em core library.
  </description>
  <maintainer email="hybrid-em@example.com">hybrid-em maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>hybrid_em_msgs</exec_depend>
  <!-- message conversions, QoS, parameter tables, main(), crash-safe bags -->
  <exec_depend>hybrid_em_ros</exec_depend>
  <!-- Not rosdep keys, installed with pip from the repository root (make venv does it): the core
       library `hybrid_em` (pip install -e .) and `rosbags`, which the recorder writes with. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
