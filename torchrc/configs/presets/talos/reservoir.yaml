# Preset of 'reservoir' for the robot talos, picked by `torchrc reproduce|fit|tune --robot talos`.
# Rebuild its study: python scripts/tune_presets.py --robots talos --configs reservoir --trials reservoir=12 --out runs/presets2
# Tuned by `torchrc tune`: study 'preset-reservoir-talos' in sqlite:///runs/presets2/optuna.db
# (optuna-dashboard sqlite:///runs/presets2/optuna.db). Best of 12 finished trials: #0, tool-tip error 24.312 mm on the leave-one-offset-out (the offsets whose removal keeps every direction of variation) (seeds [0, 1, 2]),
# search space reservoir.yaml (digest b59eeb14988f), robot talos.
# Varied: model.init_args.n_reservoir=500, model.init_args.input_gain=0.1, model.init_args.bpdc_lr.0=0.25, model.init_args.bpdc_lr.1=0.03, model.init_args.eps=0.002, trainer.max_epochs=15
model:
  class_path: torchrc.models.reservoir_ik.ReservoirIK
  init_args:
    robot: talos
    n_reservoir: 500
    seed: 0
    bpdc_lr:
    - 0.25
    - 0.03
    ip_lr:
    - 0.025
    - 0.0001
    eps: 0.002
    mu: 0.1
    learn_cycles: 5
    washout_cycles: 1
    settle_steps: 30
    input_encoding: standard
    input_gain: 0.1
data:
  class_path: torchrc.data.PaperData
  init_args:
    mode: sequence
    robot: talos
trainer:
  callbacks:
  - class_path: lightning.pytorch.callbacks.ModelCheckpoint
    init_args:
      filename: reservoir-{epoch}
  max_epochs: 15
  enable_model_summary: false
