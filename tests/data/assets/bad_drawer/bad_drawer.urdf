<?xml version="1.0"?>
<!-- Bad input: the slide joint has no <limit>. -->
<robot name="bad_drawer">
  <link name="frame">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision name="frame_box"><origin xyz="0 0 0.05"/><geometry><box size="0.2 0.2 0.1"/></geometry></collision>
  </link>
  <link name="tray">
    <inertial><mass value="0.2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <collision name="tray_box"><origin xyz="0 0 0.12"/><geometry><box size="0.18 0.18 0.02"/></geometry></collision>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="frame"/>
    <child link="tray"/>
    <axis xyz="1 0 0"/>
  </joint>
</robot>
