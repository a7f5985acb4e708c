# FDN training profile "paper": the authors' settings (reference digest §2.1-2.2, paper §IV-B).
# Adam (lr 1e-4) with a one-cycle schedule stepped every iteration, 5 epochs, batch 64, gradient clipping 1.0,
# every window (stride 1), seed 0 (the paper reports the mean of seeds 0, 1, 2: run with --seed 1 and --seed 2).
# On the 2-core CPU this is many hours for the default dataset (~250k windows per epoch); use a GPU or "quick".
model_config: estimator/fdn.yaml
epochs: 5
batch_size: 64
lr: 1.0e-4
pct_start: 0.3
grad_clip: 1.0
window_stride: 1
max_steps_per_epoch: null
seed: 0
eval_delays_ms: [100, 1000]
eval_batch_size: 512
eval_all_horizons: true
