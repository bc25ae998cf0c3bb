# ros2_control controllers for config/robot/diffbot.urdf driven by nhsmc_ros's smc_node
# (config/robot/diffbot.yaml): the controller manager at 1 kHz, joint_state_broadcaster
# publishing `joint_states` (the wheel angles and velocities smc_node reads), and a
# JointGroupEffortController whose `joints` order is smc_node's command_joints: smc_node
# publishes its torques on `effort_controller/commands` (std_msgs/Float64MultiArray).
# The pose on `odom` comes from your robot's localisation or base driver (robot_localization,
# a motion-capture bridge); diff_drive_controller's odometry needs the wheels' velocity
# command interfaces, which the effort controller's robot does not give it.
controller_manager:
  ros__parameters:
    update_rate: 1000
    thread_priority: 50
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    effort_controller:
      type: effort_controllers/JointGroupEffortController

joint_state_broadcaster:
  ros__parameters:
    joints: [left_wheel_joint, right_wheel_joint]
    interfaces: [position, velocity, effort]

effort_controller:
  ros__parameters:
    joints: [left_wheel_joint, right_wheel_joint]
