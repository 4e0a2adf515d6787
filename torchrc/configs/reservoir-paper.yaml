# The paper's exact configuration (Table I, section IV.A): raw inputs in metres. The paper gives no
# epoch count; 100 epochs: see docs/hyperparameters.md.
# torchrc fit --config reservoir-paper   [--trainer.max_epochs 50 --model.init_args.seed 1 ...]
model:
  class_path: torchrc.models.reservoir_ik.ReservoirIK
  init_args:
    robot: asimo
    n_reservoir: 500
    seed: 0
    bpdc_lr: [0.25, 0.001]
    ip_lr: [0.025, 0.0001]
    eps: 0.002
    mu: 0.1
    learn_cycles: 5
    washout_cycles: 1
    settle_steps: 30
    input_encoding: raw
data:
  class_path: torchrc.data.PaperData
  init_args:
    mode: sequence
trainer:
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        filename: "reservoir-paper-{epoch}"
  max_epochs: 100
  enable_model_summary: false
