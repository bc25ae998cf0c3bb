# The paper's Section IV scenario (config/paper.yaml) on MuJoCo physics. Its torques need a
# friction coefficient of 14 in the first 0.1 s (docs/mujoco.md): no floor has that, and
# without a limit the first 0.3 s make MuJoCo unstable. Here the torque is limited to 2 N m
# and the tyres grip with mu 20: it tracks (max |e| after 3 s 0.010, against 0.0045 on the
# exact plant with the same limit). At mu 1.4 it slips and recovers; below that it is lost.
# `nhsmc simulate --params config/mujoco_paper.yaml`; `nhsmc demo --params` the same.
/**/plant_node:
  ros__parameters:
    system: {type: wmr}
    plant:
      engine: mujoco
      friction: [20.0, 0.0, 0.0]
      disturbance: {type: paper}

/**/reference_node:
  ros__parameters:
    system: {type: wmr}
    reference: {type: paper}

/**/smc_node:
  ros__parameters:
    system: {type: wmr}
    controller:
      torque_limit: [2.0]
