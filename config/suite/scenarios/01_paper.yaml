description: "Section IV: the paper's robot, reference, disturbance d = [0, sin t, cos t], 1 kHz"
params_file: paper.yaml
