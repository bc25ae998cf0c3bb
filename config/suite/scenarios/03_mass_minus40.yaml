description: "plant mass and inertia 40 % below the controller's model (0.3 kg, 0.3 kg m^2)"
params_file: paper.yaml
params: {plant.system.mass: 0.3, plant.system.inertia: 0.3}
