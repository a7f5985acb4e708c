"""The paper's ten baselines (Sec. IV-C, reference digest §2.3), built from FDN's shared layers.

Point-to-point (x'_t -> W_t): :class:`~estimator.models.baselines.point.MINN`,
:class:`~estimator.models.baselines.point.RBFNetwork`, :class:`~estimator.models.baselines.gpr.SparseGPR`.
Sequence-to-point: :class:`~estimator.models.baselines.seq2point.LSTMEstimator`,
:class:`~estimator.models.baselines.seq2point.CNNEstimator`.
Sequence-to-sequence: :class:`~estimator.models.baselines.seq2seq.LSTMEncDec`,
:class:`~estimator.models.baselines.seq2seq.TransformerEncDec`, :class:`~estimator.models.baselines.patchtst.PatchTST`
(and PatchTST-Gaussian), :class:`~estimator.models.baselines.itransformer.ITransformer`.
Configs in :mod:`estimator.models.baselines.config` (YAML: ``configs/estimator/<name>.yaml``); look them up by name
through :mod:`estimator.models.registry`. Modules import lazily (gpytorch only for GPR).
"""
