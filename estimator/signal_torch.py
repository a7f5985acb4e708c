"""Differentiable, batched torch twin of the FFT-domain filters in ``estimator.signal``.

The frequency response is *not* re-implemented here: it is ``estimator.signal.fpf_response`` (the single definition
of ``H_l = 1/sqrt(1+(f/f_c)^(2r))`` and its high/band variants) converted to a tensor and cached per
(length, rate, cutoffs, order, device, dtype). Tensors are (B, T, C) with time along dim 1 (or (T, C)); the filter
is linear and fixed, so gradients flow through it to the input.

Two equivalent implementations:

* ``method="fft"`` (default): reflection pad ``T // 2`` on both sides, rFFT, multiply by the real response,
  inverse rFFT, crop the centre — exactly the numpy pipeline;
* ``method="matrix"``: the same linear map as a cached (T, T) matrix (``fpf_matrix``), i.e. one matmul; useful
  where FFT ops are unavailable (some export targets) and for short windows.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from estimator.signal import DEFAULT_FPF_ORDER, DEFAULT_TREND_CUTOFF_HZ, FilterKind, fpf_filter, fpf_response

__all__ = [
    "fpf_response_tensor",
    "fpf_matrix",
    "fpf_filter_torch",
    "lowpass",
    "bandpass",
    "decompose",
    "FrequencyPassFilter",
]

Method = Literal["fft", "matrix"]


@lru_cache(maxsize=128)
def _response_tensor_cached(
    n_samples: int,
    fs_hz: float,
    kind: str,
    cutoff_hz: float,
    high_hz: float | None,
    order: int,
    device: str,
    dtype: torch.dtype,
) -> tuple[torch.Tensor, int]:
    response, pad = fpf_response(n_samples, fs_hz, kind, cutoff_hz, high_hz, order)  # type: ignore[arg-type]
    return torch.as_tensor(np.array(response), dtype=dtype, device=torch.device(device)), pad


def fpf_response_tensor(
    n_samples: int,
    fs_hz: float,
    kind: FilterKind,
    cutoff_hz: float,
    high_hz: float | None = None,
    order: int = DEFAULT_FPF_ORDER,
    *,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
) -> tuple[torch.Tensor, int]:
    """``estimator.signal.fpf_response`` as a (cached, shared: do not modify) tensor: ``(response (F,), pad)``."""
    dev = str(torch.device(device) if device is not None else torch.device("cpu"))
    high = float(high_hz) if high_hz is not None and kind == "band" else None
    return _response_tensor_cached(int(n_samples), float(fs_hz), kind, float(cutoff_hz), high, int(order), dev, dtype)


@lru_cache(maxsize=64)
def _matrix_cached(
    n_samples: int, fs_hz: float, kind: str, cutoff_hz: float, high_hz: float | None, order: int
) -> np.ndarray:
    # The filter is linear along time: column j of the matrix is the filtered unit impulse e_j.
    matrix = fpf_filter(np.eye(n_samples), fs_hz, kind, cutoff_hz, high_hz, order, axis=0)  # type: ignore[arg-type]
    matrix.setflags(write=False)
    return matrix


def fpf_matrix(
    n_samples: int,
    fs_hz: float,
    kind: FilterKind,
    cutoff_hz: float,
    high_hz: float | None = None,
    order: int = DEFAULT_FPF_ORDER,
) -> np.ndarray:
    """(T, T) float64 matrix ``M`` with ``fpf_filter(x) == M @ x`` for any (T, ...) signal ``x`` (read-only, cached)."""
    high = float(high_hz) if high_hz is not None and kind == "band" else None
    fpf_response(n_samples, fs_hz, kind, cutoff_hz, high_hz, order)  # validates the arguments
    return _matrix_cached(int(n_samples), float(fs_hz), kind, float(cutoff_hz), high, int(order))


@lru_cache(maxsize=128)
def _matrix_tensor_cached(
    n_samples: int,
    fs_hz: float,
    kind: str,
    cutoff_hz: float,
    high_hz: float | None,
    order: int,
    device: str,
    dtype: torch.dtype,
) -> torch.Tensor:
    matrix = _matrix_cached(n_samples, fs_hz, kind, cutoff_hz, high_hz, order)
    return torch.as_tensor(np.array(matrix), dtype=dtype, device=torch.device(device))


def fpf_filter_torch(
    x: torch.Tensor,
    fs_hz: float,
    kind: FilterKind,
    cutoff_hz: float,
    high_hz: float | None = None,
    order: int = DEFAULT_FPF_ORDER,
    method: Method = "fft",
) -> torch.Tensor:
    """Apply the zero-phase frequency-pass filter along dim 1 of a (B, T, C) tensor (or dim 0 of (T, C)).

    Args:
        x: floating tensor (B, T, C) or (T, C), time samples at ``fs_hz`` [Hz].
        fs_hz, kind, cutoff_hz, high_hz, order: see ``estimator.signal.fpf_response``.
        method: ``"fft"`` or ``"matrix"`` (same result to rounding).

    Returns:
        tensor of the shape and dtype of ``x``; differentiable w.r.t. ``x``.
    """
    if not isinstance(x, torch.Tensor) or not torch.is_floating_point(x):
        raise TypeError(f"fpf_filter_torch: x must be a floating torch.Tensor, got {type(x).__name__}")
    unbatched = x.dim() == 2
    if unbatched:
        x = x.unsqueeze(0)
    if x.dim() != 3:
        raise ValueError(f"fpf_filter_torch: x must have shape (B, T, C) or (T, C), got {tuple(x.shape)}")
    n = int(x.shape[1])
    if n < 1:
        raise ValueError(f"fpf_filter_torch: x has no time samples, shape {tuple(x.shape)}")
    dev = str(x.device)
    if method == "matrix":
        fpf_response(n, fs_hz, kind, cutoff_hz, high_hz, order)  # validates the arguments
        high = float(high_hz) if high_hz is not None and kind == "band" else None
        matrix = _matrix_tensor_cached(n, float(fs_hz), kind, float(cutoff_hz), high, int(order), dev, x.dtype)
        out = torch.einsum("ts,bsc->btc", matrix, x)
    elif method == "fft":
        response, pad = fpf_response_tensor(n, fs_hz, kind, cutoff_hz, high_hz, order, device=x.device, dtype=x.dtype)
        xt = x.transpose(1, 2)  # (B, C, T)
        if pad > 0:
            xt = F.pad(xt, (pad, pad), mode="reflect")
        n_fft = n + 2 * pad
        spectrum = torch.fft.rfft(xt, n=n_fft, dim=-1) * response
        out = torch.fft.irfft(spectrum, n=n_fft, dim=-1)[..., pad : pad + n].transpose(1, 2)
    else:
        raise ValueError(f"fpf_filter_torch: method must be 'fft' or 'matrix', got {method!r}")
    return out.squeeze(0) if unbatched else out


def lowpass(
    x: torch.Tensor, cutoff_hz: float, fs_hz: float, order: int = DEFAULT_FPF_ORDER, method: Method = "fft"
) -> torch.Tensor:
    """Torch twin of ``estimator.signal.lowpass`` along dim 1 of (B, T, C)."""
    return fpf_filter_torch(x, fs_hz, "low", cutoff_hz, None, order, method)


def bandpass(
    x: torch.Tensor,
    low_hz: float,
    high_hz: float,
    fs_hz: float,
    order: int = DEFAULT_FPF_ORDER,
    method: Method = "fft",
) -> torch.Tensor:
    """Torch twin of ``estimator.signal.bandpass``: response ``(1 − H_l(low_hz))·H_l(high_hz)``."""
    return fpf_filter_torch(x, fs_hz, "band", low_hz, high_hz, order, method)


def decompose(
    x: torch.Tensor,
    cutoff_hz: float = DEFAULT_TREND_CUTOFF_HZ,
    fs_hz: float = 100.0,
    order: int = DEFAULT_FPF_ORDER,
    method: Method = "fft",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Torch twin of ``estimator.signal.decompose``: ``(trend, x − trend)`` with ``trend = lowpass(x)``."""
    trend = lowpass(x, cutoff_hz, fs_hz, order, method)
    return trend, x - trend


