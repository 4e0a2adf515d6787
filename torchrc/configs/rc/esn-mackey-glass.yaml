# Echo-state task for `torchrc tune --config esn-mackey-glass`: one-step prediction of Mackey-Glass
# (tau = 17, RK4 with h = 0.1, one sample per time unit), an ESN of 500 tanh units with a ridge
# readout on [u, x] (torchrc.distributed.rc_task). The first 80 % of the series is the training
# part (its last quarter scores a trial: validation NRMSE), the last 20 % the test part, never read
# by the search. The values below are a hand-set starting point, not a tuned result.
task:
  dataset: mackey_glass
  args: {n: 6001, tau: 17, h: 0.1, dt: 1.0}
  train: 0.8
  validation: 0.25
  washout: 500
  dtype: float64
reservoir:
  n_reservoir: 500
  spectral_radius: 0.9
  leak_rate: 0.3
  input_scaling: 1.0
  bias: 0.0
  connectivity: 0.1
  readout_inputs: true
  seed: 0
readout:
  alpha: 1.0e-8
