# Echo-state task for `torchrc tune --config esn-narma10`: NARMA-10 (Atiya & Parlos 2000,
# u ~ U[0, 0.5]), an ESN of 500 tanh units with a ridge readout on [u, x]
# (torchrc.distributed.rc_task). The first 75 % of the series is the training part (its last
# sixth scores a trial: validation NRMSE), the last 25 % the test part, never read by the search.
# The values below are a hand-set starting point, not a tuned result.
task:
  dataset: narma
  args: {n: 8000, order: 10, seed: 0}
  train: 0.75
  validation: 0.1667
  washout: 200
  dtype: float64
reservoir:
  n_reservoir: 500
  spectral_radius: 0.9
  leak_rate: 1.0
  input_scaling: 1.0
  bias: 0.0
  connectivity: 0.1
  readout_inputs: true
  seed: 0
readout:
  alpha: 1.0e-8
