# Preset of 'reservoir' for the robot g1, picked by `torchrc reproduce|fit|tune --robot g1`.
# Rebuild its study: python scripts/tune_presets.py --robots g1 --configs reservoir --trials reservoir=16 --out runs/presets4w
# Tuned by `torchrc tune`: study 'preset-reservoir-g1' in sqlite:///runs/presets4w/optuna.db
# (optuna-dashboard sqlite:///runs/presets4w/optuna.db). Best of 16 finished trials: #2, tool-tip error 12.819 mm on the extrapolation: the right target's outer caps beyond 0.8 x radius (up, down, out, in) and leave-one-offset-out (the offsets whose removal keeps every direction of variation), weight 0.5 (seeds [0, 1]),
# search space reservoir.yaml (digest 707ad1d0f021), robot g1.
# Varied: model.init_args.n_reservoir=700, model.init_args.input_gain=0.07253753172998836, model.init_args.bpdc_lr.0=0.3575955068565719, model.init_args.bpdc_lr.1=0.0337983049214134, model.init_args.eps=0.0024948595937666694, trainer.max_epochs=24, model.init_args.mu=0.05517444495339642, model.init_args.ip_lr.0=0.011689603310058755
model:
  class_path: torchrc.models.reservoir_ik.ReservoirIK
  init_args:
    robot: g1
    n_reservoir: 700
    seed: 0
    bpdc_lr:
    - 0.3575955068565719
    - 0.0337983049214134
    ip_lr:
    - 0.011689603310058755
    - 0.0001
    eps: 0.0024948595937666694
    mu: 0.05517444495339642
    learn_cycles: 5
    washout_cycles: 1
    settle_steps: 30
    input_encoding: standard
    input_gain: 0.07253753172998836
data:
  class_path: torchrc.data.PaperData
  init_args:
    mode: sequence
    robot: g1
trainer:
  callbacks:
  - class_path: lightning.pytorch.callbacks.ModelCheckpoint
    init_args:
      filename: reservoir-{epoch}
  max_epochs: 24
  enable_model_summary: false
