# CNN baseline (sequence-to-point): Conv2d over the input-channel axis, 81,766 parameters.
model:
  conv_channels: [128, 64, 32]
  conv_kernels: [7, 7, 9]
  init: authors
train:
  lr: 1.0e-3
