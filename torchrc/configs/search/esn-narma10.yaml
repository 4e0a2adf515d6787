# Search space of the echo-state task esn-narma10 (torchrc/configs/rc/esn-narma10.yaml): spectral radius, leak
# rate, input scaling, bias and the ridge alpha; the objective is the validation NRMSE at the end
# of the training part (torchrc.distributed.rc_task), never the test part. Three reservoir seeds
# per trial.
seeds: [0, 1, 2]
params:
  reservoir.spectral_radius: {type: float, low: 0.1, high: 2.0, log: true}
  reservoir.leak_rate: {type: float, low: 0.02, high: 1.0, log: true}
  reservoir.input_scaling: {type: float, low: 0.01, high: 5.0, log: true}
  reservoir.bias: {type: float, low: 0.0, high: 2.0}
  readout.alpha: {type: float, low: 1.0e-12, high: 1.0e-2, log: true}
sampler: {n_startup_trials: 10}
