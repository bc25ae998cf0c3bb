# Drive the differential-drive robot with velocity commands, as diff_drive_controller is
# driven (teleop_twist_keyboard, Nav2's controller_server): geometry_msgs/TwistStamped on
# `cmd_vel` (cmd_vel_stamped: false takes Twist, Nav2 Jazzy's default). The outputs are the
# wheel angles (the system's own), so z_d is the wheel speeds of the limited (v, omega)
# integrated. After cmd_vel_timeout without a command the robot decelerates within the limits
# to a stop and holds its pose with torque. Gains: the diffdrive preset.
/**/plant_node:
  ros__parameters:
    system: {type: diffdrive}
    plant:
      disturbance: {type: paper}

/**/smc_node:
  ros__parameters:
    system: {type: diffdrive, output: wheels}

/**/reference_node:
  ros__parameters:
    system: {type: diffdrive, output: wheels}
    cmd_vel_stamped: true
    cmd_vel_timeout: 0.5
    reference:
      type: navigation
      max_velocity: [0.5, 1.0]
      max_acceleration: [0.5, 2.0]
      max_jerk: [5.0, 20.0]
