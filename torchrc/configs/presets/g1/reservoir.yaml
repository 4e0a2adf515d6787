# Preset of 'reservoir' for the robot g1, picked by `torchrc reproduce --robot g1`.
# Rebuild its study: python scripts/tune_presets.py --robots g1 --configs reservoir --trials reservoir=10
# Tuned by `torchrc tune`: study 'preset-reservoir-g1' in sqlite:///runs/presets/optuna.db
# (optuna-dashboard sqlite:///runs/presets/optuna.db). Best of 10 finished trials: #6, hold-out tool-tip error 9.581 mm (seeds [0]),
# search space reservoir.yaml (digest 931025f02c96), robot g1.
# Varied: model.init_args.input_gain=0.1830693129209927, model.init_args.bpdc_lr.0=0.10568239766736542, model.init_args.bpdc_lr.1=0.015397583712915214, model.init_args.eps=0.001432785405601352, trainer.max_epochs=25
model:
  class_path: torchrc.models.reservoir_ik.ReservoirIK
  init_args:
    robot: g1
    n_reservoir: 500
    seed: 0
    bpdc_lr:
    - 0.10568239766736542
    - 0.015397583712915214
    ip_lr:
    - 0.025
    - 0.0001
    eps: 0.001432785405601352
    mu: 0.1
    learn_cycles: 5
    washout_cycles: 1
    settle_steps: 30
    input_encoding: standard
    input_gain: 0.1830693129209927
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
  max_epochs: 25
  enable_model_summary: false
