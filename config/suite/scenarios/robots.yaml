# The robots and outputs `nhsmc compare` runs each condition of this folder on: a scenario is
# `<robot>/<condition>` (diffdrive_lookahead/mass_plus40), the robot's parameter file with the
# condition's parameters on top. The file's law (14) gains are the `sign` baseline's.
robots:
  wmr_paper:
    description: "the Section IV robot on its outputs (y, theta), the paper's reference and disturbance d = [0, sin t, cos t], 1 kHz"
    params_file: paper.yaml
  wmr_lookahead:
    description: "the Section IV robot's look-ahead point (b = 0.5 m) on a figure-eight of radius 2 m"
    params_file: wmr_figure8.yaml
  diffdrive_wheels:
    description: "the differential-drive robot on its wheel angles (its preset: sinusoidal z_d, |tau| <= 20 N m)"
    params_file: diffdrive.yaml
  diffdrive_lookahead:
    description: "the differential-drive robot's look-ahead point (b = 0.2 m) on a figure-eight of radius 1 m, |tau| <= 20 N m"
    params_file: diffdrive_figure8.yaml
