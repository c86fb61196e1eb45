<?xml version="1.0"?>
<!-- trajdyn's collision test arm: primitive <collision> shapes on every kind of
     link. base_link (fixed to the world) a box; j1 revolute about z, link1 a
     cylinder; j2 revolute about y, link2 a box along x, and on a fixed joint at
     its end link2_tip, a sphere; j3 revolute about z at that sphere's centre,
     link3 a cylinder along x; the prismatic "finger" joint (locked in the tests)
     carries a sphere. -->
<robot name="shapes_arm">
  <link name="base_link">
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.05"/><geometry><box size="0.2 0.2 0.1"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2.0" effort="50"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0 0 0.15"/><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.15"/><geometry><cylinder length="0.3" radius="0.05"/></geometry></collision>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.35"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="2.0" effort="50"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0.2 0 0"/><mass value="1.0"/><inertia ixx="0.001" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.2 0 0"/><geometry><box size="0.3 0.06 0.06"/></geometry></collision>
  </link>
  <joint name="j2_tip" type="fixed">
    <parent link="link2"/><child link="link2_tip"/>
    <origin xyz="0.4 0 0"/>
  </joint>
  <link name="link2_tip">
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="j3" type="revolute">
    <parent link="link2_tip"/><child link="link3"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" velocity="3.0" effort="20"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0.15 0 0"/><mass value="0.5"/><inertia ixx="0.0005" iyy="0.003" izz="0.003" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.17 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder length="0.2" radius="0.03"/></geometry></collision>
  </link>
  <joint name="finger" type="prismatic">
    <parent link="link3"/><child link="finger_link"/>
    <origin xyz="0.3 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" velocity="0.1" effort="10"/>
  </joint>
  <link name="finger_link">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
</robot>
