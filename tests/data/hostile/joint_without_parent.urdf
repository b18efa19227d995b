<?xml version="1.0"?>
<!-- a joint without parent -->
<robot name="hostile">
  <link name="base"/>
  <link name="l1">
    <inertial>
      <origin xyz="0.1 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <joint name="j1" type="continuous">
    <child link="l1"/>
  </joint>
</robot>
