<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_em_flight</name>
  <version>0.1.0</version>
  <description>
    The flight launcher of hybrid-em (make flight): starts plant_sim, flight_plan, the energy
    manager and the recorder as separate processes, waits for them in the ROS graph, flies the
    mission in lockstep, injects faults on request and summarises the recorded bag. Also
    launch/flight.launch.py for ros2 launch, and bag_repair for a killed recorder's bag.
  </description>
  <maintainer email="hybrid-em@example.com">hybrid-em maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>hybrid_em_msgs</exec_depend>
  <exec_depend>hybrid_em_ros</exec_depend>
  <exec_depend>hybrid_em_node</exec_depend>
  <exec_depend>plant_sim</exec_depend>
  <!-- launch/flight.launch.py only -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- the hybrid_em core library and rosbags (pip-installed, see README.md) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
