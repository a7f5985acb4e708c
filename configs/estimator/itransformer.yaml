# iTransformer baseline: variate tokens Linear(100 -> 128), 2 encoder layers, modified RevIN, channel mixer 24 -> 6,
# Linear(128 -> 100). 422,778 parameters.
model:
  d_model: 128
  n_heads: 8
  e_layers: 2
  d_ff: 512
  dropout: 0.2
  activation: gelu
  use_revin: true
  init: authors
train:
  lr: 1.0e-4
