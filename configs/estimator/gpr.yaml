# Sparse variational GPR baseline (gpytorch SVGP, 6 independent tasks), authors' settings except the ELBO weight:
# num_data = the true number of training samples (authors: the 1,024 initialisation samples, digest §7 item 1).
model:
  num_inducing: 1024          # inducing points per task, initialised from the first 1,024 shuffled training samples
  score_probabilistic: true   # the benchmark also scores it by its mean only (as the authors)
  init: pytorch               # gpytorch's own initialisation (the authors skip initialize_params for GPR)
train:
  lr: 1.0e-3
