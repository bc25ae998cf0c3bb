description: "plant mass and inertia 30 % above the model, wheel radius 4 % above, the disturbance three times over"
robots:
  wmr_paper: &wmr {plant.system.mass: 0.65, plant.system.inertia: 0.65, plant.system.wheel_radius: 1.04, plant.disturbance.scale: 3.0}
  wmr_lookahead: *wmr
  diffdrive_wheels: &diffdrive {plant.system.mass: 13.0, plant.system.inertia: 0.65, plant.system.wheel_mass: 0.65, plant.system.wheel_inertia: 0.0065, plant.system.wheel_inertia_diameter: 0.00325, plant.system.wheel_radius: 0.052, plant.disturbance.scale: 3.0}
  diffdrive_lookahead: *diffdrive
