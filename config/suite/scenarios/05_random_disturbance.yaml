description: "band-limited random disturbance: RMS 1 per coordinate below 5 Hz (seed 7)"
params:
  plant.disturbance: {type: random, std: 1.0, cutoff: 5.0, seed: 7}
