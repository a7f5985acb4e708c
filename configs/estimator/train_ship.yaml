# FDN training profile of the shipped default estimator (`estimator.load("default")`, estimator/weights/default).
# Stronger than "quick" (300 steps): 8 epochs x 250 steps = 2,000 Adam steps (128,000 windows, ~5.6 passes over
# the 22.7k stride-10 training windows of the default dataset), peak LR 1e-3 on a one-cycle schedule, scored on
# EVERY window of the whole test episodes (eval_segment_s: null), all horizons. Reproduce with
#   fdn simulate --out outputs/demo/data
#   fdn train --data outputs/demo/data --out outputs/ship --profile quick --config configs/estimator/train_ship.yaml
# (about 25-40 min on the 2-core CPU, evaluation included). tests/test_shipped_estimator.py checks that the shipped
# checkpoint was trained with exactly this configuration, at torch's default thread count (its train_config
# num_threads: null); the weights depend on the count (docs/dev/regeneration.md, "Reproducing to the last digit").
model_config: estimator/fdn.yaml
epochs: 8
batch_size: 64
lr: 1.0e-3
pct_start: 0.3
grad_clip: 1.0
window_stride: 10
max_steps_per_epoch: 250
seed: 0
eval_delays_ms: [100, 1000]
eval_batch_size: 512
eval_segment_s: null
eval_all_horizons: true
