<?xml version="1.0"?>
<!-- A light arm shaped like the SO-100's URDF (0.6 kg moving, hobby servos of about
     3 N m): five revolute arm joints and a moving jaw, "gripper", on the last link,
     a serial joint with no <mimic> (as the SO-100 and the Unitree Z1 have it). -->
<robot name="light_arm">
  <link name="base"/>
  <joint name="shoulder_pan" type="revolute">
    <parent link="base"/><child link="shoulder"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" velocity="4.7" effort="3.0"/>
    <dynamics damping="0.05" friction="0.03"/>
  </joint>
  <link name="shoulder">
    <inertial><origin xyz="0 0 0.02"/><mass value="0.12"/><inertia ixx="5e-5" iyy="5e-5" izz="4e-5" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="shoulder_lift" type="revolute">
    <parent link="shoulder"/><child link="upper_arm"/>
    <origin xyz="0 0 0.04"/><axis xyz="0 1 0"/>
    <limit lower="-1.7" upper="1.7" velocity="4.7" effort="3.0"/>
    <dynamics damping="0.05" friction="0.03"/>
  </joint>
  <link name="upper_arm">
    <inertial><origin xyz="0.055 0 0"/><mass value="0.15"/><inertia ixx="2e-5" iyy="1.6e-4" izz="1.6e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="elbow_flex" type="revolute">
    <parent link="upper_arm"/><child link="lower_arm"/>
    <origin xyz="0.11 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.7" upper="1.7" velocity="4.7" effort="3.0"/>
    <dynamics damping="0.05" friction="0.03"/>
  </joint>
  <link name="lower_arm">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.12"/><inertia ixx="1.5e-5" iyy="1.1e-4" izz="1.1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wrist_flex" type="revolute">
    <parent link="lower_arm"/><child link="wrist"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" velocity="4.7" effort="3.0"/>
    <dynamics damping="0.05" friction="0.03"/>
  </joint>
  <link name="wrist">
    <inertial><origin xyz="0.02 0 0"/><mass value="0.08"/><inertia ixx="1e-5" iyy="1.5e-5" izz="1.5e-5" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wrist_roll" type="revolute">
    <parent link="wrist"/><child link="hand"/>
    <origin xyz="0.04 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-2.8" upper="2.8" velocity="4.7" effort="3.0"/>
    <dynamics damping="0.05" friction="0.03"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0.03 0 0"/><mass value="0.1"/><inertia ixx="1e-5" iyy="2e-5" izz="2e-5" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="gripper" type="revolute">
    <parent link="hand"/><child link="moving_jaw"/>
    <origin xyz="0.04 0.01 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="1.7" velocity="4.7" effort="3.0"/>
    <dynamics damping="0.05" friction="0.03"/>
  </joint>
  <link name="moving_jaw">
    <inertial><origin xyz="0.02 0 0"/><mass value="0.03"/><inertia ixx="2e-6" iyy="4e-6" izz="4e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
</robot>
