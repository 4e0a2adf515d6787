# Preset of 'reservoir' for the robot talos, picked by `torchrc reproduce --robot talos`.
# Rebuild its study: python scripts/tune_presets.py --robots talos --configs reservoir --trials reservoir=10
# Tuned by `torchrc tune`: study 'preset-reservoir-talos' in sqlite:///runs/presets/optuna.db
# (optuna-dashboard sqlite:///runs/presets/optuna.db). Best of 10 finished trials: #4, hold-out tool-tip error 15.548 mm (seeds [0]),
# search space reservoir.yaml (digest 931025f02c96), robot talos.
# Varied: model.init_args.input_gain=0.056419218967484495, model.init_args.bpdc_lr.0=0.103307547914168, model.init_args.bpdc_lr.1=0.06801737161546002, model.init_args.eps=0.003498712266001759, trainer.max_epochs=23
model:
  class_path: torchrc.models.reservoir_ik.ReservoirIK
  init_args:
    robot: talos
    n_reservoir: 500
    seed: 0
    bpdc_lr:
    - 0.103307547914168
    - 0.06801737161546002
    ip_lr:
    - 0.025
    - 0.0001
    eps: 0.003498712266001759
    mu: 0.1
    learn_cycles: 5
    washout_cycles: 1
    settle_steps: 30
    input_encoding: standard
    input_gain: 0.056419218967484495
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
  max_epochs: 23
  enable_model_summary: false
