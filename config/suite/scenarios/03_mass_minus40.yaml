description: "plant mass and inertia 40 % below the controller's model"
robots:
  wmr_paper: &wmr {plant.system.mass: 0.3, plant.system.inertia: 0.3}
  wmr_lookahead: *wmr
  diffdrive_wheels: &diffdrive {plant.system.mass: 6.0, plant.system.inertia: 0.3, plant.system.wheel_mass: 0.3, plant.system.wheel_inertia: 0.003, plant.system.wheel_inertia_diameter: 0.0015}
  diffdrive_lookahead: *diffdrive
