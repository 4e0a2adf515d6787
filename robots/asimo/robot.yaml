# The ASIMO-like 15-DOF humanoid upper body (README.md in this folder); the paper's robot.
name: asimo
urdf: asimo.urdf
tips: {left: l_wrist_point, right: r_wrist_point}   # already the tool frames W: no tool_frame
active: [hip_z, hip_yaw, hip_pitch, hip_roll, head_pan,
         l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow, l_wrist,
         r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow, r_wrist]
default_posture:
  hip_z: -0.02
  hip_yaw: 0.0
  hip_pitch: 0.0
  hip_roll: 0.0
  head_pan: 0.0
  l_shoulder_pitch: -0.27
  l_shoulder_roll: 0.21
  l_shoulder_yaw: 0.06
  l_elbow: -1.27
  l_wrist: 0.0
  r_shoulder_pitch: -0.27
  r_shoulder_roll: -0.21
  r_shoulder_yaw: -0.06
  r_elbow: -1.27
  r_wrist: 0.0
weights: {hip_z: 40.0, hip_yaw: 4.0, hip_pitch: 4.0, hip_roll: 4.0}
workspace:
  left_center: [0.30, 0.25, 0.75]
  right_center: [0.30, -0.25, 0.75]
  scale: 1.0          # the paper's numbers as they are (arm 0.43 m)
