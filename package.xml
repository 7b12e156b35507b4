<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ddmr_twin</name>
  <version>0.1.0</version>
  <description>
    Digital twin of a differential-drive mobile robot with casters on sloped ground:
    thesis dynamics model, simulated and CAN-bus drive back-ends, offline studies and
    one ROS 2 node.
  </description>
  <maintainer email="maintainers@users.noreply.example">ddmr_twin developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 client library and interfaces used by ddmr_twin.twin_node -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <!-- launch/ddmr_twin.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- Optional at run time (used only if importable): PyPI has no ros-jazzy tf2_ros wheel,
       so the pip-only venv of requirements.txt runs without it. -->
  <exec_depend>tf2_ros</exec_depend>

  <!-- Python libraries, by rosdep key (ros/rosdistro rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-cantools-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- Optional at run time: without numba the model runs the same code as plain Python. -->
  <exec_depend>python3-numba</exec_depend>
  <!-- Parallel calibration and design studies (ddmr_twin/parallel.py): Dask distributed.
       rosdistro has no key for it (checked against rosdep/python.yaml and base.yaml):
       install Debian/Ubuntu python3-distributed with apt, or PyPI dask[distributed] with
       pip (requirements-noros.txt). Without it, --workers 1 runs as before and more
       workers or --scheduler report the missing package. -->
  <!-- MCAP logging. rosdistro has no python3-mcap key; its key mcap-ros2-support is a pip
       key (PyPI mcap-ros2-support, which pulls in PyPI mcap). -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- Reading rosbag2 sqlite3 and ROS 1 bags (replay, calibrate): the pip key of PyPI
       rosbags. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- The built-in Foxglove server (foxglove.enabled): rosdistro has no key for PyPI
       foxglove-sdk; install it with pip (requirements-noros.txt). Without it the node runs
       and reports the missing package when foxglove.enabled is true. -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- the WebSocket client of the Foxglove server tests -->
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
