# Search space of the per-robot reservoir presets (scripts/tune_presets.py), around the ASIMO-tuned
# defaults of reservoir.yaml: reservoir size, input scale, BPDC schedule, regulariser, training
# length; the default itself is every study's first trial. Objective: leave-one-offset-out
# (torchrc.distributed.holdout): the networks train on the other training tools and predict the
# left-out tool's whole pattern (the default tool: the one whose removal keeps every direction of
# tool variation), three seeds per trial because that score's seed spread is ~15 %. Never the test
# sweeps. (The previous presets used the interpolating hold-out, which preferred configs that
# extrapolate worse: docs/hyperparameters.md.)
seeds: [0, 1, 2]
objective: offset-out
params:
  model.init_args.n_reservoir: {type: int, low: 300, high: 700, step: 100}
  model.init_args.input_gain: {type: float, low: 0.03, high: 0.3, log: true}
  model.init_args.bpdc_lr.0: {type: float, low: 0.1, high: 0.5, log: true}
  model.init_args.bpdc_lr.1: {type: float, low: 0.01, high: 0.1, log: true}
  model.init_args.eps: {type: float, low: 0.001, high: 0.005, log: true}
  trainer.max_epochs: {type: int, low: 5, high: 25}
sampler: {n_startup_trials: 6, seed: 0}
pruner: {n_startup_trials: 3, n_warmup_steps: 3}
