<!-- The diffdrive robot as nhsmc_ros's MuJoCo plant generates it from its parameters (`nhsmc model`). Edit a copy and give it as plant.model_file: the base body, the wheel joints and the actuators are found by name. -->
<mujoco model="diffdrive">
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.0005" integrator="implicitfast" cone="elliptic" impratio="10" noslip_iterations="0" />
  <default>
    <geom solref="0.01 1" />
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1" condim="1" friction="1 0 0" />
    <body name="base_link" pos="0 0 0.05">
      <freejoint name="root" />
      <inertial pos="0.05 0 -0.05" mass="10" diaginertia="0.25 0.25 0.5" />
      <geom name="chassis" type="box" size="0.12 0.12 0.005000000000000001" contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1" />
      <geom name="caster_front" type="sphere" size="0.0125" pos="0.2 0 -0.037500000000000006" condim="1" rgba="0.3 0.3 0.3 1" />
      <geom name="caster_rear" type="sphere" size="0.0125" pos="-0.2 0 -0.035500000000000004" condim="1" rgba="0.3 0.3 0.3 1" />
      <body name="wheel_right" pos="0 -0.2 0">
        <joint name="wheel_right_joint" type="hinge" axis="0 1 0" />
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.0025 0.005 0.0025" />
        <geom name="wheel_right_tyre" type="sphere" size="0.05" condim="3" friction="1 0 0" rgba="0.1 0.1 0.1 1" />
      </body>
      <body name="wheel_left" pos="0 0.2 0">
        <joint name="wheel_left_joint" type="hinge" axis="0 1 0" />
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.0025 0.005 0.0025" />
        <geom name="wheel_left_tyre" type="sphere" size="0.05" condim="3" friction="1 0 0" rgba="0.1 0.1 0.1 1" />
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="wheel_right" joint="wheel_right_joint" gear="1" />
    <motor name="wheel_left" joint="wheel_left_joint" gear="1" />
  </actuator>
</mujoco>
