# `fdn benchmark --profile budget`: does the comparison depend on the training budget? FDN and the four baselines
# whose standard-profile (300-step) results decide the paper's findings - LSTM (best deterministic HF wRMSE), CNN
# (best LF pRMSE), PatchTST and PatchTST-Gaussian (the "distribution parameterisation" finding) - and the two
# ablations of the heads finding (w/o TrdHead, w/o ResHead; Table V as in the standard profile) retrained at
# 1,000 steps (5 epochs x 200 steps of 64 windows, window stride 10, peak LR 1e-3, one-cycle: 3.3x the standard
# profile, half the shipped estimator's 2,000), seed 0, scored like the standard profile (whole test episodes,
# t_delay 100 ms and 1,000 ms). About 75 min on this 2-core CPU; the benchmark prints its estimate first.
name: budget
description: "FDN, LSTM, CNN, PatchTST, PatchTST-Gaussian, the constant predictor and the w/o TrdHead / w/o ResHead ablations at 1,000 training steps per model (3.3x the standard profile); 1 seed; whole test episodes."
models: [fdn, lstm, cnn, patchtst, patchtst_gaussian]
ablations: [wo_trdhead, wo_reshead]
seeds: [0]
train: {epochs: 5, batch_size: 64, lr: 1.0e-3, window_stride: 10, max_steps_per_epoch: 200, pct_start: 0.3, grad_clip: 1.0}
curve_horizons: [1, 5, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
ablation_all_horizons: true
ablation_segment_s: 60   # Table V on the centred 60 s of windows of each test episode, as the standard profile
latency_reps: 200
