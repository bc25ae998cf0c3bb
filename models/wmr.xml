<!-- The wmr robot as nhsmc_ros's MuJoCo plant generates it from its parameters (`nhsmc model`). Edit a copy and give it as plant.model_file: the base body, the wheel joints and the actuators are found by name. -->
<mujoco model="wmr">
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.0005" integrator="implicitfast" cone="elliptic" impratio="10" noslip_iterations="0" />
  <default>
    <geom solref="0.01 1" />
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1" condim="1" friction="1 0 0" />
    <body name="base_link" pos="0 0 1">
      <freejoint name="root" />
      <inertial pos="0 0 -1" mass="0.49" diaginertia="0.24374583333333333 0.24374583333333333 0.48749166666666666" />
      <geom name="chassis" type="box" size="0.6 0.6 0.1" contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1" />
      <geom name="caster_front" type="sphere" size="0.25" pos="1 0 -0.748" condim="1" rgba="0.3 0.3 0.3 1" />
      <geom name="caster_rear" type="sphere" size="0.25" pos="-1 0 -0.748" condim="1" rgba="0.3 0.3 0.3 1" />
      <body name="wheel_1" pos="0 -1 0">
        <joint name="wheel_1_joint" type="hinge" axis="0 1 0" />
        <inertial pos="0 0 0" mass="0.005" diaginertia="0.0012541666666666667 0.0025 0.0012541666666666667" />
        <geom name="wheel_1_tyre" type="sphere" size="1" condim="3" friction="1 0 0" rgba="0.1 0.1 0.1 1" />
      </body>
      <body name="wheel_2" pos="0 1 0">
        <joint name="wheel_2_joint" type="hinge" axis="0 1 0" />
        <inertial pos="0 0 0" mass="0.005" diaginertia="0.0012541666666666667 0.0025 0.0012541666666666667" />
        <geom name="wheel_2_tyre" type="sphere" size="1" condim="3" friction="1 0 0" rgba="0.1 0.1 0.1 1" />
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="wheel_1" joint="wheel_1_joint" gear="1" />
    <motor name="wheel_2" joint="wheel_2_joint" gear="1" />
  </actuator>
</mujoco>
