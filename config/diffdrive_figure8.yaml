# The differential-drive robot (11 kg, wheels 0.1 m, track 0.4 m) following a figure-eight in
# the plane: outputs z = [x, y] of the look-ahead point b = 0.2 m ahead of the axle
# (system.output: lookahead). The gains act on forces (N) of an 11 kg robot, hence K = 100;
# a saturation boundary layer of 0.02 m/s keeps the wheel torques smooth, |tau| <= 20 N m.
# Disturbance d = [0, sin t, cos t, 0, 0] (N, N m); z_d: a lemniscate of radius 1 m, one loop
# in 10 s (up to 0.63 m/s).
# `nhsmc simulate --params config/diffdrive_figure8.yaml --json`: max_cross_track_after_settle
# and final_position_error both below 1 cm (test/test_cli_simulate.py).
/**/plant_node:
  ros__parameters:
    system: {type: diffdrive}
    plant:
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
