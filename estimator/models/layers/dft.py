"""Real DFT matrices: the rFFT / irFFT pair as exact linear maps, for matmul-based filtering.

For a real signal of length L, ``rfft`` gives F = L // 2 + 1 complex bins. ``rfft_matrix(L)`` returns the
(2F, L) real matrix ``[Re; Im]`` of that map and ``irfft_matrix(L)`` the (L, 2F) matrix of ``irfft`` acting on
``[Re; Im]`` (imaginary parts of the DC and Nyquist bins ignored, as ``irfft`` does). Built in float64 from
``numpy.fft`` applied to unit vectors, so they agree with the FFT path to round-off.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rfft_matrix", "irfft_matrix", "fft_filter_matrix"]


def rfft_matrix(n: int) -> np.ndarray:
    """(2F, n) float64 with ``M @ x = concat(Re rfft(x), Im rfft(x))``, F = n // 2 + 1."""
    spec = np.fft.rfft(np.eye(n), axis=0)  # (F, n): column t = rfft(e_t)
    return np.concatenate([spec.real, spec.imag], axis=0)


def irfft_matrix(n: int) -> np.ndarray:
    """(n, 2F) float64 with ``M @ concat(Re Y, Im Y) = irfft(Y, n)``."""
    n_bins = n // 2 + 1
    eye = np.eye(n_bins)
    real_part = np.fft.irfft(eye, n=n, axis=0)  # column f = irfft(e_f)
    imag_part = np.fft.irfft(1j * eye, n=n, axis=0)
    return np.concatenate([real_part, imag_part], axis=1)


def fft_filter_matrix(response: np.ndarray, n: int, pad: int) -> np.ndarray:
    """(n, n) float64 matrix of 'reflect-pad by ``pad`` each side, multiply the rFFT by real ``response``, crop'.

    ``response`` has ``(n + 2 pad) // 2 + 1`` bins. Row t of the result gives output sample t as a weighted sum
    of the n input samples, so ``y = A @ x`` filters along the first axis exactly like the FFT path.
    """
    eye = np.eye(n)
    padded = np.pad(eye, ((pad, pad), (0, 0)), mode="reflect") if pad > 0 else eye
    n_fft = n + 2 * pad
    if response.shape != (n_fft // 2 + 1,):
        raise ValueError(f"fft_filter_matrix: response has shape {response.shape}, expected ({n_fft // 2 + 1},)")
    filtered = np.fft.irfft(np.fft.rfft(padded, axis=0) * response[:, None], n=n_fft, axis=0)
    return filtered[pad : pad + n]
