# Drive the differential-drive robot with velocity commands, as diff_drive_controller is
# driven (teleop_twist_keyboard, Nav2's controller_server): geometry_msgs/TwistStamped on
# `cmd_vel` (cmd_vel_stamped: false takes Twist, Nav2 Jazzy's default). The outputs are the
# wheel angles (the system's own), so z_d is the wheel speeds of the limited (v, omega)
# integrated. After cmd_vel_timeout without a command the robot decelerates within the limits
# to a stop and holds its pose with torque. Gains: the diffdrive preset's, with K = 1 and
# eta = 5 -> 0.5: near s = 0 the robust term acts as a gain eta^2 / eps on s (12.5 with the
# preset's eta 5, eps 2), which on the wheels' output inertia (about 0.02) is a bandwidth of
# ~900 1/s that 2 periods of loop latency turn into a limit cycle at rest (0.04 m/s offline
# with plant.delay_samples 2, 0.1 m/s with 3; the live loop's latency is 1-3 ms on a busy
# 2-core host). These gains track the limited command within 2 mm/s offline up to 3 samples
# of delay and hold still at rest.
/**/plant_node:
  ros__parameters:
    system: {type: diffdrive}
    plant:
      disturbance: {type: paper}

/**/smc_node:
  ros__parameters:
    system: {type: diffdrive, output: wheels}
    controller:
      smc: {k: [1.0, 1.0], eta: 0.5}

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
