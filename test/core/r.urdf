<robot name="r">
  <link name="base_link">
    <inertial><origin xyz="0.05 0 -0.05"/><mass value="10"/><inertia ixx="0.25" iyy="0.25" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.2 0 -0.0375"/><geometry><sphere radius="0.0125"/></geometry></collision>
    <collision><origin xyz="-0.2 0 -0.0355"/><geometry><sphere radius="0.0125"/></geometry></collision>
  </link>
  <link name="wheel_r"><inertial><mass value="0.5"/><inertia ixx="0.0025" iyy="0.005" izz="0.0025" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <link name="wheel_l"><inertial><mass value="0.5"/><inertia ixx="0.0025" iyy="0.005" izz="0.0025" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <joint name="right_joint" type="continuous"><parent link="base_link"/><child link="wheel_r"/><origin xyz="0 -0.2 0"/><axis xyz="0 1 0"/></joint>
  <joint name="left_joint" type="continuous"><parent link="base_link"/><child link="wheel_l"/><origin xyz="0 0.2 0"/><axis xyz="0 1 0"/></joint>
</robot>
