# GRU baseline (torchrc.baselines.rnn.RNNIK): truncated BPTT on the 1024-sample training sequence.
#   torchrc fit --config rnn      (or: torchrc fit --config torchrc/configs/rnn.yaml)
# Defaults chosen on the training data only by `python scripts/search_baselines.py rnn`
# (the measured search: docs/hyperparameters.md).
# Provenance: study 'default-rnn' in sqlite:///runs/defaults/optuna.db, rebuilt by
#   torchrc tune --config rnn --serial --enqueue-default --trials 2 --seed 0 --study default-rnn --out runs/defaults
# Its trial #0 is these defaults: hold-out 5.997 mm; of 2 finished trials the defaults are the best.
model:
  class_path: torchrc.baselines.rnn.RNNIK
  init_args:
    hidden_size: 256
    num_layers: 1
    window: 16
    batch_windows: 8
    lr: 0.01
    lr_end: 0.0001
    clip: 1.0
    settle_steps: 30
    robot: asimo
    seed: 0
data:
  class_path: torchrc.data.PaperData
  init_args:
    mode: sequence
    robot: asimo
trainer:
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        filename: "rnn-{epoch}"
  max_epochs: 150
  enable_model_summary: false
  log_every_n_steps: 1          # one batch (the whole sequence) per epoch
