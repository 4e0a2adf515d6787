# Preset of 'reservoir' for the robot icub, picked by `torchrc reproduce --robot icub`.
# Rebuild its study: python scripts/tune_presets.py --robots icub --configs reservoir --trials reservoir=10
# Tuned by `torchrc tune`: study 'preset-reservoir-icub' in sqlite:///runs/presets/optuna.db
# (optuna-dashboard sqlite:///runs/presets/optuna.db). Best of 10 finished trials: #2, hold-out tool-tip error 6.180 mm (seeds [0]),
# search space reservoir.yaml (digest 931025f02c96), robot icub.
# Varied: model.init_args.input_gain=0.12241566846896813, model.init_args.bpdc_lr.0=0.20223686992178358, model.init_args.bpdc_lr.1=0.0779422611516095, model.init_args.eps=0.004715973585173829, trainer.max_epochs=14
model:
  class_path: torchrc.models.reservoir_ik.ReservoirIK
  init_args:
    robot: icub
    n_reservoir: 500
    seed: 0
    bpdc_lr:
    - 0.20223686992178358
    - 0.0779422611516095
    ip_lr:
    - 0.025
    - 0.0001
    eps: 0.004715973585173829
    mu: 0.1
    learn_cycles: 5
    washout_cycles: 1
    settle_steps: 30
    input_encoding: standard
    input_gain: 0.12241566846896813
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
  max_epochs: 14
  enable_model_summary: false
