# Follow a nav_msgs/Path in the plane: the differential-drive robot with the look-ahead
# output (z = [x, y] of the point b = 0.2 m ahead of the axle) and reference.type navigation.
# reference_node holds the robot's pose until a Path arrives on `plan` (frame odom): poses
# with stamps are reached at their times; poses without (all stamps zero, as Nav2's planners
# publish) are driven at path_speed within the limits. The axle midpoint drives the path, the
# robot stops and holds at its end; a new path is spliced in where the reference is. A
# velocity command on `cmd_vel` takes over (teleop.yaml). Gains as diffdrive_figure8.yaml.
/**/plant_node:
  ros__parameters:
    system: {type: diffdrive}
    plant:
      disturbance: {type: paper}

/**/smc_node:
  ros__parameters:
    system: {type: diffdrive, output: lookahead, lookahead_distance: 0.2}
    controller:
      smc:
        k: [100.0, 100.0]
        k_d: [10.0, 10.0]
        eps_mode: exponential
        eps0: 0.5
        switching: saturation
        boundary_layer: 0.02
      torque_limit: [20.0]

/**/reference_node:
  ros__parameters:
    system: {type: diffdrive, output: lookahead, lookahead_distance: 0.2}
    frame_id: odom
    reference:
      type: navigation
      path_speed: 0.3
      max_velocity: [0.5, 1.0]
      max_acceleration: [0.5, 2.0]
      max_jerk: [5.0, 20.0]
      splice_time: 1.0
