description: "plant mass and inertia 40 % above the controller's model"
robots:
  wmr_paper: &wmr {plant.system.mass: 0.7, plant.system.inertia: 0.7}
  wmr_lookahead: *wmr
  diffdrive_wheels: &diffdrive {plant.system.mass: 14.0, plant.system.inertia: 0.7, plant.system.wheel_mass: 0.7, plant.system.wheel_inertia: 0.007, plant.system.wheel_inertia_diameter: 0.0035}
  diffdrive_lookahead: *diffdrive
