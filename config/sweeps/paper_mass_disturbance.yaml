# The Section IV robot (config/paper.yaml) with a wrong mass in the plant (the controller's
# model keeps 0.5 kg) and the paper's disturbance d = [0, sin t, cos t] scaled, for the paper's
# sign law against the recommended super-twisting law (config/suite/laws.yaml).
# 2 laws x 25 masses x 50 scales = 2,500 runs of 10 s: `nhsmc sweep config/sweeps/paper_mass_disturbance.yaml --plot`
name: paper mass x disturbance scale
description: plant mass (model 0.5 kg) against the scale of the paper's disturbance, sign vs super-twisting
base: ../paper.yaml
params:
  simulation.duration: 10.0
  metrics.settle_s: 3.0
laws: [sign, super_twisting]
grid:
  plant.system.mass: {start: 0.1, stop: 2.5, num: 25}
  plant.disturbance.scale: {start: 0.0, stop: 49.0, num: 50}
metrics:
  - {name: max_abs_e_after_settle, tolerance: 0.01}
  - {name: chattering_tv_per_s}
plot: {x: plant.system.mass, y: plant.disturbance.scale}
