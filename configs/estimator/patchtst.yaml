# PatchTST baseline: one shared channel-independent encoder over x', modified RevIN, channel mixer 24 -> 6,
# flatten-linear head; MSE on the 100-step wrench. 470,266 parameters (the authors' count).
model:
  d_model: 128
  n_heads: 8
  e_layers: 2
  d_ff: 512
  patch_len: 24
  dropout: 0.2
  activation: gelu
  use_revin: true
  circular_patch_embedding: true
  gaussian: false
  init: authors
train:
  lr: 1.0e-4
