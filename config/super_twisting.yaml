# The recommended law (docs/control.md): super-twisting on s,
#   u = mu (-K s - s eta^2 / (||s|| eta + eps) - k1 |s|^(1/2) sign(s) + v),  v' = -k2 sign(s),
# with a constant eps (a continuous law for all time) and gains in acceleration units: mu is the
# controller's model's output inertia (det Mbar(0))^(1/p)), so that this one set means the same
# on every robot and output. It sets only the controller: give it after the robot's own file,
#   ros2 run nhsmc_ros smc_node --ros-args --params-file config/diffdrive_figure8.yaml \
#     --params-file config/super_twisting.yaml
#   nhsmc simulate --params config/diffdrive_figure8.yaml --params config/super_twisting.yaml
# (alone: the defaults, the Section IV robot and reference). `nhsmc compare` measures it against
# each robot's own law (14) in every scenario.
/**/smc_node:
  ros__parameters:
    controller:
      law: super_twisting
      gain_units: acceleration
      smc:
        k: [6.0]
        eta: 10.0
        eps_mode: constant
        eps0: 0.5
      super_twisting: {k1: [6.0], k2: [30.0], linear_term: true, robust_term: true}
