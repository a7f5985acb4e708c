# Table V ablations as overrides of configs/estimator/fdn.yaml `model` (same as estimator.models.ABLATIONS).
full: {}
wo_fef: {use_fef: false}
wo_fef_w: {fef_weighting: false}
wo_fef_moe: {fef_weighting: false, n_filters: 1}
wo_fpf: {use_fpf: false}
wo_modspec: {modality_specific: false}
wo_trdhead: {trend_head: false}
wo_reshead: {residual_head: false}
