# Unitree G1 (29 DOF, 1.3 m), from example-robot-data: waist + two arms, legs and wrist
# pitch/yaw locked.
name: g1
urdf: {package: example-robot-data, path: g1_description/urdf/g1_29dof_rev_1_0.urdf}
tips: {left: left_wrist_yaw_link, right: right_wrist_yaw_link}
tool_frame:
  left: {rpy: [0.000487, 0.054292, 0.01026]}
  right: {rpy: [-0.000487, 0.054292, -0.01026]}
active: [waist_yaw_joint, waist_roll_joint, waist_pitch_joint,
         left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint,
         left_elbow_joint, left_wrist_roll_joint,
         right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint,
         right_elbow_joint, right_wrist_roll_joint]
locked: {}
default_posture: {waist_yaw_joint: 0.0, waist_roll_joint: 0.000, waist_pitch_joint: 0.083, left_shoulder_pitch_joint: -0.085, left_shoulder_roll_joint: 0.057, left_shoulder_yaw_joint: 0.060, left_elbow_joint: 0.088, left_wrist_roll_joint: 0.000, right_shoulder_pitch_joint: -0.085, right_shoulder_roll_joint: -0.057, right_shoulder_yaw_joint: -0.060, right_elbow_joint: 0.088, right_wrist_roll_joint: 0.0}   # solved at the circle centres
weights: {waist_yaw_joint: 4.0, waist_roll_joint: 4.0, waist_pitch_joint: 4.0}
controller: {substeps: 20}   # 10 substeps leave up to 3 µm at 5 Hz; 20: ≤ 1.4 µm (asimo: 1.6 µm)
workspace:
  left_center: [0.263, 0.170, 0.073]
  right_center: [0.263, -0.170, 0.073]
  arm_length: 0.377
