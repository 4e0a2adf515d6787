# Search space of `torchrc tune --config mlp` (format: torchrc/distributed/space.py); objective:
# hold-out tool-tip error inside the training data (torchrc.distributed.holdout).
seeds: [0]
params:
  model.init_args.hidden: {type: categorical, choices: [[64, 64], [128, 128], [256, 256], [256, 256, 256]]}
  model.init_args.activation: {type: categorical, choices: [tanh, silu]}
  model.init_args.lr: {type: float, low: 0.001, high: 0.03, log: true}
  model.init_args.weight_decay: {type: float, low: 0.0, high: 0.001}
sampler: {n_startup_trials: 8}
pruner: {n_startup_trials: 4, n_warmup_steps: 20}
