# Search space of `torchrc tune --config rnn` (format: torchrc/distributed/space.py); objective:
# hold-out tool-tip error inside the training data (torchrc.distributed.holdout).
seeds: [0]
params:
  model.init_args.hidden_size: {type: categorical, choices: [64, 128, 256]}
  model.init_args.window: {type: categorical, choices: [8, 16, 32]}
  model.init_args.lr: {type: float, low: 0.001, high: 0.03, log: true}
sampler: {n_startup_trials: 8}
pruner: {n_startup_trials: 4, n_warmup_steps: 30}
