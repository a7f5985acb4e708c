# Fine-tuning (transfer) profile: adapt a trained FDN (the shipped default) to the constant-force task's records.
#   fdn simulate-force --out outputs/force/data
#   fdn train --data outputs/force/data --out outputs/force/finetune --profile quick \
#       --config configs/estimator/train_finetune_force.yaml --init default
# The weights, model config and normalisation statistics come from --init (as the paper reuses its pretraining
# statistics downstream); a lower peak LR than training from scratch (1e-3) keeps what the operator data taught.
model_config: estimator/fdn.yaml
epochs: 3
batch_size: 64
lr: 2.0e-4
pct_start: 0.3
grad_clip: 1.0
window_stride: 5
max_steps_per_epoch: 150
seed: 0
eval_delays_ms: [100, 1000]
eval_batch_size: 512
eval_segment_s: null
eval_all_horizons: true
