# Search space of the per-robot reservoir presets (scripts/tune_presets.py), around the ASIMO-tuned
# defaults of reservoir.yaml: reservoir size, input scale, BPDC schedule, regulariser, training
# length, and intrinsic plasticity's target mean and start rate; the default itself is every
# study's first trial. Objective: extrapolate (torchrc.distributed.holdout): one half the right
# target's outer caps of the training pattern held out (spatial extrapolation), one half the
# default tool left out (tool extrapolation); two seeds per trial. Never the test sweeps. It ranks
# measured configs as the target sweeps do where the leave-one-offset-out objective alone did not
# (docs/hyperparameters.md). Before: offset-out, seeds [0, 1, 2], without mu and ip_lr.0
# (digest b59eeb14988f, the space of the icub preset).
seeds: [0, 1]
objective: extrapolate
params:
  model.init_args.n_reservoir: {type: int, low: 300, high: 700, step: 100}
  model.init_args.input_gain: {type: float, low: 0.03, high: 0.3, log: true}
  model.init_args.bpdc_lr.0: {type: float, low: 0.1, high: 0.5, log: true}
  model.init_args.bpdc_lr.1: {type: float, low: 0.01, high: 0.1, log: true}
  model.init_args.eps: {type: float, low: 0.001, high: 0.005, log: true}
  trainer.max_epochs: {type: int, low: 5, high: 25}
  model.init_args.mu: {type: float, low: 0.05, high: 0.2, log: true}
  model.init_args.ip_lr.0: {type: float, low: 0.01, high: 0.06, log: true}
sampler: {n_startup_trials: 6, seed: 0}
pruner: {n_startup_trials: 3, n_warmup_steps: 3}
