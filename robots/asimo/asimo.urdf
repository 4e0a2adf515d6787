<?xml version="1.0"?>
<!-- ASIMO-like 15-DOF humanoid upper body (torchrc). Dimensions and conventions: robots/README.md -->
<robot name="asimo">
  <link name="base_link">
    <visual><origin xyz="0 0 0.005" rpy="0 0 0"/><geometry><box size="0.3 0.3 0.01"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="hip_z" type="prismatic">
    <parent link="base_link"/>
    <child link="hip_lift"/>
    <origin xyz="0 0 0.60" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.1500" upper="0.0200" effort="100" velocity="0.3"/>
  </joint>
  <link name="hip_lift">
    <visual><origin xyz="0 0 -0.30" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.6"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="hip_yaw" type="revolute">
    <parent link="hip_lift"/>
    <child link="hip_yaw_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.4363" upper="0.4363" effort="100" velocity="1.0"/>
  </joint>
  <link name="hip_yaw_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="hip_pitch" type="revolute">
    <parent link="hip_yaw_link"/>
    <child link="hip_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.4363" upper="0.4363" effort="100" velocity="1.0"/>
  </joint>
  <link name="hip_pitch_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="hip_roll" type="revolute">
    <parent link="hip_pitch_link"/>
    <child link="torso"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.4363" upper="0.4363" effort="100" velocity="1.0"/>
  </joint>
  <link name="torso">
    <visual><origin xyz="0 0 0.20" rpy="0 0 0"/><geometry><box size="0.18 0.3 0.4"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="10.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="head_pan" type="revolute">
    <parent link="torso"/>
    <child link="head"/>
    <origin xyz="0 0 0.45" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="100" velocity="2.0"/>
  </joint>
  <link name="head">
    <visual><origin xyz="0 0 0.10" rpy="0 0 0"/><geometry><sphere radius="0.12"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="2.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="l_shoulder_pitch" type="revolute">
    <parent link="torso"/>
    <child link="l_shoulder_pitch_link"/>
    <origin xyz="0 0.17 0.40" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9671" upper="0.8727" effort="100" velocity="2.0"/>
  </joint>
  <link name="l_shoulder_pitch_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="l_shoulder_roll" type="revolute">
    <parent link="l_shoulder_pitch_link"/>
    <child link="l_shoulder_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.3491" upper="2.7925" effort="100" velocity="2.0"/>
  </joint>
  <link name="l_shoulder_roll_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="l_shoulder_yaw" type="revolute">
    <parent link="l_shoulder_roll_link"/>
    <child link="l_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="100" velocity="2.0"/>
  </joint>
  <link name="l_upper_arm">
    <visual><origin xyz="0 0 -0.12" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.24"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="1.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="l_elbow" type="revolute">
    <parent link="l_upper_arm"/>
    <child link="l_forearm"/>
    <origin xyz="0 0 -0.24" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6180" upper="0.0000" effort="100" velocity="2.0"/>
  </joint>
  <link name="l_forearm">
    <visual><origin xyz="0 0 -0.095" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.19"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="l_wrist" type="revolute">
    <parent link="l_forearm"/>
    <child link="l_hand"/>
    <origin xyz="0 0 -0.19" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.7453" upper="1.7453" effort="100" velocity="2.0"/>
  </joint>
  <link name="l_hand">
    <visual><origin xyz="0 0 -0.05" rpy="0 0 0"/><geometry><box size="0.03 0.07 0.1"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="l_wrist_frame" type="fixed">
    <parent link="l_hand"/>
    <child link="l_wrist_point"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="l_wrist_point">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="r_shoulder_pitch" type="revolute">
    <parent link="torso"/>
    <child link="r_shoulder_pitch_link"/>
    <origin xyz="0 -0.17 0.40" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9671" upper="0.8727" effort="100" velocity="2.0"/>
  </joint>
  <link name="r_shoulder_pitch_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="r_shoulder_roll" type="revolute">
    <parent link="r_shoulder_pitch_link"/>
    <child link="r_shoulder_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.7925" upper="0.3491" effort="100" velocity="2.0"/>
  </joint>
  <link name="r_shoulder_roll_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="r_shoulder_yaw" type="revolute">
    <parent link="r_shoulder_roll_link"/>
    <child link="r_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="100" velocity="2.0"/>
  </joint>
  <link name="r_upper_arm">
    <visual><origin xyz="0 0 -0.12" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.24"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="1.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="r_elbow" type="revolute">
    <parent link="r_upper_arm"/>
    <child link="r_forearm"/>
    <origin xyz="0 0 -0.24" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6180" upper="0.0000" effort="100" velocity="2.0"/>
  </joint>
  <link name="r_forearm">
    <visual><origin xyz="0 0 -0.095" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.19"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="r_wrist" type="revolute">
    <parent link="r_forearm"/>
    <child link="r_hand"/>
    <origin xyz="0 0 -0.19" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.7453" upper="1.7453" effort="100" velocity="2.0"/>
  </joint>
  <link name="r_hand">
    <visual><origin xyz="0 0 -0.05" rpy="0 0 0"/><geometry><box size="0.03 0.07 0.1"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="r_wrist_frame" type="fixed">
    <parent link="r_hand"/>
    <child link="r_wrist_point"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="r_wrist_point">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
</robot>
