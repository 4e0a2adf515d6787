# Search space of the per-robot reservoir presets (scripts/tune_presets.py): a NARROW range around
# the ASIMO-tuned defaults of reservoir.yaml (input scale, BPDC schedule, regulariser, training
# length), sized for a small budget; the default itself is every study's first trial. Objective:
# the hold-out tool-tip error inside the training data (torchrc.distributed.holdout), never the
# test sweeps.
seeds: [0]
params:
  model.init_args.input_gain: {type: float, low: 0.05, high: 0.2, log: true}
  model.init_args.bpdc_lr.0: {type: float, low: 0.1, high: 0.5, log: true}
  model.init_args.bpdc_lr.1: {type: float, low: 0.01, high: 0.1, log: true}
  model.init_args.eps: {type: float, low: 0.001, high: 0.005, log: true}
  trainer.max_epochs: {type: int, low: 8, high: 25}
sampler: {n_startup_trials: 5, seed: 0}
pruner: {n_startup_trials: 3, n_warmup_steps: 3}
