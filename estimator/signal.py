"""Signal pipeline: FFT-domain frequency-pass filters, denoising, causal derivatives, sync and the episode pipeline.

Numerics follow the paper (Sec. III-A, IV-B) and the authors' code (reference digest §1.4, §4.2):

* ``lowpass`` / ``bandpass`` / ``decompose``: zero-phase, non-recursive filters that multiply the rFFT of the
  signal by a *real* Butterworth magnitude ``H_l(f; f_c) = 1 / sqrt(1 + (f / f_c)^(2r))`` (r = 8), after
  both-sided reflection padding of ``N // 2`` samples, and crop the centre. ``butterworth_magnitude`` and
  ``fpf_response`` are the single definition of that response; ``estimator.signal_torch`` uses them too.
* Inputs (``q``, ``u``) are denoised causally (``scipy.signal.butter(4, 15 Hz)`` as SOS, zero initial state) and
  differentiated with a causal Savitzky-Golay filter (window 31, cubic, evaluated at the last sample of the
  trailing window, replicate padding at the start). ``CausalInputFilter`` does both for a batch of streams, block
  by block, with identical results for any block length; ``prepare_episode`` uses it in block mode.
* The wrench (output) is rotated into the base frame, its static-phase offset removed, and denoised over the
  whole episode with the zero-phase FFT filter at 15 Hz (``denoise_wrench``).

Arrays are float64 and in physical units unless stated otherwise. Time axis is ``axis`` (default 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import scipy.fft
import scipy.signal

if TYPE_CHECKING:  # pragma: no cover - typing only
    from estimator.episodes import Episode

__all__ = [
    "DEFAULT_DENOISE_CUTOFF_HZ",
    "DEFAULT_TREND_CUTOFF_HZ",
    "DEFAULT_FPF_ORDER",
    "butterworth_magnitude",
    "fpf_response",
    "fpf_filter",
    "lowpass",
    "bandpass",
    "decompose",
    "denoise_wrench",
    "input_denoise_sos",
    "causal_butterworth",
    "savgol_kernels",
    "causal_savgol_derivatives",
    "CausalInputFilter",
    "zero_order_hold",
    "static_offset",
    "remove_static_offset",
    "estimate_u_offset",
    "wrench_sensor_to_base",
    "PreparedEpisode",
    "prepare_episode",
]

DEFAULT_TREND_CUTOFF_HZ = 1.0  # f_c: trend / residual split (paper Sec. IV-B)
DEFAULT_DENOISE_CUTOFF_HZ = 15.0  # f_c^dn: episode-level wrench denoising and input denoising
DEFAULT_FPF_ORDER = 8  # r in H_l = 1/sqrt(1+(f/f_c)^(2r))

FilterKind = Literal["low", "high", "band"]


# ----------------------------------------------------------------------------------------------------------------
# Frequency response (the single definition shared by numpy and torch filters)
# ----------------------------------------------------------------------------------------------------------------


def butterworth_magnitude(freqs_hz: np.ndarray | float, cutoff_hz: float, order: int = DEFAULT_FPF_ORDER) -> np.ndarray:
    """Butterworth low-pass magnitude ``H_l(f) = 1 / sqrt(1 + (|f| / f_c)^(2·order))`` (paper Eq. 3).

    Args:
        freqs_hz: frequencies in Hz, any shape (negative values use ``|f|``).
        cutoff_hz: cutoff ``f_c`` > 0 in Hz (``H_l(f_c) = 1/sqrt(2)``).
        order: ``r`` >= 1 (the paper uses 8).

    Returns:
        float64 array, same shape as ``freqs_hz``, values in (0, 1].
    """
    if not np.isfinite(cutoff_hz) or cutoff_hz <= 0:
        raise ValueError(f"butterworth_magnitude: cutoff_hz must be a positive finite number, got {cutoff_hz!r}")
    if int(order) != order or order < 1:
        raise ValueError(f"butterworth_magnitude: order must be a positive integer, got {order!r}")
    ratio = np.abs(np.asarray(freqs_hz, dtype=np.float64)) / float(cutoff_hz)
    # ratio**(2r) overflows to inf far above the cutoff, which correctly gives H = 0.
    with np.errstate(over="ignore"):
        return 1.0 / np.sqrt(1.0 + ratio ** (2 * int(order)))


def _check_fs(fs_hz: float, where: str) -> float:
    if not np.isfinite(fs_hz) or fs_hz <= 0:
        raise ValueError(f"{where}: fs_hz must be a positive finite number, got {fs_hz!r}")
    return float(fs_hz)


def fpf_pad_length(n_samples: int) -> int:
    """Reflection padding added on *each* side by the FFT filters: ``n_samples // 2``."""
    return int(n_samples) // 2


