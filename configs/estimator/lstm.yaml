# LSTM baseline (sequence-to-point x'_{t-99..t} -> W_t): LayerNorm-LSTM cell + linear head, 80,902 parameters.
model:
  d_model: 128
  e_layers: 1
  init: authors
train:
  lr: 1.0e-4