class FrequencyPassFilter(nn.Module):
    """Fixed (parameter-free) zero-phase frequency-pass filter as a module (the paper's FPF).

    Args:
        kind: ``"low"`` (``H_l(cutoff_hz)``), ``"high"`` (``1 − H_l``) or ``"band"`` (``(1 − H_l)·H_l(high_hz)``).
        cutoff_hz: ``f_c`` [Hz]; high_hz: ``f_c^dn`` [Hz] for ``"band"``; fs_hz: sampling rate [Hz];
        order: Butterworth order r; method: ``"fft"`` or ``"matrix"``.

    Shape: (B, T, C) -> (B, T, C), filtering along T.
    """

    def __init__(
        self,
        kind: FilterKind,
        cutoff_hz: float,
        fs_hz: float = 100.0,
        high_hz: float | None = None,
        order: int = DEFAULT_FPF_ORDER,
        method: Method = "fft",
    ) -> None:
        super().__init__()
        fpf_response(2, fs_hz, kind, cutoff_hz, high_hz, order)  # validate early
        self.kind, self.cutoff_hz, self.fs_hz = kind, float(cutoff_hz), float(fs_hz)
        self.high_hz = float(high_hz) if high_hz is not None else None
        self.order, self.method = int(order), method

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return fpf_filter_torch(x, self.fs_hz, self.kind, self.cutoff_hz, self.high_hz, self.order, self.method)

    def extra_repr(self) -> str:
        high = f", high_hz={self.high_hz}" if self.kind == "band" else ""
        return f"kind={self.kind!r}, cutoff_hz={self.cutoff_hz}{high}, fs_hz={self.fs_hz}, order={self.order}"
