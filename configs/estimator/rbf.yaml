# RBF network baseline (point-to-point): 28 normalised Gaussian kernels + linear map, 868 parameters.
model:
  n_kernels: 28
  init: authors     # + centres U(-1, 1), log-shapes 0
train:
  lr: 1.0e-4        # the authors' loop sets 1e-4 (their script's 1e-3 is overwritten)
