# Preset of 'reservoir' for the robot icub, picked by `torchrc reproduce|fit|tune --robot icub`.
# Rebuild its study: python scripts/tune_presets.py --robots icub --configs reservoir --trials reservoir=12 --out runs/presets2
# Tuned by `torchrc tune`: study 'preset-reservoir-icub' in sqlite:///runs/presets2/optuna.db
# (optuna-dashboard sqlite:///runs/presets2/optuna.db). Best of 12 finished trials: #11, tool-tip error 13.778 mm on the leave-one-offset-out (the offsets whose removal keeps every direction of variation) (seeds [0, 1, 2]),
# search space reservoir.yaml (digest b59eeb14988f), robot icub.
# Varied: model.init_args.n_reservoir=300, model.init_args.input_gain=0.10796567092709337, model.init_args.bpdc_lr.0=0.17796346821491574, model.init_args.bpdc_lr.1=0.0827609871640225, model.init_args.eps=0.0026907520213296215, trainer.max_epochs=10
model:
  class_path: torchrc.models.reservoir_ik.ReservoirIK
  init_args:
    robot: icub
    n_reservoir: 300
    seed: 0
    bpdc_lr:
    - 0.17796346821491574
    - 0.0827609871640225
    ip_lr:
    - 0.025
    - 0.0001
    eps: 0.0026907520213296215
    mu: 0.1
    learn_cycles: 5
    washout_cycles: 1
    settle_steps: 30
    input_encoding: standard
    input_gain: 0.10796567092709337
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
  max_epochs: 10
  enable_model_summary: false
