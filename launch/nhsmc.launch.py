"""Start plant_node, smc_node, reference_node (and the recorder) with one parameter file.

    ros2 launch nhsmc_ros nhsmc.launch.py [params:=FILE.yaml] [record:=true] [output:=run.mcap]
        [use_sim_time:=false] [namespace:=robot1] [realtime:=true]

The nodes and their parameters are decided by nhsmc_ros.launch_plan (tested without launch).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = ("params", "use_sim_time", "record", "output", "namespace", "realtime")


def _nodes(context):
    from nhsmc_ros.launch_plan import launch_plan

    plan = launch_plan(**{name: LaunchConfiguration(name).perform(context)
                          for name in ARGUMENTS})
    return [Node(package="nhsmc_ros", executable=p.executable, name=p.executable,
                 namespace=p.namespace, output="screen", parameters=p.parameters)
            for p in plan]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument(
            "params", description="ROS parameter file of the nodes (must exist)",
            default_value=PathJoinSubstitution([FindPackageShare("nhsmc_ros"), "config",
                                                "paper.yaml"])),
        DeclareLaunchArgument("record", default_value="true",
                              description="record every topic to MCAP"),
        DeclareLaunchArgument("output", default_value="",
                              description="MCAP file of the recorder ('' = "
                                          "nhsmc_<date>-<time>.mcap); an existing file is "
                                          "refused"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="the plant publishes /clock and the other nodes "
                                          "run on it"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of every node and topic (e.g. robot1)"),
        DeclareLaunchArgument("realtime", default_value="true",
                              description="plant_node and smc_node at SCHED_FIFO priority "
                                          "(their thread_priority, 50 by default) when "
                                          "permitted, else a warning naming the fix; false: "
                                          "normal priority"),
        OpaqueFunction(function=_nodes),
    ])
