description: "planar tracking: the look-ahead point (b = 0.5 m) on a figure-eight of radius 2 m"
params_file: wmr_figure8.yaml
