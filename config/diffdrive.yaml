# The differential-drive robot with wheel angles (q = [x, y, theta, phi_r, phi_l], 3 constraints),
# outputs z = [phi_r, phi_l] (the wheel angles, as Sarkar, Yun and Kumar). Same law (14).
# `system.type: diffdrive` alone gives every node this system's defaults (its preset: a
# sinusoidal z_d, K = 5, a saturation boundary layer 0.5, constant eps 2, |tau| <= 20 N m),
# the same as `nhsmc simulate --system diffdrive`; `ros2 param describe` shows them.
# `/**/<node>` matches the node in any namespace (ros2 run ... -r __ns:=/robot1).
/**/plant_node:
  ros__parameters:
    system: {type: diffdrive}

/**/smc_node:
  ros__parameters:
    system: {type: diffdrive}

/**/reference_node:
  ros__parameters:
    system: {type: diffdrive}
