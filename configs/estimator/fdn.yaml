# FDN model, paper-faithful defaults (authors' code, digest §1.0): 1,950,178 parameters for n_joints = 6.
# Loaded with estimator.models.FDNConfig.from_yaml("estimator/fdn.yaml") (reads the `model` section; unknown keys
# are an error). Table V ablations: configs/estimator/fdn_ablations.yaml or FDNConfig.ablation(name).
model:
  n_joints: 6            # n; 7 for RH20T-style pretraining with channel masks
  seq_len: 100           # L, history samples (1 s at 100 Hz)
  pred_len: 100          # T, horizon samples
  n_outputs: 6           # fx fy fz mx my mz
  d_model: 128
  n_heads: 8
  e_layers: 2
  d_ff: 512
  dropout: 0.2
  activation: gelu
  patch_len: 24          # P = S (stride), N = 5 patches
  q0_hidden: 128
  n_filters: 32          # M FEF experts
  cutoff_hz: 1.0         # f_c trend / residual split
  denoise_cutoff_hz: 15.0
  fs_hz: 100.0
  filter_order: 8        # Butterworth magnitude order r
  logvar_min: -10.0
  logvar_max: 2.0
  sample_logvar_max: 3.0
  # ablation switches (Table V)
  use_revin: true
  use_fef: true
  fef_weighting: true
  use_fpf: true
  modality_specific: true
  trend_head: true
  residual_head: true
  mask_u: false
  # authors' behaviour (true/true/false); flip for the named improvements (digest §7)
  circular_patch_embedding: true
  sample_at_inference: true
  filter_residual_variance: false
  init: authors          # authors | pytorch
