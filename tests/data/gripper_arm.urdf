<?xml version="1.0"?>
<!-- A short arm with a two-finger gripper, shaped like the Franka Panda's and the
     xArm7's URDFs: four revolute joints, a hand on a fixed joint and two prismatic
     fingers, panda-style, the second a <mimic> of the first (so the file is a tree
     until both are locked). The wrist (j4) has the xArm7's stiff damping: 2 N m s/rad
     on a link of 1.4e-4 kg m^2 about its axis; j1-j3 carry damping and Coulomb
     friction of the sizes in those files. -->
<robot name="gripper_arm">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2.5" effort="40"/>
    <dynamics damping="1.0" friction="0.8"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0 0 0.05"/><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.006" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.12"/><axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" velocity="2.5" effort="40"/>
    <dynamics damping="1.0" friction="0.6"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0.1 0 0"/><mass value="1.5"/><inertia ixx="0.002" iyy="0.008" izz="0.008" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="3.0" effort="20"/>
    <dynamics damping="0.5" friction="0.3"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0.08 0 0"/><mass value="1.0"/><inertia ixx="0.001" iyy="0.003" izz="0.003" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.16 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" velocity="3.0" effort="10"/>
    <dynamics damping="2.0" friction="0.2"/>
  </joint>
  <link name="link4">
    <inertial><origin xyz="0.02 0 0"/><mass value="0.3"/><inertia ixx="1.4e-4" iyy="2e-4" izz="2e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="hand_joint" type="fixed">
    <parent link="link4"/><child link="hand"/>
    <origin xyz="0.05 0 0"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0.02 0 0"/><mass value="0.4"/><inertia ixx="4e-4" iyy="3e-4" izz="3e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="finger_joint1" type="prismatic">
    <parent link="hand"/><child link="left_finger"/>
    <origin xyz="0.05 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="20"/>
  </joint>
  <link name="left_finger">
    <inertial><origin xyz="0.01 0 0"/><mass value="0.015"/><inertia ixx="2e-6" iyy="2e-6" izz="2e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="finger_joint2" type="prismatic">
    <parent link="hand"/><child link="right_finger"/>
    <origin xyz="0.05 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="20"/>
    <mimic joint="finger_joint1"/>
  </joint>
  <link name="right_finger">
    <inertial><origin xyz="0.01 0 0"/><mass value="0.015"/><inertia ixx="2e-6" iyy="2e-6" izz="2e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
</robot>
