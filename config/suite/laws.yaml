# The laws `nhsmc compare` runs on every scenario of config/suite/scenarios/, each with one set of
# gains for all of them (no per-scenario tuning). A law sets only controller.* parameters: on
# top of a scenario's parameter file they select the law (the other gains are that file's: the
# `sign` baseline is each robot's own law (14)). `recommended` is the law the README recommends,
# config/super_twisting.yaml as shipped; docs/control.md explains the figures.
recommended: super_twisting
baseline: sign
laws:
  sign:
    description: "law (14) as in the paper: sign switching, eta = 5"
    params: {controller.law: smc, controller.smc.switching: sign}
  saturation:
    description: "law (14) with a boundary layer: saturation, width 0.05"
    params: {controller.law: smc, controller.smc.switching: saturation, controller.smc.boundary_layer: 0.05}
  tanh:
    description: "law (14) with a boundary layer: tanh, width 0.05"
    params: {controller.law: smc, controller.smc.switching: tanh, controller.smc.boundary_layer: 0.05}
  adaptive:
    description: "law (14) with the bound eta learned on-line (Remark 5), sign switching"
    params: {controller.law: smc, controller.smc.switching: sign, controller.smc.eta_mode: adaptive}
  super_twisting:
    description: "super-twisting on s with -K s and the eta^2 term of (14), constant eps, gains in acceleration units (config/super_twisting.yaml)"
    params_file: super_twisting.yaml
  pid:
    description: "per-output PID (kp 40, ki 20, kd 10), as joint_trajectory_controller's effort interface"
    params: {controller.law: pid}
  computed_torque:
    description: "computed-torque PD on the controller's model (kp 40, kd 14), no robust term"
    params: {controller.law: computed_torque}
