# MINN baseline (point-to-point x'_t -> W_t), authors' settings (reference digest §2.3): 3,974 parameters.
# Loaded by estimator.models.registry ("minn"); `train` holds the authors' training overrides (lr).
model:
  d_model: 128      # hidden width
  e_layers: 1       # hidden layers
  activation: gelu
  init: authors
train:
  lr: 1.0e-4
