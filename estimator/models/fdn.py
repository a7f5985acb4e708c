"""Frequency-aware Decomposition Network (FDN, paper Sec. III; authors' layer layout in digest §1).

Input ``x`` (B, L, 5n) = ``[dq, qdot, qddot, u, q0]`` (z-scored), optional ``channel_mask`` (B, 5n) bool.
Output :class:`FDNOutput` with trend, residual mean ``mu``, residual log-variance ``logvar`` and an optional
Gaussian residual ``sample``, each (B, T, 6) in normalised output units. The predictive mean is ``trend + mu``
and the predictive std ``exp(logvar / 2)`` (for ``residual_head=False`` the model is deterministic, std 0).

Two implementations share the same parameters and give equal outputs (tested to 1e-5):

* ``"reference"``: the authors' computation step by step (four encoder calls, FFT-domain FEF and FPF).
* ``"fused"`` (default): the four modality encoders run as one batched call on stacked weights, FEF/FPF as
  exact DFT/filter matrix products, FPF folded into the head weights, RevIN de-normalisation and the q0
  latent folded into the channel mixer. Differentiable, so it is also the fast training path.

``FDN.fast_forecaster()`` returns a :class:`estimator.models.fast.FastFDN` snapshot for inference.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal, NamedTuple

import torch
from torch import Tensor, nn

from estimator.models.fdn_config import MODALITIES, FDNConfig
from estimator.models.init import initialize_params
from estimator.models.layers.fef import FrequencyEnhancementFilter
from estimator.models.layers.fpf import FrequencyPassFilter
from estimator.models.layers.heads import FlattenLinearHeads
from estimator.models.layers.mlp import LayerNormMLP
from estimator.models.layers.patch_encoder import PatchTSTEncoder
from estimator.models.layers.revin import revin_denormalize_latents, revin_normalize

if TYPE_CHECKING:  # pragma: no cover
    from estimator.models.fast import FastFDN

__all__ = ["FDN", "FDNOutput", "FDNConfig", "count_parameters", "describe"]

Implementation = Literal["reference", "fused"]


class FDNOutput(NamedTuple):
    """FDN forecast, each (B, T, 6) in normalised output units.

    trend: low-frequency forecast. mu: residual mean (band-passed). logvar: residual log-variance (clamped).
    sample: ``mu + exp(logvar/2) * eps`` when sampling was requested, else ``None``.
    """

    trend: Tensor
    mu: Tensor
    logvar: Tensor
    sample: Tensor | None


class FDN(nn.Module):
    """FDN for ``config.n_joints`` joints; see the module docstring for shapes.

    Args:
        config: hyperparameters and ablation switches (default: the paper's FDN for n = 6).
        seed: if given, parameters are initialised from this seed without touching the global RNG.
        implementation: 'fused' (fast, default) or 'reference' (the authors' step-by-step computation).
    """

    def __init__(self, config: FDNConfig | None = None, seed: int | None = None,
                 implementation: Implementation = "fused"):
        super().__init__()
        self.config = cfg = config if config is not None else FDNConfig()
        self.implementation = implementation
        if seed is None:
            self._build(cfg, None)
        else:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(int(seed))
                self._build(cfg, torch.Generator().manual_seed(int(seed)))

    # ------------------------------------------------------------------------------------------------ build
    def _build(self, cfg: FDNConfig, generator: torch.Generator | None) -> None:
        n, c4 = cfg.n_joints, cfg.n_time_varying
        self.fef = (
            FrequencyEnhancementFilter(cfg.seq_len, c4, cfg.n_filters, gated=cfg.fef_weighting) if cfg.use_fef else None
        )
        names = MODALITIES if cfg.modality_specific else ("shared",)
        self.encoders = nn.ModuleDict({
            name: PatchTSTEncoder(cfg.seq_len, cfg.patch_len, cfg.d_model, cfg.n_heads, cfg.e_layers, cfg.d_ff,
                                  cfg.dropout, cfg.activation, circular=cfg.circular_patch_embedding)
            for name in names
        })
        self.q0_encoder = LayerNormMLP(n, cfg.d_model, cfg.q0_hidden, cfg.dropout, cfg.activation)
        self.channel_mixer = nn.Linear(c4, cfg.n_outputs)
        head_names = (("trend",) if cfg.trend_head else ()) + (("mu", "logvar") if cfg.residual_head else ())
        self.heads = FlattenLinearHeads(cfg.n_patches * cfg.d_model, cfg.pred_len, cfg.dropout, head_names)
        self.fpf_trend: FrequencyPassFilter | None = None
        self.fpf_residual: FrequencyPassFilter | None = None
        if cfg.use_fpf:
            if cfg.trend_head:
                lp_cut = cfg.cutoff_hz if cfg.residual_head else cfg.denoise_cutoff_hz
                self.fpf_trend = FrequencyPassFilter(cfg.pred_len, cfg.fs_hz, "low", lp_cut, order=cfg.filter_order)
            if cfg.residual_head:
                if cfg.trend_head:
                    self.fpf_residual = FrequencyPassFilter(cfg.pred_len, cfg.fs_hz, "band", cfg.cutoff_hz,
                                                            cfg.denoise_cutoff_hz, order=cfg.filter_order)
                else:
                    self.fpf_residual = FrequencyPassFilter(cfg.pred_len, cfg.fs_hz, "low", cfg.denoise_cutoff_hz,
                                                            order=cfg.filter_order)
        if cfg.init == "authors":
            initialize_params(self, generator)
        if cfg.mask_u and cfg.modality_specific:
            self.encoders["u"].requires_grad_(False)

    # ------------------------------------------------------------------------------------------------ helpers
    @property
    def encoded_modalities(self) -> tuple[str, ...]:
        """Modalities whose encoder runs (u is skipped when ``mask_u``)."""
        return tuple(m for m in MODALITIES if not (self.config.mask_u and m == "u"))

    def effective_mask(self, channel_mask: Tensor | None, batch: int, device: torch.device) -> Tensor | None:
        """(B, 5n) bool mask after validation and ``mask_u``; ``None`` when every channel is valid."""
        cfg = self.config
        if channel_mask is not None:
            if channel_mask.dtype != torch.bool:
                raise TypeError(f"FDN: channel_mask must be bool, got {channel_mask.dtype}")
            if channel_mask.shape == (cfg.n_inputs,):
                channel_mask = channel_mask.expand(batch, cfg.n_inputs)
            if channel_mask.shape != (batch, cfg.n_inputs):
                raise ValueError(f"FDN: channel_mask must be ({batch}, {cfg.n_inputs}) bool, "
                                 f"got {tuple(channel_mask.shape)}")
        if cfg.mask_u:
            base = channel_mask if channel_mask is not None else torch.ones(batch, cfg.n_inputs, dtype=torch.bool,
                                                                           device=device)
            channel_mask = base.clone()
            channel_mask[:, cfg.channel_slice("u")] = False
        return channel_mask

    def _check_input(self, x: Tensor) -> None:
        cfg = self.config
        if x.ndim != 3 or x.shape[1:] != (cfg.seq_len, cfg.n_inputs):
            raise ValueError(f"FDN: expected x of shape (B, {cfg.seq_len}, {cfg.n_inputs}) = (B, L, 5n), "
                             f"got {tuple(x.shape)}")

    # ------------------------------------------------------------------------------------------------ forward
    def forward(self, x: Tensor, channel_mask: Tensor | None = None, sample: bool | None = None,
                generator: torch.Generator | None = None) -> FDNOutput:
        """Forecast from histories ``x`` (B, L, 5n); see :class:`FDNOutput`.

        ``sample``: draw the Gaussian residual sample; ``None`` = in training mode, or in eval mode when
        ``config.sample_at_inference`` (authors: True). ``generator`` seeds the draw.
        """
        self._check_input(x)
        x = x.float()
        if self.implementation == "reference":
            trend, mu, logvar = self._forward_reference(x, channel_mask)
        elif self.implementation == "fused":
            from estimator.models.fused import fused_forward

            mask = self.effective_mask(channel_mask, x.shape[0], x.device)
            trend, mu, logvar = fused_forward(self.config, self._fused_weights(), x, mask, training=self.training)
        else:
            raise ValueError(f"FDN.implementation must be 'reference' or 'fused', got {self.implementation!r}")
        return self._finish(trend, mu, logvar, sample, generator)

    def _forward_reference(self, x: Tensor, channel_mask: Tensor | None) -> tuple[Tensor, Tensor, Tensor]:
        """The authors' step-by-step forward (digest §1.2): returns raw-clamped (trend, mu, logvar)."""
        cfg = self.config
        b, n, c4 = x.shape[0], cfg.n_joints, cfg.n_time_varying
        mask = self.effective_mask(channel_mask, b, x.device)
        if mask is None:
            mask = torch.ones(b, cfg.n_inputs, dtype=torch.bool, device=x.device)
        x = x.masked_fill(~mask[:, None, :], 0.0)
        x_delta, q0 = x[..., :c4], x[..., c4:]
        mask_delta = mask[:, :c4]
        if cfg.use_revin:
            x_delta, mean, std = revin_normalize(x_delta, mask_delta)
        if self.fef is not None:
            x_delta = self.fef(x_delta)
        x_delta = x_delta.masked_fill(~mask_delta[:, None, :], 0.0)
        if cfg.modality_specific:
            latents = []
            for k, name in enumerate(MODALITIES):
                chunk = x_delta[..., k * n:(k + 1) * n]
                if name in self.encoded_modalities:
                    latents.append(self.encoders[name](chunk))
                else:
                    latents.append(x.new_zeros(b, n, cfg.n_patches, cfg.d_model))
            enc = torch.cat(latents, dim=1)
        else:
            n_enc = len(self.encoded_modalities) * n
            enc = self.encoders["shared"](x_delta[..., :n_enc])
            if n_enc < c4:
                enc = torch.cat([enc, enc.new_zeros(b, c4 - n_enc, cfg.n_patches, cfg.d_model)], dim=1)
        if cfg.use_revin:
            enc = revin_denormalize_latents(enc, mean, std)
        ic = self.q0_encoder(q0[:, 0:1, :])  # (B, 1, D)
        enc = torch.cat([enc[:, :n] + ic[:, :, None, :], enc[:, n:]], dim=1)
        z = self.channel_mixer(enc.transpose(1, 3)).transpose(1, 3)  # (B, 6, N, D)
        heads = self.heads(z)
        zeros = x.new_zeros(b, cfg.pred_len, cfg.n_outputs)
        trend = heads.get("trend", zeros)
        mu = heads.get("mu", zeros)
        logvar = heads.get("logvar", zeros)
        if self.fpf_trend is not None:
            trend = self.fpf_trend(trend)
        if cfg.residual_head:
            logvar = logvar.clamp(cfg.logvar_min, cfg.logvar_max)
            if self.fpf_residual is not None:
                mu = self.fpf_residual(mu)
        return trend, mu, logvar

    def _fused_weights(self):  # noqa: ANN202 - FusedWeights (imported lazily)
        """Stacked weights for the fused path; cached while no gradient is needed and no parameter changed."""
        from estimator.models.fused import fused_weights

        if torch.is_grad_enabled() and any(p.requires_grad for p in self.parameters()):
            self._fused_cache = None
            return fused_weights(self)
        key = tuple((id(p), p._version) for p in self.parameters())
        cache = getattr(self, "_fused_cache", None)
        if cache is None or cache[0] != key:
            with torch.no_grad():
                cache = (key, fused_weights(self).detached())
            self._fused_cache = cache
        return cache[1]

    def _finish(self, trend: Tensor, mu: Tensor, raw_logvar: Tensor, sample: bool | None,
                generator: torch.Generator | None) -> FDNOutput:
        """Apply the optional residual-variance filter and draw the residual sample if requested."""
        cfg = self.config
        filt = self.fpf_residual if (cfg.filter_residual_variance and cfg.residual_head) else None
        logvar = raw_logvar if filt is None else filt.filter_variance(raw_logvar.exp()).log()
        if sample is None:
            sample = self.training or cfg.sample_at_inference
        if not sample:
            return FDNOutput(trend, mu, logvar, None)
        if not cfg.residual_head:
            return FDNOutput(trend, mu, logvar, torch.zeros_like(mu))
        eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        noise = torch.exp(0.5 * raw_logvar.clamp(max=cfg.sample_logvar_max)) * eps
        if filt is not None:
            noise = filt(noise, use_matrix=True)
        return FDNOutput(trend, mu, logvar, mu + noise)

    # ------------------------------------------------------------------------------------------------ API
    def fast_forecaster(self, compile: bool = False) -> FastFDN:
        """Inference snapshot (no sampling, no grad) returning (trend, mu, logvar); equal to eval forward.

        ``compile=True`` runs it through ``torch.compile`` (faster at batch 1; compiles per input shape).
        """
        from estimator.models.fast import FastFDN

        return FastFDN(self, compile=compile)

    def extra_repr(self) -> str:
        return f"implementation={self.implementation!r}, params={count_parameters(self):,}"


def count_parameters(model: nn.Module, trainable_only: bool = False) -> int:
    """Number of parameter elements of ``model`` (only those with ``requires_grad`` if ``trainable_only``)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)


def describe(config: FDNConfig | None = None) -> str:
    """Table of FDN modules and parameter counts for ``config`` (used by ``fdn describe``)."""
    cfg = config if config is not None else FDNConfig()
    model = FDN(cfg.replace(init="pytorch"))
    rows: list[tuple[str, int, int]] = []
    for name, module in model.named_children():
        if name == "encoders":
            for enc_name, enc in module.named_children():
                rows.append((f"encoders.{enc_name}", count_parameters(enc), count_parameters(enc, True)))
        elif isinstance(module, nn.Module):
            total = count_parameters(module)
            if total:
                rows.append((name, total, count_parameters(module, True)))
                if name == "fef":
                    for sub, p in module.named_parameters():
                        rows.append((f"  fef.{sub}", p.numel(), p.numel() if p.requires_grad else 0))
    width = max(len(r[0]) for r in rows) + 2
    lines = [
        f"FDN  n_joints={cfg.n_joints}  inputs={cfg.n_inputs}  L={cfg.seq_len}  T={cfg.pred_len}  "
        f"D={cfg.d_model}  patches={cfg.n_patches}x{cfg.patch_len}  layers={cfg.e_layers}  heads={cfg.n_heads}  "
        f"d_ff={cfg.d_ff}  M={cfg.n_filters}",
        f"{'module':<{width}}{'params':>12}{'trainable':>12}",
    ]
    lines += [f"{name:<{width}}{total:>12,}{train:>12,}" for name, total, train in rows]
    lines.append(f"{'total':<{width}}{count_parameters(model):>12,}{count_parameters(model, True):>12,}")
    switches = {k: getattr(cfg, k) for k in ("use_revin", "use_fef", "fef_weighting", "use_fpf", "modality_specific",
                                             "trend_head", "residual_head", "mask_u", "circular_patch_embedding",
                                             "sample_at_inference", "filter_residual_variance", "init")}
    lines.append("switches: " + ", ".join(f"{k}={v}" for k, v in switches.items()))
    return "\n".join(lines)
