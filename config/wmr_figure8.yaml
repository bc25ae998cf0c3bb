# The Section IV robot following a figure-eight in the plane: outputs z = [x, y] of the
# look-ahead point b = 0.5 m ahead of the axle (system.output: lookahead), so x is regulated
# too and R(q) is regular for every heading. The paper's gains and disturbance d = [0, sin t,
# cos t]; z_d: a lemniscate of radius 2 m, one loop in 10 s (up to 1.8 m/s).
# `nhsmc simulate --params config/wmr_figure8.yaml --json`: max_cross_track_after_settle and
# final_position_error both below 1 cm (test/test_cli_simulate.py).
/**/plant_node:
  ros__parameters:
    system: {type: wmr}
    plant:
      disturbance: {type: paper}

/**/smc_node:
  ros__parameters:
    system: {type: wmr, output: lookahead, lookahead_distance: 0.5}
    controller:
      lambda: [4.0, 4.0]
      smc:
        k: [10.0, 10.0]
        k_d: [2.0, 2.0]
        eta: 5.0
        switching: sign

/**/reference_node:
  ros__parameters:
    system: {type: wmr, output: lookahead, lookahead_distance: 0.5}
    reference: {type: figure8, radius: 2.0, frequency: [0.1], center: [0.0, 0.0]}
