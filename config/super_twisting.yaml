# The recommended law (docs/control.md) on the Section IV robot: super-twisting on s,
# u = -K s - s eta^2 / (||s|| eta + eps) - k1 |s|^(1/2) sign(s) + v, v' = -k2 sign(s), with a
# constant eps (a continuous law for all time). Plant, reference and disturbance as
# config/paper.yaml; `nhsmc compare` measures it against the paper's sign law in every scenario.
# For the differential-drive robot keep its own gains (`system.type: diffdrive`: k1 0.37,
# k2 2.9 and eps 2 are its defaults) and set only `controller.law: super_twisting`.
/**/plant_node:
  ros__parameters:
    system: {type: wmr}
    plant:
      disturbance: {type: paper}

/**/reference_node:
  ros__parameters:
    system: {type: wmr}
    reference: {type: paper}

/**/smc_node:
  ros__parameters:
    system: {type: wmr}
    controller:
      law: super_twisting
      lambda: [4.0, 4.0]
      smc:
        k: [10.0, 10.0]
        eta: 5.0
        eps_mode: constant
        eps0: 0.25
      super_twisting: {k1: [9.0], k2: [70.0], linear_term: true, robust_term: true}
