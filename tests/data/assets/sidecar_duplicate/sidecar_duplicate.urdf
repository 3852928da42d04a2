<?xml version="1.0"?>
<!-- A hand-written user asset: an open storage bin (0.20 x 0.16 x 0.08 m), walls as boxes. -->
<robot name="bin">
  <link name="bin">
    <inertial>
      <origin xyz="0 0 0.03"/>
      <mass value="0.4"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.003"/>
    </inertial>
    <visual>
      <geometry><mesh filename="../bin/bin_visual.obj"/></geometry>
      <material name="bin_grey"><color rgba="0.5 0.5 0.55 1"/></material>
    </visual>
    <collision name="floor">
      <origin xyz="0 0 0.005"/>
      <geometry><box size="0.2 0.16 0.01"/></geometry>
    </collision>
    <collision name="wall_front">
      <origin xyz="0.095 0 0.045"/>
      <geometry><box size="0.01 0.16 0.07"/></geometry>
    </collision>
    <collision name="wall_back">
      <origin xyz="-0.095 0 0.045"/>
      <geometry><box size="0.01 0.16 0.07"/></geometry>
    </collision>
    <collision name="wall_left">
      <origin xyz="0 0.075 0.045"/>
      <geometry><box size="0.18 0.01 0.07"/></geometry>
    </collision>
    <collision name="wall_right">
      <origin xyz="0 -0.075 0.045"/>
      <geometry><box size="0.18 0.01 0.07"/></geometry>
    </collision>
  </link>
</robot>
