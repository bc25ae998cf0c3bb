description: "measurement noise: sigma 1 mm / 1 mrad on q, 0.01 m/s / 0.01 rad/s on q' (seed 3), read through the model-aided Kalman filter"
params:
  plant.noise: {q_std: [0.001], qd_std: [0.01], seed: 3}
  # what these sensors need: their noise, and how fast the unknown acceleration drifts
  controller.estimator: {type: kalman, q_std: [0.001], qd_std: [0.01], bias_drift: [1.73]}
