<?xml version="1.0"?>
<!-- dmp-cosim cartesian3: a 1 kg point mass carried by three prismatic joints along x, y, z
     (massless carriages), so the operational-space inertia is exactly the identity (paper Sec. IV). -->
<robot name="cartesian3">
  <link name="base"/>
  <link name="carriage_x">
    <inertial><origin xyz="0 0 0"/><mass value="0.0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <link name="carriage_y">
    <inertial><origin xyz="0 0 0"/><mass value="0.0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <link name="tool">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <joint name="joint_x" type="prismatic">
    <parent link="base"/><child link="carriage_x"/><origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="1000" velocity="10"/>
  </joint>
  <joint name="joint_y" type="prismatic">
    <parent link="carriage_x"/><child link="carriage_y"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1000" velocity="10"/>
  </joint>
  <joint name="joint_z" type="prismatic">
    <parent link="carriage_y"/><child link="tool"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1000" velocity="10"/>
  </joint>
  <link name="tcp"/>
  <joint name="tcp_joint" type="fixed">
    <parent link="tool"/><child link="tcp"/><origin xyz="0 0 0"/>
  </joint>
</robot>
