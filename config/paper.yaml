# Section IV of the paper: the wheeled mobile robot, z = [y, theta], z_d = [2 sin 2t, 2t],
# m = I = 0.5, L = P = 1, d = [0, sin t, cos t], Lambda = 4I, K = 10I, K_d = 2I, eta = 5.
# eps(t) = eps0 exp(-eps_decay t) (the paper leaves it open; docs/paper-notes.md). SI units throughout.
# `/**/<node>` matches the node in any namespace (ros2 run ... -r __ns:=/robot1).
/**/plant_node:
  ros__parameters:
    system: {type: wmr, mass: 0.5, inertia: 0.5, half_axle: 1.0, wheel_radius: 1.0}
    rate: 1000.0
    odom_rate: 50.0
    publish_clock: false
    wait_for_command: true
    command_timeout: 0.0
    plant:
      method: auto
      substeps: 1
      q0: [0.0, 0.0, 0.0]
      qd0: [0.0, 0.0, 0.0]
      disturbance: {type: paper}

/**/reference_node:
  ros__parameters:
    system: {type: wmr}
    rate: 50.0
    horizon: 0.5
    point_spacing: 0.02
    reference: {type: paper}

/**/smc_node:
  ros__parameters:
    system: {type: wmr, mass: 0.5, inertia: 0.5, half_axle: 1.0, wheel_radius: 1.0}
    controller:
      lambda: [4.0, 4.0]
      smc:
        k: [10.0, 10.0]
        k_d: [2.0, 2.0]
        eta_mode: constant
        eta: 5.0
        bbar: [0.0, 0.0, 0.0, 0.0]
        eps_mode: exponential
        eps0: 0.5
        eps_decay: 0.1
        switching: sign
        boundary_layer: 0.05
      torque_limit: [.inf]
    state_timeout: 0.05
    reference_timeout: 1.5
    effort_topic: ""
