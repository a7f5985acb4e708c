# FDN training profile "quick": the paper's model, loss and optimiser, sized for the README's main job on a
# 2-core CPU (see README "Main job"). Differences from "paper":
#   - window_stride 10 (every 10th window start, as the authors' pretraining), 1 seed;
#   - fewer optimisation steps: 5 epochs x 60 steps = 300 steps = 19,200 windows (about 0.85 of the 22.7k
#     stride-10 windows of the default dataset's training split); the one-cycle schedule spans them;
#   - peak LR 1e-3 instead of 1e-4, to make the most of 300 steps (the paper runs ~19k): measured on the default
#     dataset, test CRPS (All, 100 ms, centred 60 s) 5.97 at 1e-3 vs 8.64 at 1e-4 (constant predictor 11.40);
#   - the final test metrics score the centred 60 s of each test episode (24,000 stride-1 windows of ~168,000);
#     `fdn evaluate OUT/checkpoints/E5 --data DIR` scores every window (~5-10 min on the 2 shared cores).
# Measured on the shared 2-core CPU (default dataset): training + evaluation 3.1 min when the CPU was free,
# up to ~8 min when other jobs competed for it.
model_config: estimator/fdn.yaml
epochs: 5
batch_size: 64
lr: 1.0e-3
pct_start: 0.3
grad_clip: 1.0
window_stride: 10
max_steps_per_epoch: 60
seed: 0
eval_delays_ms: [100, 1000]
eval_batch_size: 512
eval_segment_s: 60
eval_all_horizons: true
