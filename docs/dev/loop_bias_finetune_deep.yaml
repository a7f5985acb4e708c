# experiment: fine-tune the shipped FDN on the default training episodes + deeper operator plunges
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
eval_all_horizons: false
# the default dataset's own test split (the split rule on the merged directory would pick deep episodes too);
# session 5 listed stiff-6 in place of stiff-4 here
test_episodes: [soft-1, soft-4, stiff-3, stiff-4]
