description: "a one-sample measurement delay (1 ms): the controller acts on q(t - 1 ms)"
params: {plant.delay_samples: 1}
