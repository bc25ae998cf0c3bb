description: "4096-tick wheel encoders, wheel speeds differenced over 1 ms (a quantum of 1.5 rad/s), read through the model-aided Kalman filter"
only: [diffdrive_wheels, diffdrive_lookahead]
params:
  plant.noise: {q_step: [0.0, 0.0, 0.0, 0.0015339807878856412, 0.0015339807878856412], qd_difference: 1}
  # positions only (q' differenced is not used); a wheel's quantum / sqrt(12)
  controller.estimator: {type: kalman, q_std: [1.0e-5, 1.0e-5, 1.0e-5, 4.428e-4, 4.428e-4], bias_drift: [10.0]}
