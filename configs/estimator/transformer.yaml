# Transformer encoder-decoder with generative inference (sequence-to-sequence), 680,838 parameters.
model:
  d_model: 128
  n_heads: 8
  e_layers: 2
  d_layers: 1
  d_ff: 512
  label_len: 50     # decoder input: last 50 input rows + 100 zero rows
  dropout: 0.2
  activation: gelu
  init: authors
train:
  lr: 1.0e-4
