# Search space of the per-robot MLP presets (scripts/tune_presets.py): a NARROW range around the
# defaults of mlp.yaml (learning rate, width/depth, weight decay), sized for a budget of a few
# trials; the default itself is every study's first trial and a later trial worse than it at
# epoch 30 is pruned. Objective: leave-one-offset-out (torchrc.distributed.holdout): trained on
# the other training tools, the left-out tool's whole pattern predicted (the default tool: the one
# whose removal keeps every direction of tool variation). Never the test sweeps.
seeds: [0]
objective: offset-out
params:
  model.init_args.hidden: {type: categorical, choices: [[256, 256], [256, 256, 256]]}
  model.init_args.lr: {type: float, low: 0.001, high: 0.01, log: true}
  model.init_args.weight_decay: {type: categorical, choices: [0.0, 0.0001]}
sampler: {n_startup_trials: 5, seed: 0}
pruner: {n_startup_trials: 1, n_warmup_steps: 30}
