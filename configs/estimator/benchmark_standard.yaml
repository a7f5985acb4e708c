# `fdn benchmark --profile standard`: everything - FDN, the ten baselines, the seven Table V ablations - with a
# second seed for FDN and the three best baselines (ranked after the first seed by their mean normalised error at
# 100 ms), sized for <= 2 h on this 2-core CPU; the benchmark prints its estimate (measured here) before it starts,
# and resumes where it stopped when re-run with the same --out.
# Training: the CPU budget schedule of the quick profile (300 steps of 64 windows per model, window stride 10,
# peak LR 1e-3, one-cycle) - about 1.5 % of the authors' 19.4k steps; quote the tables as a budget run.
# Scoring: whole test episodes; Table V over all 100 horizon steps on the normalised scale (the paper's protocol).
name: standard
description: "FDN, the ten baselines and the seven ablations; seed 0, plus seed 1 for FDN and the three best baselines; 300 training steps per model (CPU budget), whole test episodes."
models: [fdn, minn, rbf, gpr, lstm, cnn, lstm_ed, transformer, patchtst, patchtst_gaussian, itransformer]
ablations: [wo_fef, wo_fef_w, wo_fef_moe, wo_fpf, wo_modspec, wo_trdhead, wo_reshead]
seeds: [0]
extra_seeds: [1]
best_baselines: 3
train: {epochs: 5, batch_size: 64, lr: 1.0e-3, window_stride: 10, max_steps_per_epoch: 60, pct_start: 0.3, grad_clip: 1.0}
model_train:
  # GPR: 1,024 inducing points x 6 tasks cost ~1.6 s per step on one core, so 100 steps; with so few steps the
  # authors' lr 1e-3 and gpytorch's default lengthscale (0.69 in 24 z-scored dimensions: every kernel value ~e^-50)
  # leave it at its prior mean, hence peak lr 1e-2 and an initial lengthscale of sqrt(24) (budget deviations).
  gpr: {max_steps_per_epoch: 20, lr: 1.0e-2}
model_overrides:
  gpr: {lengthscale_init: 4.9}
curve_horizons: [1, 5, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
ablation_all_horizons: true
ablation_segment_s: 60   # Table V on the centred 60 s of windows of each test episode (Tables II-IV: whole episodes)
latency_reps: 200
