# PAL Robotics Talos (1.75 m), from example-robot-data: torso + two arms, legs/head/grippers locked.
name: talos
urdf: {package: example-robot-data, path: talos_data/robots/talos_reduced.urdf}
tips: {left: arm_left_7_link, right: arm_right_7_link}
tool_frame:          # W: x out of the hand (elbow -> wrist at zero wrist angles), y to the left
  left: {rpy: [3.141593, 1.495269, 3.141593]}
  right: {rpy: [3.141593, 1.495269, 3.141593]}
active: [torso_1_joint, torso_2_joint,
         arm_left_1_joint, arm_left_2_joint, arm_left_3_joint, arm_left_4_joint, arm_left_5_joint,
         arm_right_1_joint, arm_right_2_joint, arm_right_3_joint, arm_right_4_joint,
         arm_right_5_joint]
locked: {}           # legs, head, grippers, wrist pitch/yaw (arm_*_6/7): 0
default_posture: {torso_1_joint: 0.0, torso_2_joint: -0.027, arm_left_1_joint: -0.223, arm_left_2_joint: 0.187, arm_left_3_joint: -0.083, arm_left_4_joint: -1.357, arm_left_5_joint: 0.001, arm_right_1_joint: 0.223, arm_right_2_joint: -0.187, arm_right_3_joint: 0.083, arm_right_4_joint: -1.357, arm_right_5_joint: -0.001}   # solved at the circle centres
weights: {torso_1_joint: 4.0, torso_2_joint: 4.0}
controller: {substeps: 20}   # 10 substeps leave up to 2.6 µm at 5 Hz; 20: ≤ 1.1 µm (asimo: 1.6 µm)
workspace:           # base_link frame (the floating base fixed): shoulders at z = 0.304
  left_center: [0.37, 0.256, -0.004]
  right_center: [0.37, -0.256, -0.004]
  arm_length: 0.53   # shoulder -> elbow -> wrist at q = 0
