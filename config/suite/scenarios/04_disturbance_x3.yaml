description: "the paper's disturbance three times over: d = 3 [0, sin t, cos t]"
params: {plant.disturbance.scale: 3.0}
