"""Start plant_node, smc_node, reference_node (and the recorder) with one parameter file.

    ros2 launch nhsmc_ros nhsmc.launch.py [params:=FILE.yaml] [record:=true] [output:=run.mcap]
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    params = LaunchConfiguration("params")
    sim_time = {"use_sim_time": LaunchConfiguration("use_sim_time")}
    nodes = [
        Node(package="nhsmc_ros", executable=name, name=name, output="screen",
             parameters=[params, sim_time])
        for name in ("plant_node", "smc_node", "reference_node")
    ]
    recorder = Node(package="nhsmc_ros", executable="recorder", name="recorder", output="screen",
                    parameters=[params, sim_time, {"output": LaunchConfiguration("output")}],
                    condition=IfCondition(LaunchConfiguration("record")))
    return LaunchDescription([
        DeclareLaunchArgument(
            "params", description="ROS parameter file of the three nodes",
            default_value=PathJoinSubstitution([FindPackageShare("nhsmc_ros"), "config",
                                                "paper.yaml"])),
        DeclareLaunchArgument("record", default_value="true",
                              description="record every topic to MCAP"),
        DeclareLaunchArgument("output", default_value="nhsmc.mcap",
                              description="MCAP file of the recorder"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="all nodes on /clock (set plant publish_clock)"),
        recorder,
        *nodes,
    ])
