description: "|tau| <= 21.2 N m: 60 % of the peak torque of the paper's sign law (35.3 N m)"
params_file: paper.yaml
params: {controller.torque_limit: [21.2]}
