# Echo-state baseline (torchrc.baselines.esn.ESNIK): the Table I reservoir, readout by ridge regression.
#   torchrc fit --config esn      (or: torchrc fit --config torchrc/configs/esn.yaml)
# One epoch = collect teacher-forced states over the training sequence, solve. Defaults chosen on
# the training data only by `python scripts/search_baselines.py esn --seeds 0 1 2`
# (the measured search: docs/hyperparameters.md).
# Provenance: study 'default-esn' in sqlite:///runs/defaults/optuna.db, rebuilt by
#   torchrc tune --config esn --serial --enqueue-default --trials 3 --seed 0 --study default-esn --out runs/defaults
# Its trial #0 is these defaults: hold-out 14.150 mm; of 3 finished trials the defaults are the best.
model:
  class_path: torchrc.baselines.esn.ESNIK
  init_args:
    n_reservoir: 500
    ridge: 1.0e-05
    feedback_noise: 0.03
    input_encoding: standard
    dense_readout: false
    settle_steps: 30
    seed: 0
    predict_seed: 0
    robot: asimo
data:
  class_path: torchrc.data.PaperData
  init_args:
    mode: sequence
    robot: asimo
trainer:
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        filename: "esn-{epoch}"
  max_epochs: 1
  enable_model_summary: false
  log_every_n_steps: 1          # one batch (the whole sequence) per epoch
