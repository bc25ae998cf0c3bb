description: "the differential-drive robot with wheel angles (its preset: sinusoidal z_d, |tau| <= 20 N m)"
params_file: diffdrive.yaml
