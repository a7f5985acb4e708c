# LSTM encoder-decoder baseline (sequence-to-sequence, autoregressive decoder from a zero token), 151,814 parameters.
model:
  d_model: 128
  e_layers: 1
  init: authors
train:
  lr: 1.0e-4
