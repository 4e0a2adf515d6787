# Search space of `torchrc tune --config esn` (format: torchrc/distributed/space.py); objective:
# hold-out tool-tip error inside the training data, mean over three reservoirs.
seeds: [0, 1, 2]
params:
  model.init_args.ridge: {type: float, low: 1.0e-6, high: 1.0, log: true}
  model.init_args.feedback_noise: {type: float, low: 0.0, high: 0.05}
  model.init_args.input_encoding: {type: categorical, choices: [standard, identity]}
sampler: {n_startup_trials: 8}
