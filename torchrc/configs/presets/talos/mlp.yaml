# Preset of 'mlp' for the robot talos, picked by `torchrc reproduce|fit|tune --robot talos`.
# Rebuild its study: python scripts/tune_presets.py --robots talos --configs mlp --trials mlp=3 --out runs/presets2
# Tuned by `torchrc tune`: study 'preset-mlp-talos' in sqlite:///runs/presets2/optuna.db
# (optuna-dashboard sqlite:///runs/presets2/optuna.db). Best of 3 finished trials: #1, tool-tip error 25.893 mm on the leave-one-offset-out (the offsets whose removal keeps every direction of variation) (seeds [0]),
# search space mlp.yaml (digest 44fa741b3fe0), robot talos.
# Varied: model.init_args.hidden=[256, 256, 256], model.init_args.lr=0.004006483661964395, model.init_args.weight_decay=0.0
model:
  class_path: torchrc.baselines.mlp.MLPIK
  init_args:
    hidden:
    - 256
    - 256
    - 256
    activation: silu
    lr: 0.004006483661964395
    lr_end: 0.0001
    weight_decay: 0.0
    robot: talos
    seed: 0
data:
  class_path: torchrc.data.PaperData
  init_args:
    mode: samples
    batch_size: 32
    robot: talos
trainer:
  callbacks:
  - class_path: lightning.pytorch.callbacks.ModelCheckpoint
    init_args:
      filename: mlp-{epoch}
  max_epochs: 100
  enable_model_summary: false
