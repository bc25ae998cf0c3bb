description: "control at 250 Hz (zero-order hold of 4 ms)"
params: {simulation.rate: 250.0}
