"""Frequency enhancement filter (FEF, paper Eq. 14-17): a gated mixture of M learnable rFFT gains.

Each sample gets a real, positive gain per (frequency bin, channel), ``G[b,f,c] = sum_m alpha[b,m] softplus(W[f,c,m])``,
with ``alpha = softmax(Linear(flatten(x)))`` (time-domain gate over the flattened input) or uniform ``1/M`` without
weighting. ``y = irfft(G * rfft(x))``: phase untouched, no residual connection. Mixing the M filtered signals in
the time domain equals filtering once with the mixed gain (linearity), which is what is computed.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from estimator.models.layers.dft import irfft_matrix, rfft_matrix

__all__ = ["FrequencyEnhancementFilter", "SOFTPLUS_INV_ONE"]

#: softplus^-1(1) = log(e - 1): the kernel value with unit gain.
SOFTPLUS_INV_ONE = math.log(math.e - 1.0)


class FrequencyEnhancementFilter(nn.Module):
    """FEF over (B, L, C) inputs.

    Args:
        seq_len: L. channels: C. n_filters: M.
        gated: softmax gate ``Linear(L*C -> M)``; False = uniform average of the M filters.
    """

    def __init__(self, seq_len: int, channels: int, n_filters: int, gated: bool = True):
        super().__init__()
        self.seq_len = int(seq_len)
        self.channels = int(channels)
        self.n_filters = int(n_filters)
        n_bins = self.seq_len // 2 + 1
        # (F, C, M); the authors' constructor value (ones) is overridden by estimator.models.init.
        self.kernel_weight = nn.Parameter(torch.ones(n_bins, self.channels, self.n_filters))
        self.gate = nn.Linear(self.seq_len * self.channels, self.n_filters) if gated and self.n_filters > 1 else None
        self.register_buffer("dft", torch.tensor(rfft_matrix(self.seq_len), dtype=torch.float32), persistent=False)
        self.register_buffer("idft", torch.tensor(irfft_matrix(self.seq_len), dtype=torch.float32), persistent=False)

    def expert_weights(self, x: Tensor) -> Tensor:
        """alpha (B, M): softmax gate of the flattened (B, L, C) input, or uniform 1/M."""
        if self.gate is None:
            return x.new_full((x.shape[0], self.n_filters), 1.0 / self.n_filters)
        return torch.softmax(self.gate(x.flatten(1)), dim=-1)

    def gain(self, x: Tensor) -> Tensor:
        """Per-sample real gain G (B, F, C) for input x (B, L, C)."""
        alpha = self.expert_weights(x)  # (B, M)
        kernels = F.softplus(self.kernel_weight)  # (F, C, M)
        return torch.einsum("bm,fcm->bfc", alpha, kernels)

    def forward(self, x: Tensor, use_matrix: bool = False) -> Tensor:
        """(B, L, C) -> (B, L, C). ``use_matrix`` runs the rFFT/irFFT as real DFT matmuls (equal to round-off)."""
        if x.shape[1:] != (self.seq_len, self.channels):
            raise ValueError(
                f"FrequencyEnhancementFilter: expected (B, {self.seq_len}, {self.channels}), got {tuple(x.shape)}"
            )
        x = x.float()
        g = self.gain(x)
        if use_matrix:
            spec = torch.matmul(self.dft, x)  # (B, 2F, C) = [Re; Im]
            return torch.matmul(self.idft, spec * torch.cat([g, g], dim=1))
        spec = torch.fft.rfft(x, dim=1) * g
        return torch.fft.irfft(spec, n=self.seq_len, dim=1)
