description: "|tau| at most 60 % of the peak torque of the robot's own sign law in its nominal scenario"
robots:
  wmr_paper: {controller.torque_limit: [21.2]}  # of 35.3 N m
  wmr_lookahead: {controller.torque_limit: [6.3]}  # of 10.6 N m
  diffdrive_wheels: {controller.torque_limit: [12.0]}  # of 20 N m (the preset's limit, hit)
  diffdrive_lookahead: {controller.torque_limit: [1.6]}  # of 2.63 N m
