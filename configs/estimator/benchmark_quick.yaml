# `fdn benchmark --profile quick`: FDN + the four most informative baselines + the constant predictor, 1 seed,
# sized for <= 30 min on this 2-core CPU (the benchmark prints its own estimate, measured on the machine, first).
#   GPR        - the paper's strongest baseline (best pRMSE), probabilistic; scored both ways (mean only / variance)
#   LSTM       - the paper's best deterministic HF baseline (wRMSE)
#   PatchTST and PatchTST-Gaussian - the paper's finding "distribution parameterisation helps wRMSE, costs pRMSE"
# Training: the FDN quick schedule for every model (5 epochs x 60 steps of 64 windows, window stride 10, peak LR 1e-3,
# one-cycle), instead of the authors' ~19k steps: a budget run, say so when quoting its numbers.
# Scoring: the whole test episodes (every stride-1 window), t_delay 100 ms and 1,000 ms.
name: quick
description: "FDN, GPR, LSTM, PatchTST, PatchTST-Gaussian and the constant predictor; 1 seed; 300 training steps per model (CPU budget), whole test episodes."
models: [fdn, gpr, lstm, patchtst, patchtst_gaussian]
ablations: []
seeds: [0]
train: {epochs: 5, batch_size: 64, lr: 1.0e-3, window_stride: 10, max_steps_per_epoch: 60, pct_start: 0.3, grad_clip: 1.0}
model_train:
  # GPR: 1,024 inducing points x 6 tasks cost ~1.6 s per step on one core, so 100 steps; with so few steps the
  # authors' lr 1e-3 and gpytorch's default lengthscale (0.69 in 24 z-scored dimensions: every kernel value ~e^-50)
  # leave it at its prior mean, hence peak lr 1e-2 and an initial lengthscale of sqrt(24) (budget deviations).
  gpr: {max_steps_per_epoch: 20, lr: 1.0e-2}
model_overrides:
  gpr: {lengthscale_init: 4.9}
curve_horizons: [1, 5, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
ablation_all_horizons: false
latency_reps: 200
