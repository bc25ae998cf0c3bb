<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>nhsmc_ros</name>
  <version>0.1.0</version>
  <description>Robust sliding-mode trajectory tracking for nonholonomic mechanical systems: plant simulator, reference generator and SMC nodes, MCAP recording, replay and analysis.</description>
  <maintainer email="dev@nhsmc.invalid">nhsmc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- The MCAP reader (`mcap`) and zstd chunks (`zstandard`, a dependency of `mcap`): rosdep
       has no key for either, and mcap-ros2-support (a pip key) is the one that installs them.
       Only the recorder, the player and `nhsmc analyze/replay/recover` import them. -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- Optional: `plant.engine: mujoco` needs MuJoCo (about 200 MB), imported only then. Its
       rosdep key is python3-mujoco-pip (pip install mujoco); it is not a dependency. -->
  <!-- Optional: `nhsmc sweep` on Dask needs dask.distributed, and writes Parquet with pyarrow
       (pip install 'dask[distributed]' pyarrow, the setup.py extra `sweep`); imported only
       then, not dependencies (a sweep with 0 workers runs without Dask). -->

  <test_depend>ament_index_python</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-colcon-common-extensions</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
