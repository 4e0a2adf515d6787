# IIT iCub (1.04 m), from example-robot-data: torso + two arms, legs and wrist pitch/yaw locked.
# Its root frame has x backwards and y to the right: the target plane is at x < 0, left hand y < 0.
name: icub
urdf: {package: example-robot-data, path: icub_description/robots/icub_reduced.urdf}
tips: {left: l_hand, right: r_hand}
tool_frame:
  left: {rpy: [1.570797, -0.000004, 0.108818]}
  right: {rpy: [1.5708, 0.000004, 0.108821]}
active: [torso_pitch, torso_roll, torso_yaw,
         l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow, l_wrist_prosup,
         r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow, r_wrist_prosup]
locked: {}
default_posture: {torso_pitch: -0.041, torso_roll: 0.000, torso_yaw: 0.000, l_shoulder_pitch: -0.083, l_shoulder_roll: 0.236, l_shoulder_yaw: -0.065, l_elbow: 1.327, l_wrist_prosup: 0.001, r_shoulder_pitch: -0.083, r_shoulder_roll: 0.236, r_shoulder_yaw: -0.065, r_elbow: 1.327, r_wrist_prosup: 0.001}   # solved at the centres before they moved 3 cm out
weights: {torso_pitch: 4.0, torso_roll: 4.0, torso_yaw: 4.0}
controller: {substeps: 20}   # 10 substeps leave up to 3 µm at 5 Hz; 20: ≤ 1.4 µm (asimo: 1.6 µm)
workspace:
  left_center: [-0.244, -0.164, 0.006]   # 3 cm farther than shoulder + scale·(0.30, 0.08, -0.25): long x tools
  right_center: [-0.244, 0.164, 0.006]
  arm_length: 0.291
