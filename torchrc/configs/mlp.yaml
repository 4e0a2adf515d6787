# MLP baseline (torchrc.baselines.mlp.MLPIK): 12 -> 256 -> 256 -> 15, SiLU, Adam on shuffled samples.
#   torchrc fit --config mlp      (or: torchrc fit --config torchrc/configs/mlp.yaml)
# Defaults chosen on the training data only by `python scripts/search_baselines.py mlp`
# (the measured search: docs/hyperparameters.md).
# Provenance: study 'default-mlp' in sqlite:///runs/defaults/optuna.db, rebuilt by
#   torchrc tune --config mlp --serial --enqueue-default --trials 2 --seed 0 --study default-mlp --out runs/defaults
# Its trial #0 is these defaults: hold-out 2.196 mm; of 2 finished trials the defaults are the best.
model:
  class_path: torchrc.baselines.mlp.MLPIK
  init_args:
    hidden: [256, 256]
    activation: silu
    lr: 0.003
    lr_end: 0.0001
    weight_decay: 0.0
    robot: asimo
    seed: 0
data:
  class_path: torchrc.data.PaperData
  init_args:
    mode: samples
    batch_size: 32
    robot: asimo
trainer:
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        filename: "mlp-{epoch}"
  max_epochs: 100
  enable_model_summary: false
