<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>airmotor_sim</name>
  <version>0.1.0</version>
  <description>
    ROS 2 simulation of an N-vane pneumatic air motor (after Luo, Wang et al.,
    WCE 2008), for developing pneumatic speed controllers against a faithful
    motor model.
  </description>
  <maintainer email="maintainer@example.com">airmotor_sim maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- The description (urdf/airmotor.urdf.xacro) and the launch file's
       description:=true / ros2_control:=true. robot_state_publisher and ros2_control
       (controller_manager, joint_state_topic_hardware_interface and the controllers)
       are used where they are installed, so they are not dependencies. -->
  <exec_depend>xacro</exec_depend>
  <!-- ros2 launch, which runs launch/airmotor.launch.py -->
  <exec_depend>ros2launch</exec_depend>
  <!-- rosbags (pure-Python rosbag2 reader/writer) has no rosdep key:
       install it with pip (pinned in requirements.txt; see README.md).
       numba (optional, the compiled fast path) likewise, and foxglove-sdk (optional,
       the Foxglove WebSocket server of live_view: pip install foxglove-sdk==0.30.3),
       and dask's distributed (optional, the scheduler option: sweeps and tuning on a dask
       cluster, docs/cluster.md). -->

  <test_depend>python3-pytest</test_depend>
  <!-- pytest.ini sets a per-test timeout -->
  <test_depend>python3-pytest-timeout</test_depend>
  <!-- The tests drive the managed node's lifecycle_msgs services and parse the processed
       description with urdf_parser_py (rosdep key urdfdom_py). -->
  <test_depend>lifecycle_msgs</test_depend>
  <test_depend>urdfdom_py</test_depend>
  <!-- The WebSocket client that talks to live_view as the Foxglove app does. -->
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
