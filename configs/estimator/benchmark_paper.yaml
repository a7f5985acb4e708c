# `fdn benchmark --profile paper`: the authors' schedule (reference digest §2.1-2.3) for GPU users - every model and
# ablation, seeds 0, 1, 2, 5 epochs over every training window (stride 1, batch 64, ~3.9k steps/epoch on the
# default dataset), Adam with each model's own learning rate (its YAML `train.lr`: 1e-4, GPR and CNN 1e-3),
# one-cycle, gradient clipping 1.0. Days on this 2-core CPU; the printed estimate is measured on the machine it runs on.
name: paper
description: "The authors' schedule: FDN, the ten baselines and the seven ablations; seeds 0, 1, 2; 5 epochs over every window."
models: [fdn, minn, rbf, gpr, lstm, cnn, lstm_ed, transformer, patchtst, patchtst_gaussian, itransformer]
ablations: [wo_fef, wo_fef_w, wo_fef_moe, wo_fpf, wo_modspec, wo_trdhead, wo_reshead]
seeds: [0, 1, 2]
authors_lr: true
train: {epochs: 5, batch_size: 64, lr: 1.0e-4, window_stride: 1, max_steps_per_epoch: null, pct_start: 0.3, grad_clip: 1.0}
curve_horizons: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
ablation_all_horizons: true
latency_reps: 1000
