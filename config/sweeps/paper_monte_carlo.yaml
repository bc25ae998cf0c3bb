# Monte Carlo on the Section IV robot (config/paper.yaml): every physical parameter of the plant
# off by up to +-40 % (the controller's model keeps the nominal ones) and a band-limited random
# disturbance (RMS 1 per coordinate, below 5 Hz, its own seed per run) instead of the paper's,
# for the paper's sign law and the recommended super-twisting law on the same 1,000 draws.
# `nhsmc sweep config/sweeps/paper_monte_carlo.yaml --plot`
name: paper Monte Carlo, +-40 % plant parameters, random disturbance
base: ../paper.yaml
params:
  simulation.duration: 10.0
  metrics.settle_s: 3.0
  plant.disturbance.type: random
  plant.disturbance.std: 1.0
laws: [sign, super_twisting]
monte_carlo:
  samples: 1000
  seed: 2026
  params:
    plant.system.mass: {relative: 0.4}
    plant.system.inertia: {relative: 0.4}
    plant.system.half_axle: {relative: 0.4}
    plant.system.wheel_radius: {relative: 0.4}
    plant.disturbance.seed: {integers: [0, 1000000]}
metrics:
  - {name: max_abs_e_after_settle, tolerance: 0.01}
  - {name: rms_e, tolerance: 0.005}
  - {name: chattering_tv_per_s}
