"""Start plant_node, smc_node, reference_node (and the recorder) with one parameter file.

    ros2 launch nhsmc_ros nhsmc.launch.py [params:=FILE.yaml] [more_params:=FILE.yaml]
        [record:=true] [output:=run.mcap]
        [overwrite:=false] [use_sim_time:=false] [namespace:=robot1] [realtime:=true]
        [plant:=true]

The nodes and their parameters are decided by nhsmc_ros.launch_plan (tested without launch).
When any node exits, the launch ends, saying which and why (the others would wait for it).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.logging import get_logger
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = ("params", "more_params", "use_sim_time", "record", "output", "overwrite",
             "namespace", "realtime", "plant")


def _nodes(context):
    from nhsmc_ros.launch_plan import launch_plan

    from nhsmc_ros.launch_plan import exit_reason

    plan = launch_plan(**{name: LaunchConfiguration(name).perform(context)
                          for name in ARGUMENTS})
    def on_exit(event, context, name):
        if context.is_shutdown:  # stopping already (Ctrl-C, or another node's exit)
            return []
        reason = exit_reason(name, event.returncode)
        get_logger("launch").error(reason)
        return [Shutdown(reason=reason)]

    actions = []
    for p in plan:
        node = Node(package="nhsmc_ros", executable=p.executable, name=p.executable,
                    namespace=p.namespace, output="screen", parameters=p.parameters)
        actions += [node, RegisterEventHandler(OnProcessExit(
            target_action=node,
            on_exit=lambda event, context, name=p.executable: on_exit(event, context, name)))]
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument(
            "params", description="ROS parameter file of the nodes (must exist)",
            default_value=PathJoinSubstitution([FindPackageShare("nhsmc_ros"), "config",
                                                "paper.yaml"])),
        DeclareLaunchArgument("more_params", default_value="",
                              description="a second parameter file over params for every "
                                          "node, e.g. the package's config/super_twisting.yaml "
                                          "(the recommended law)"),
        DeclareLaunchArgument("record", default_value="true",
                              description="record every topic to MCAP"),
        DeclareLaunchArgument("output", default_value="",
                              description="MCAP file of the recorder ('' = "
                                          "nhsmc_<date>-<time>.mcap); an existing file is "
                                          "refused unless overwrite:=true"),
        DeclareLaunchArgument("overwrite", default_value="false",
                              description="let the recorder replace an existing output file"),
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
        DeclareLaunchArgument("plant", default_value="true",
                              description="start plant_node; false: drive your own robot "
                                          "(state_source robot: its joint_states and odom in, "
                                          "effort commands out; README: Your own robot)"),
        OpaqueFunction(function=_nodes),
    ])
