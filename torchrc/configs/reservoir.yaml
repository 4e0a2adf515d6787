# The default reservoir preset: the paper's network and learning rules (Table I) with three changes
# that make it generalize (README "Generalization", scripts/ablation.py):
#   inputs centred and scaled to std 0.1 per column (the same quantities, centred on the training
#   data, in the near-linear range of the reservoir), 15 epochs instead of 100 (the free-running
#   error on the training pattern is already < 1 cm; longer training fits the pattern and
#   extrapolates worse), and BPDC's rate decaying to 0.03 instead of 0.001.
# torchrc fit --config reservoir [--trainer.max_epochs 30 --model.init_args.seed 1 ...]
# Provenance: study 'default-reservoir' in sqlite:///runs/defaults/optuna.db, rebuilt by
#   torchrc tune --config reservoir --serial --enqueue-default --trials 3 --seed 0 --study default-reservoir --out runs/defaults
# Its trial #0 is these defaults: hold-out 12.068 mm; of 3 finished trials best #1, 11.876 mm (defaults kept: their test-sweep numbers are the reported ones).
model:
  class_path: torchrc.models.reservoir_ik.ReservoirIK
  init_args:
    robot: asimo
    n_reservoir: 500
    seed: 0
    bpdc_lr: [0.25, 0.03]
    ip_lr: [0.025, 0.0001]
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
trainer:
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        filename: "reservoir-{epoch}"
  max_epochs: 15
  enable_model_summary: false
