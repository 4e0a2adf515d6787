# GRU baseline (torchrc.baselines.rnn.RNNIK): truncated BPTT on the 1024-sample training sequence.
#   torchrc fit --config rnn      (or: torchrc fit --config torchrc/configs/rnn.yaml)
# Defaults chosen on the training data only (hold-out: last 32 of each offset's 256 samples, each
# chunk predicted from a reset like a test motion), 150 epochs, seed 0, batch_windows = 128 / window:
#   python scripts/search_baselines.py rnn      hidden {32, 64, 128} x window {16, 32, 64}, lr 3e-3
#     -> best 128 / 16: 10.1 mm (32: 18.7-22.6 mm, 64: 16.7-21.1 mm)
#   python scripts/search_baselines.py rnn --grid hidden_size=128,256 --grid window=16 --grid lr=0.003,0.01
#     -> best 256 / 16 / lr 1e-2: 6.00 mm (128 / 1e-2: 6.65 mm, 256 / 3e-3: 8.75 mm)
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
