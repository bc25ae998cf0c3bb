description: "plant mass and inertia 40 % above the controller's model (0.7 kg, 0.7 kg m^2)"
params_file: paper.yaml
params: {plant.system.mass: 0.7, plant.system.inertia: 0.7}
