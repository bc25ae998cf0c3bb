# The SMC driving config/robot/diffbot.urdf through its ros2_control interfaces only, on the
# look-ahead figure-eight: it reads the wheel joints from `joint_states` (as
# joint_state_broadcaster publishes them) and the pose from `odom`, and commands the wheels
# through a JointGroupEffortController named effort_controller (diffbot_controllers.yaml).
# The system.* parameters are what `nhsmc model --from-urdf config/robot/diffbot.urdf` says.
#   your robot:  ros2 launch nhsmc_ros nhsmc.launch.py params:=diffbot.yaml plant:=false
#   try it here: ros2 launch nhsmc_ros nhsmc.launch.py params:=diffbot.yaml
# (plant_node then plays the robot: interface robot, 4096-count encoders, wheel odometry.)
/**/plant_node:
  ros__parameters:
    system: {type: diffdrive, mass: 8.5, inertia: 0.33041176470588235,
             com_offset: 0.03529411764705883, wheel_mass: 0.5, wheel_inertia: 0.004,
             wheel_inertia_diameter: 0.002, half_axle: 0.2, wheel_radius: 0.05}
    wheel_joints: [right_wheel_joint, left_wheel_joint]
    interface: robot
    command_joints: [left_wheel_joint, right_wheel_joint]
    command_topic: effort_controller/commands
    encoder_ticks: 4096
    plant:
      disturbance: {type: paper}

/**/smc_node:
  ros__parameters:
    system: {type: diffdrive, mass: 8.5, inertia: 0.33041176470588235,
             com_offset: 0.03529411764705883, wheel_mass: 0.5, wheel_inertia: 0.004,
             wheel_inertia_diameter: 0.002, half_axle: 0.2, wheel_radius: 0.05,
             output: lookahead, lookahead_distance: 0.2}
    wheel_joints: [right_wheel_joint, left_wheel_joint]
    state_source: robot
    odom_frame: odom
    base_frame: base_link
    effort_topic: effort_controller/commands
    command_joints: [left_wheel_joint, right_wheel_joint]
    controller:
      lambda: [4.0, 4.0]
      smc:
        k: [100.0, 100.0]
        k_d: [10.0, 10.0]
        eta: 5.0
        eps_mode: exponential
        eps0: 0.5
        switching: saturation
        boundary_layer: 0.02
      # what a 0.05 m wheel pushes through a tyre of mu 1 under half of 9.5 kg is 2.3 N m: a
      # larger torque spins the wheel, and wheel odometry takes the spin for motion (a start at
      # 20 N m left the odometry 0.22 rad off in heading on MuJoCo)
      torque_limit: [2.0]

/**/reference_node:
  ros__parameters:
    system: {type: diffdrive, output: lookahead, lookahead_distance: 0.2}
    reference: {type: figure8, radius: 1.0, frequency: [0.1], center: [0.0, 0.0]}
