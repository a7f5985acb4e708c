"""Frequency-pass filter (FPF) layer: fixed zero-phase FFT filtering of forecasts along time (paper Eq. 2, 13).

The response comes from :func:`estimator.signal.fpf_response` (the project's single definition of the Butterworth
magnitude). Because reflection padding, rFFT, multiplication by a real response, irFFT and cropping are all
linear, the whole filter is a fixed (T, T) matrix; ``forward`` can run either the FFT path (as the authors) or that
matrix (``use_matrix=True``), equal to round-off.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from estimator.models.layers.dft import fft_filter_matrix
from estimator.signal import fpf_response

__all__ = ["FrequencyPassFilter"]


class FrequencyPassFilter(nn.Module):
    """Parameter-free filter of (B, T, C) sequences along T.

    Args:
        length: T, the sequence length it is built for.
        fs_hz: sampling rate in Hz.
        kind: 'low' (H_l(cutoff)), 'band' ((1 - H_l(cutoff)) H_l(high_hz)) or 'high' (1 - H_l(cutoff)).
        cutoff_hz: f_c in Hz; high_hz: upper edge for 'band'.
        order: Butterworth order r (8).
    """

    def __init__(
        self,
        length: int,
        fs_hz: float,
        kind: Literal["low", "band", "high"],
        cutoff_hz: float,
        high_hz: float | None = None,
        order: int = 8,
    ):
        super().__init__()
        response, pad = fpf_response(length, fs_hz, kind, cutoff_hz, high_hz, order)
        if pad >= length:
            raise ValueError(f"FrequencyPassFilter: reflection pad {pad} needs length > pad, got length {length}")
        self.length = int(length)
        self.pad = int(pad)
        self.kind = kind
        self.cutoff_hz = float(cutoff_hz)
        self.high_hz = None if high_hz is None else float(high_hz)
        matrix = fft_filter_matrix(np.asarray(response), self.length, self.pad)
        self.register_buffer("response", torch.tensor(np.asarray(response), dtype=torch.float32), persistent=False)
        self.register_buffer("matrix", torch.tensor(matrix, dtype=torch.float32), persistent=False)
        self.register_buffer("matrix_squared", torch.tensor(matrix**2, dtype=torch.float32), persistent=False)

    def forward(self, x: Tensor, use_matrix: bool = False) -> Tensor:
        """Filter (B, T, C) along T; returns (B, T, C) float32."""
        if x.shape[-2] != self.length:
            raise ValueError(f"FrequencyPassFilter: expected T={self.length} along dim -2, got shape {tuple(x.shape)}")
        if use_matrix:
            return torch.matmul(self.matrix, x)
        n_fft = self.length + 2 * self.pad
        xt = x.transpose(1, 2)  # (B, C, T)
        xt = F.pad(xt, (self.pad, self.pad), mode="reflect")
        spec = torch.fft.rfft(xt.float(), dim=-1) * self.response
        y = torch.fft.irfft(spec, n=n_fft, dim=-1)[..., self.pad : self.pad + self.length]
        return y.transpose(1, 2)

    def filter_variance(self, var: Tensor) -> Tensor:
        """Marginal variance (B, T, C) of ``A @ (sigma * eps)`` for white eps given ``var`` = sigma^2 (B, T, C)."""
        return torch.matmul(self.matrix_squared, var)

    def extra_repr(self) -> str:
        band = f"{self.cutoff_hz}-{self.high_hz} Hz" if self.kind == "band" else f"{self.cutoff_hz} Hz"
        return f"kind={self.kind}, {band}, length={self.length}, pad={self.pad}"
