# The gains of law (14) on the Section IV robot (config/paper.yaml, sign switching, eta 5) under
# five times the paper's disturbance: K against K_d (both times the identity), judged by the
# tracking error and by the torque's total variation per second (the chattering the actuators
# see).
# `nhsmc sweep config/sweeps/paper_gain_map.yaml --plot`
name: paper gain map K x K_d
base: ../paper.yaml
params:
  simulation.duration: 10.0
  metrics.settle_s: 3.0
  plant.disturbance.scale: 5.0
grid:
  controller.smc.k: {start: 0.5, stop: 50.0, num: 30, log: true}
  controller.smc.k_d: {start: 0.05, stop: 10.0, num: 30, log: true}
metrics:
  - {name: max_abs_e_after_settle, tolerance: 0.01}
  - {name: chattering_tv_per_s, tolerance: 200.0}
plot: {x: controller.smc.k, y: controller.smc.k_d}