@lru_cache(maxsize=64)
def _fpf_response_cached(
    n_samples: int, fs_hz: float, kind: str, cutoff_hz: float, high_hz: float | None, order: int
) -> tuple[np.ndarray, int]:
    pad = fpf_pad_length(n_samples)
    n_fft = n_samples + 2 * pad
    freqs = scipy.fft.rfftfreq(n_fft, d=1.0 / fs_hz)
    low = butterworth_magnitude(freqs, cutoff_hz, order)
    if kind == "low":
        response = low
    elif kind == "high":
        response = 1.0 - low
    elif kind == "band":
        response = (1.0 - low) * butterworth_magnitude(freqs, high_hz, order)  # type: ignore[arg-type]
    else:  # pragma: no cover - validated by the caller
        raise AssertionError(kind)
    response.setflags(write=False)
    return response, pad


def fpf_response(
    n_samples: int,
    fs_hz: float,
    kind: FilterKind,
    cutoff_hz: float,
    high_hz: float | None = None,
    order: int = DEFAULT_FPF_ORDER,
) -> tuple[np.ndarray, int]:
    """Real frequency response of a frequency-pass filter on the rFFT grid of the *padded* signal.

    The filtered signal of length ``n_samples`` is reflection-padded by ``pad = n_samples // 2`` on both sides,
    so the FFT length is ``n_fft = n_samples + 2·pad`` and the grid is ``rfftfreq(n_fft, 1/fs_hz)``.

    Args:
        n_samples: length N of the (unpadded) signal along the time axis, >= 1.
        fs_hz: sampling rate in Hz.
        kind: ``"low"`` → ``H_l(f_c)``; ``"high"`` → ``1 − H_l(f_c)`` (the complement, not a Butterworth
            high-pass); ``"band"`` → ``(1 − H_l(f_c))·H_l(f_high)``.
        cutoff_hz: ``f_c`` in Hz (the low edge for ``"high"``/``"band"``).
        high_hz: upper edge ``f_c^dn`` in Hz for ``"band"`` (must exceed ``cutoff_hz``); ignored otherwise.
        order: Butterworth order r.

    Returns:
        ``(response, pad)``: read-only float64 array of shape ``(n_fft // 2 + 1,)`` and the per-side padding.
        Results are cached per argument tuple.
    """
    if int(n_samples) != n_samples or n_samples < 1:
        raise ValueError(f"fpf_response: n_samples must be a positive integer, got {n_samples!r}")
    fs_hz = _check_fs(fs_hz, "fpf_response")
    if kind not in ("low", "high", "band"):
        raise ValueError(f"fpf_response: kind must be 'low', 'high' or 'band', got {kind!r}")
    if not np.isfinite(cutoff_hz) or cutoff_hz <= 0:
        raise ValueError(f"fpf_response: cutoff_hz must be a positive finite number, got {cutoff_hz!r}")
    if kind == "band":
        if high_hz is None or not np.isfinite(high_hz) or high_hz <= cutoff_hz:
            raise ValueError(f"fpf_response: band filter needs high_hz > cutoff_hz={cutoff_hz}, got {high_hz!r}")
        high_hz = float(high_hz)
    else:
        high_hz = None
    if int(order) != order or order < 1:
        raise ValueError(f"fpf_response: order must be a positive integer, got {order!r}")
    return _fpf_response_cached(int(n_samples), fs_hz, kind, float(cutoff_hz), high_hz, int(order))
