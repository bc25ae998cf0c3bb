description: "measurement noise: sigma 1 mm / 1 mrad on q, 0.01 m/s / 0.01 rad/s on q' (seed 3)"
params_file: paper.yaml
params:
  plant.noise: {q_std: [0.001], qd_std: [0.01], seed: 3}
