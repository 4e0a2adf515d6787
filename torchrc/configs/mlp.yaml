# MLP baseline (torchrc.baselines.mlp.MLPIK): 12 -> 256 -> 256 -> 15, SiLU, Adam on shuffled samples.
#   torchrc fit --config mlp      (or: torchrc fit --config torchrc/configs/mlp.yaml)
# Defaults chosen on the training data only (hold-out: last 32 of each offset's 256 samples):
#   python scripts/search_baselines.py mlp      (100 epochs, seed 0)
#   hidden {64x2, 128x2, 256x2} x activation {tanh, silu} x lr {3e-3, 1e-2}
#   best: 256x2, silu, lr 3e-3 -> hold-out 2.04 mm (silu 2.0-4.0 mm, tanh 7.4-8.8 mm)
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
