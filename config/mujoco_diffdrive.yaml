# The differential-drive robot's figure-eight (config/diffdrive_figure8.yaml) on MuJoCo physics:
# the plant is the generated MJCF model (`nhsmc mjcf --params this file` prints it), the
# constraints hold only as far as wheel-floor friction does (sliding friction 1.0, a rubber tyre
# on a dry floor). The plant publishes `slip` (lateral and each wheel's longitudinal slip, m/s);
# `nhsmc analyze` reports it next to the tracking metrics. Needs the mujoco package.
# `nhsmc simulate --params config/mujoco_diffdrive.yaml`; `nhsmc demo --params` the same.
/**/plant_node:
  ros__parameters:
    system: {type: diffdrive}
    plant:
      engine: mujoco
      friction: [1.0, 0.0, 0.0]
      mujoco: {max_wheel_speed: 100.0}
      disturbance: {type: paper}

/**/smc_node:
  ros__parameters:
    system: {type: diffdrive, output: lookahead, lookahead_distance: 0.2}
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
      torque_limit: [20.0]

/**/reference_node:
  ros__parameters:
    system: {type: diffdrive, output: lookahead, lookahead_distance: 0.2}
    reference: {type: figure8, radius: 1.0, frequency: [0.1], center: [0.0, 0.0]}
