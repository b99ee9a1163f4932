<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vivride_ros</name>
  <version>0.1.0</version>
  <description>Live ride-comfort estimates and traffic advisories for long-span bridges in vortex-induced vibration.</description>
  <maintainer email="maintainers@vivride.dev">vivride maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- The ROS packages vivride_ros imports (tests/test_packaging.py checks them against the
       code; the Python ones are in pyproject.toml). -->
  <depend>rclpy</depend>
  <depend>builtin_interfaces</depend>
  <depend>diagnostic_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>lifecycle_msgs</depend>
  <depend>rcl_interfaces</depend>
  <depend>rosgraph_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>vivride_msgs</depend>
  <exec_depend>ament_index_python</exec_depend>

  <!-- The Python packages of pyproject.toml's dependencies, by rosdep key. No rosdep key
       exists for: mcap, zstandard, lz4, distributed, pyarrow (ros/rosdistro
       rosdep/python.yaml and base.yaml, August 2026); scripts/setup.sh installs them, with
       everything else, from requirements.lock. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <!-- What the tests import beyond the above: ROS packages, and the Python packages of
       pyproject.toml's `test` extra by rosdep key. No rosdep key exists for: playwright, colcon-*
       (the tools of a colcon workspace, which has them already). -->
  <test_depend>std_msgs</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-packaging</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>mcap-ros2-support</test_depend>
  <test_depend>python-duckdb-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
