<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>taskupdate_ros</name>
  <version>0.1.0</version>
  <description>Automated task updates of LTL specifications for heterogeneous robots: per-robot synthesis and peer-to-peer token allocation.</description>
  <maintainer email="dev@taskupdate.invalid">taskupdate_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 (the rclpy transport, the launch files, the viz node) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>nav2_msgs</exec_depend>  <!-- executor: nav2 only (transport/nav2_client.py) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- the core and the CLI (setup.py install_requires) -->
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-jsonschema</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- the dds transport: the Cyclone DDS Python binding (cyclonedds==11.0.1) has no apt package: a pip key -->
  <exec_depend>python3-cyclonedds-pip</exec_depend>
  <!-- optional: RViz for `rviz:=true` -->
  <exec_depend>rviz2</exec_depend>
  <exec_depend>python3-cryptography</exec_depend>
  <exec_depend>python3-nacl</exec_depend>  <!-- libsodium: the fast Ed25519 path (security/ed25519.py) -->
  <exec_depend>python3-aiohttp</exec_depend>  <!-- taskupdate dashboard -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>  <!-- the inner loop: pytest -n 2 test/unit test/protocol -->
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>launch_testing</test_depend>
  <test_depend>launch_testing_ros</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
