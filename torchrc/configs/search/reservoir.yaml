# Search space of `torchrc tune --config reservoir` (format: torchrc/distributed/space.py).
# The objective is the hold-out tool-tip error inside the training data (torchrc.distributed.holdout),
# never the test sweeps. Around the shipped preset (reservoir.yaml): input scale, the BPDC
# schedule, the regulariser and the training length.
seeds: [0]
params:
  model.init_args.input_gain: {type: float, low: 0.03, high: 0.3, log: true}
  model.init_args.bpdc_lr.0: {type: float, low: 0.05, high: 0.5, log: true}
  model.init_args.bpdc_lr.1: {type: float, low: 0.003, high: 0.1, log: true}
  model.init_args.eps: {type: float, low: 0.0005, high: 0.01, log: true}
  trainer.max_epochs: {type: int, low: 5, high: 30}
sampler: {n_startup_trials: 8}
pruner: {n_startup_trials: 4, n_warmup_steps: 3}
