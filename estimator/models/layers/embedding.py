"""Patching, patch-token embedding and the fixed sinusoidal positional encoding of the PatchTST encoders."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["make_patches", "neighbour_patches", "TokenEmbedding", "sinusoidal_positional_encoding"]


def make_patches(x: Tensor, patch_len: int) -> Tensor:
    """(B, L, C) -> (B*C, N, P): replicate the last step P times, then non-overlapping patches of P (stride P).

    N = (L - P) // P + 2; for L=100, P=24 the last patch holds steps 96..99 and 20 copies of step 99.
    """
    b, _, c = x.shape
    padded = torch.cat([x, x[:, -1:, :].expand(b, patch_len, c)], dim=1)  # (B, L+P, C)
    series = padded.permute(0, 2, 1).reshape(b * c, -1)
    return series.unfold(1, patch_len, patch_len)


class TokenEmbedding(nn.Module):
    """``Conv1d(P -> D, kernel 3, padding 1, no bias)`` across the patch axis; circular or zero padding."""

    def __init__(self, patch_len: int, d_model: int, circular: bool = True):
        super().__init__()
        self.circular = bool(circular)
        self.conv = nn.Conv1d(patch_len, d_model, kernel_size=3, padding=1,
                              padding_mode="circular" if circular else "zeros", bias=False)
        nn.init.kaiming_normal_(self.conv.weight, mode="fan_in", nonlinearity="leaky_relu")

    def forward(self, patches: Tensor) -> Tensor:
        """(B', N, P) -> (B', N, D)."""
        return self.conv(patches.transpose(1, 2)).transpose(1, 2)


def neighbour_patches(patches: Tensor, circular: bool) -> Tensor:
    """(..., N, P) -> (..., N, 3P) = [patch n-1, patch n, patch n+1] (wrapped or zero at the ends).

    ``neighbour_patches(x) @ W`` with ``W = conv.weight.permute(2, 1, 0).reshape(3P, D)`` equals the TokenEmbedding.
    """
    if circular:
        prev, nxt = patches.roll(1, dims=-2), patches.roll(-1, dims=-2)
    else:
        prev = F.pad(patches[..., :-1, :], (0, 0, 1, 0))
        nxt = F.pad(patches[..., 1:, :], (0, 0, 0, 1))
    return torch.cat([prev, patches, nxt], dim=-1)


def sinusoidal_positional_encoding(n_positions: int, d_model: int) -> Tensor:
    """(n_positions, d_model) float32: ``pe[:, 0::2] = sin(pos w_i)``, ``pe[:, 1::2] = cos(pos w_i)``,
    ``w_i = 10000^(-2i / d_model)``."""
    pos = torch.arange(n_positions, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, d_model, 2, dtype=torch.float32) * (-math.log(10000.0) / d_model))
    pe = torch.zeros(n_positions, d_model)
    pe[:, 0::2] = torch.sin(pos * freq)
    pe[:, 1::2] = torch.cos(pos * freq)
    return pe
