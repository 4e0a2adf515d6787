# Preset of 'reservoir' for the robot icub, picked by `torchrc reproduce|fit|tune --robot icub`.
# Rebuild its study: python scripts/tune_presets.py --robots icub --configs reservoir --trials reservoir=16 --out runs/presets4w
# Tuned by `torchrc tune`: study 'preset-reservoir-icub' in sqlite:///runs/presets4w/optuna.db
# (optuna-dashboard sqlite:///runs/presets4w/optuna.db). Best of 16 finished trials: #14, tool-tip error 9.223 mm on the extrapolation: the right target's outer caps beyond 0.8 x radius (up, down, out, in) and leave-one-offset-out (the offsets whose removal keeps every direction of variation), weight 0.5 (seeds [0, 1]),
# search space reservoir.yaml (digest 707ad1d0f021), robot icub.
# Varied: model.init_args.n_reservoir=700, model.init_args.input_gain=0.07385832433561447, model.init_args.bpdc_lr.0=0.4779598573280306, model.init_args.bpdc_lr.1=0.03558111859121334, model.init_args.eps=0.0020667684059209714, trainer.max_epochs=22, model.init_args.mu=0.05409968079730223, model.init_args.ip_lr.0=0.013834443180479777
model:
  class_path: torchrc.models.reservoir_ik.ReservoirIK
  init_args:
    robot: icub
    n_reservoir: 700
    seed: 0
    bpdc_lr:
    - 0.4779598573280306
    - 0.03558111859121334
    ip_lr:
    - 0.013834443180479777
    - 0.0001
    eps: 0.0020667684059209714
    mu: 0.05409968079730223
    learn_cycles: 5
    washout_cycles: 1
    settle_steps: 30
    input_encoding: standard
    input_gain: 0.07385832433561447
data:
  class_path: torchrc.data.PaperData
  init_args:
    mode: sequence
    robot: icub
trainer:
  callbacks:
  - class_path: lightning.pytorch.callbacks.ModelCheckpoint
    init_args:
      filename: reservoir-{epoch}
  max_epochs: 22
  enable_model_summary: false
