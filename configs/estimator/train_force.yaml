# FDN for the force loop: trained on constant-force task records (`fdn simulate-force`), i.e. on the motions a
# force controller on fdn_env/ForceGrinding-v0 makes (infeed while traversing at 1-2 mm/s, strength 0.8-2x),
# which the paper-layout default dataset does not contain. 6 epochs x 250 steps = 1,500 Adam steps, window
# stride 5, peak LR 1e-3, scored on every window of the held-out force episodes. Reproduce with
#   fdn simulate-force --out outputs/force/data
#   fdn train --data outputs/force/data --out outputs/force/fdn --profile quick --config configs/estimator/train_force.yaml
model_config: estimator/fdn.yaml
epochs: 6
batch_size: 64
lr: 1.0e-3
pct_start: 0.3
grad_clip: 1.0
window_stride: 5
max_steps_per_epoch: 250
seed: 0
eval_delays_ms: [100, 1000]
eval_batch_size: 512
eval_segment_s: null
eval_all_horizons: true
