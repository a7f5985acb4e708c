"""Modified reversible instance normalisation (RevIN) of the FDN paper (Sec. III-B).

The time-varying inputs are normalised per sample and channel over time; the inverse transform is applied to the
encoder latents (each channel's tokens are scaled by that channel's std and shifted by its mean), never to outputs.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["revin_normalize", "revin_denormalize_latents"]


def revin_normalize(x: Tensor, mask: Tensor | None = None, eps: float = 1e-6) -> tuple[Tensor, Tensor, Tensor]:
    """Normalise ``x`` (B, L, C) over time with the unbiased std (clamped at ``eps``).

    Channels where ``mask`` (B, C) bool is False get mean 0 and std 1 (left unchanged). Returns
    ``(x_norm (B, L, C), mean (B, 1, C), std (B, 1, C))``.
    """
    var, mean = torch.var_mean(x, dim=1, keepdim=True)
    std = var.sqrt().clamp_min(eps)
    if mask is not None:
        keep = mask[:, None, :]
        mean = torch.where(keep, mean, torch.zeros_like(mean))
        std = torch.where(keep, std, torch.ones_like(std))
    return (x - mean) / std, mean, std


def revin_denormalize_latents(z: Tensor, mean: Tensor, std: Tensor) -> Tensor:
    """Invert RevIN on latents ``z`` (B, C, N, D) with per-channel ``mean``/``std`` (B, 1, C): ``z*std + mean``."""
    scale = std.transpose(1, 2)[..., None]  # (B, C, 1, 1)
    shift = mean.transpose(1, 2)[..., None]
    return z * scale + shift
