<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_em_ros</name>
  <version>0.1.0</version>
  <description>
    What the hybrid-em nodes share: QoS profiles, message conversions to and from the hybrid_em
    core, parameter tables (ParamSpec), the nodes' main(), and crash-safe rosbag2 bag writing
    and repair. A library: it holds no node.
  </description>
  <maintainer email="hybrid-em@example.com">hybrid-em maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>hybrid_em_msgs</exec_depend>
  <!-- Not rosdep keys, installed with pip from the repository root (make venv does it): the core
       library `hybrid_em` (pip install -e .) and `rosbags`, which recording.py writes with. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
