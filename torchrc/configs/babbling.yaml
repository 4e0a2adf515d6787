# Goal babbling (issue 14): the inverse kinematics learned from the robot's own movements --
# no analytic controller, no Jacobian, no ground truth (torchrc.babbling, docs/babbling.md).
# The reservoir (Table I network, BPDC + IP online) babbles 100 000 postures:
#   max_epochs 20 x chunks_per_epoch 10 x chunk 500.
# torchrc fit --config babbling [--model.init_args.learner mlp --model.init_args.seed 1
#                                --model.init_args.unreachable 0.2 ...]
model:
  class_path: torchrc.babbling.GoalBabbling
  init_args:
    learner: reservoir
    robot: asimo
    seed: 0
    chunk: 500
    noise: 0.02
    noise_corr: 0.98
    step: 0.01
    radius: 0.12
    circle_prob: 0.5
    home_prob: 0.1
    home_steps: 10
    offset_noise: 0.01
    unreachable: 0.0
    eff_scale: 0.2
    home_weight: 1.0
    reject_distance: 0.2
    eval_every: 10
    n_reservoir: 500
    bpdc_lr: [0.25, 0.03]
    ip_lr: [0.025, 0.0001]
    eps: 0.002
    mu: 0.1
    input_gain: 0.1
data:
  class_path: torchrc.babbling.BabblingTicks
  init_args:
    chunks_per_epoch: 10
trainer:
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        filename: "babbling-{epoch}"
  max_epochs: 20
  enable_model_summary: false
  log_every_n_steps: 1
