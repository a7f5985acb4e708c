# PatchTST-Gaussian baseline: PatchTST with mu + logvar heads (logvar clamped to [-10, 2]), Gaussian NLL on the
# full 100-step wrench. 534,366 parameters (the authors' count).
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
  gaussian: true
  init: authors
train:
  lr: 1.0e-4
