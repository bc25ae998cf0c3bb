# The differential-drive robot with wheel angles (q = [x, y, theta, phi_r, phi_l], 3 constraints),
# outputs z = [phi_r, phi_l] (the wheel angles, as Sarkar, Yun and Kumar). Same law (14).
# `/**/<node>` matches the node in any namespace (ros2 run ... -r __ns:=/robot1).
/**/plant_node:
  ros__parameters:
    system: {type: diffdrive}
    rate: 1000.0
    odom_rate: 50.0
    plant: {disturbance: {type: paper}}

/**/reference_node:
  ros__parameters:
    system: {type: diffdrive}
    rate: 50.0
    horizon: 0.5
    point_spacing: 0.02
    reference:
      type: sinusoid
      amplitude: [6.0, 3.0]
      frequency: [0.25, 0.25]

/**/smc_node:
  ros__parameters:
    system: {type: diffdrive}
    controller:
      lambda: [4.0, 4.0]
      k: [5.0, 5.0]
      k_d: [2.0, 2.0]
      eta: 5.0
      switching: saturation
      boundary_layer: 0.5
      eps_mode: constant
      eps0: 2.0
      torque_limit: [20.0, 20.0]
    state_timeout: 0.05
    reference_timeout: 1.5
