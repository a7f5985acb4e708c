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

Deliberate differences from the authors' code: the response is evaluated as written in the paper (the authors add
1e-6 to ``f_c``, a 1e-6 relative change of the cutoff) and in float64 (the authors' FFT runs in float32). The
actuation offset (mean of ``u`` over the first 3 s) needs 3 s of look-ahead, so online users pass a known
``u_offset`` (``estimate_u_offset``); because the Butterworth starts from zero state, ``filter(u − c) =
filter(u) − c · step_response``, so an offset learnt later can be subtracted exactly from filtered features.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
import scipy.fft
import scipy.signal

from estimator.episodes import Episode, EpisodeFormatError

__all__ = [
    "DEFAULT_DENOISE_CUTOFF_HZ",
    "DEFAULT_TREND_CUTOFF_HZ",
    "DEFAULT_FPF_ORDER",
    "butterworth_magnitude",
    "fpf_response",
    "fpf_pad_length",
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
    "preprocess_episode",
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


# ----------------------------------------------------------------------------------------------------------------
# Zero-phase FFT-domain filters (FPF)
# ----------------------------------------------------------------------------------------------------------------


def _as_float_array(x: np.ndarray, where: str) -> np.ndarray:
    arr = np.asarray(x)
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise TypeError(f"{where}: expected a real numeric array, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def fpf_filter(
    x: np.ndarray,
    fs_hz: float,
    kind: FilterKind,
    cutoff_hz: float,
    high_hz: float | None = None,
    order: int = DEFAULT_FPF_ORDER,
    axis: int = 0,
) -> np.ndarray:
    """Apply the zero-phase FFT-domain filter ``fpf_response(...)`` along ``axis``.

    Steps (authors' ``FreqPassFilter``, pad="both"): reflection-pad ``N // 2`` samples on each side (edge sample
    not repeated, as ``numpy.pad(mode="reflect")`` / ``torch.nn.functional.pad(mode="reflect")``), rFFT, multiply by
    the real response, inverse rFFT of the padded length, crop the centre ``N`` samples.

    Args:
        x: array of any shape; ``x.shape[axis] = N`` >= 1 samples at ``fs_hz``.
        fs_hz, kind, cutoff_hz, high_hz, order: see ``fpf_response``.
        axis: time axis.

    Returns:
        float64 array of the shape of ``x``.
    """
    arr = _as_float_array(x, "fpf_filter")
    if arr.ndim == 0:
        raise ValueError("fpf_filter: x must have at least one dimension")
    axis = axis % arr.ndim
    n = arr.shape[axis]
    if n == 0:
        raise ValueError(f"fpf_filter: x has no samples along axis {axis} (shape {arr.shape})")
    response, pad = fpf_response(n, fs_hz, kind, cutoff_hz, high_hz, order)
    # FFT along a contiguous last axis (markedly faster for long episodes than a strided axis 0)
    work = np.ascontiguousarray(np.moveaxis(arr, axis, -1))
    if pad > 0:
        widths = [(0, 0)] * (arr.ndim - 1) + [(pad, pad)]
        work = np.pad(work, widths, mode="reflect")
    n_fft = work.shape[-1]
    spectrum = scipy.fft.rfft(work, axis=-1)
    spectrum *= response
    filtered = scipy.fft.irfft(spectrum, n=n_fft, axis=-1)[..., pad : pad + n]
    return np.ascontiguousarray(np.moveaxis(filtered, -1, axis))


def lowpass(x: np.ndarray, cutoff_hz: float, fs_hz: float, order: int = DEFAULT_FPF_ORDER, axis: int = 0) -> np.ndarray:
    """Zero-phase FFT low-pass ``FPF_low`` (paper Eq. 2–3): response ``H_l(f; cutoff_hz)`` of order ``order``.

    Args:
        x: signal, time along ``axis`` sampled at ``fs_hz`` [Hz]; any unit, any other dimensions.
        cutoff_hz: ``f_c`` in Hz.
        fs_hz: sampling rate in Hz.
        order: Butterworth order r (paper: 8).
        axis: time axis.

    Returns:
        float64 array, same shape as ``x``.
    """
    return fpf_filter(x, fs_hz, "low", cutoff_hz, None, order, axis)


def bandpass(
    x: np.ndarray, low_hz: float, high_hz: float, fs_hz: float, order: int = DEFAULT_FPF_ORDER, axis: int = 0
) -> np.ndarray:
    """Zero-phase FFT band-pass with response ``(1 − H_l(f; low_hz)) · H_l(f; high_hz)`` (FDN's residual filter).

    Args:
        x: signal, time along ``axis`` sampled at ``fs_hz`` [Hz].
        low_hz: lower edge ``f_c`` in Hz; high_hz: upper edge ``f_c^dn`` in Hz (> low_hz).
        fs_hz: sampling rate in Hz; order: Butterworth order r; axis: time axis.

    Returns:
        float64 array, same shape as ``x``.
    """
    return fpf_filter(x, fs_hz, "band", low_hz, high_hz, order, axis)


def decompose(
    x: np.ndarray,
    cutoff_hz: float = DEFAULT_TREND_CUTOFF_HZ,
    fs_hz: float = 100.0,
    axis: int = 0,
    order: int = DEFAULT_FPF_ORDER,
) -> tuple[np.ndarray, np.ndarray]:
    """Spectral decomposition (paper Eq. 1): ``trend = lowpass(x, cutoff_hz)``, ``residual = x − trend``.

    ``trend + residual`` reproduces ``x`` up to one float64 rounding per element.

    Returns:
        ``(trend, residual)``, float64 arrays of the shape of ``x``.
    """
    arr = _as_float_array(x, "decompose")
    trend = lowpass(arr, cutoff_hz, fs_hz, order=order, axis=axis)
    return trend, arr - trend


def denoise_wrench(
    wrench: np.ndarray,
    fs_hz: float = 100.0,
    cutoff_hz: float = DEFAULT_DENOISE_CUTOFF_HZ,
    order: int = DEFAULT_FPF_ORDER,
    axis: int = 0,
) -> np.ndarray:
    """Episode-level zero-phase wrench denoising: ``lowpass(wrench, 15 Hz, order 8)`` over the *whole* episode.

    Non-causal (uses the full episode), as the authors did for the training/evaluation labels.

    Args:
        wrench: (N, 6) wrench [N, Nm] (or any array with time along ``axis``).

    Returns:
        float64 array, same shape.
    """
    return lowpass(wrench, cutoff_hz, fs_hz, order=order, axis=axis)


# ----------------------------------------------------------------------------------------------------------------
# Causal input denoising and derivatives
# ----------------------------------------------------------------------------------------------------------------


@lru_cache(maxsize=16)
def _butter_sos_cached(order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    return scipy.signal.butter(order, cutoff_hz, btype="low", fs=fs_hz, output="sos")


def input_denoise_sos(fs_hz: float = 100.0, cutoff_hz: float = DEFAULT_DENOISE_CUTOFF_HZ, order: int = 4) -> np.ndarray:
    """SOS coefficients of the causal input denoiser, ``scipy.signal.butter(order, cutoff_hz, fs=fs_hz, output="sos")``.

    Returns:
        float64 array (n_sections, 6) (a fresh copy); 2 sections for the default order 4.
    """
    fs_hz = _check_fs(fs_hz, "input_denoise_sos")
    if not 0 < cutoff_hz < fs_hz / 2:
        raise ValueError(f"input_denoise_sos: cutoff_hz must lie in (0, fs_hz/2 = {fs_hz / 2}), got {cutoff_hz!r}")
    if int(order) != order or order < 1:
        raise ValueError(f"input_denoise_sos: order must be a positive integer, got {order!r}")
    return _butter_sos_cached(int(order), float(cutoff_hz), fs_hz).copy()


def causal_butterworth(
    x: np.ndarray,
    fs_hz: float = 100.0,
    cutoff_hz: float = DEFAULT_DENOISE_CUTOFF_HZ,
    order: int = 4,
    axis: int = 0,
) -> np.ndarray:
    """Causal Butterworth low-pass (``scipy.signal.sosfilt``, zero initial state) along ``axis``.

    Args:
        x: signal with time along ``axis`` at ``fs_hz`` [Hz].

    Returns:
        float64 array, same shape. Output at sample k depends only on samples <= k.
    """
    arr = _as_float_array(x, "causal_butterworth")
    return scipy.signal.sosfilt(input_denoise_sos(fs_hz, cutoff_hz, order), arr, axis=axis)


@lru_cache(maxsize=16)
def _savgol_kernels_cached(window: int, polyorder: int, fs_hz: float) -> np.ndarray:
    delta = 1.0 / fs_hz
    kernels = np.stack(
        [scipy.signal.savgol_coeffs(window, polyorder, deriv=d, delta=delta, pos=window - 1, use="dot") for d in (1, 2)]
    )
    kernels.setflags(write=False)
    return kernels


def savgol_kernels(window: int = 31, polyorder: int = 3, fs_hz: float = 100.0) -> np.ndarray:
    """Causal Savitzky-Golay derivative kernels evaluated at the last sample of the trailing window.

    Returns:
        read-only (2, window) float64 array; row 0 gives d/dt [1/s], row 1 d²/dt² [1/s²]; the derivative at
        sample k is ``kernels[d] @ x[k − window + 1 : k + 1]`` (oldest sample first).
    """
    fs_hz = _check_fs(fs_hz, "savgol_kernels")
    if int(window) != window or window < 3:
        raise ValueError(f"savgol_kernels: window must be an integer >= 3, got {window!r}")
    if int(polyorder) != polyorder or not 2 <= polyorder < window:
        raise ValueError(f"savgol_kernels: polyorder must be an integer in [2, window), got {polyorder!r}")
    return _savgol_kernels_cached(int(window), int(polyorder), fs_hz)


def _sosfilt_one(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """One sample of ``scipy.signal.sosfilt`` (direct form II transposed, the same operation order): x (B, 1, C),
    zi (n_sections, B, 2, C) updated in place; returns the filtered (B, 1, C)."""
    cur = x[:, 0, :]
    for k in range(sos.shape[0]):
        b0, b1, b2, _, a1, a2 = sos[k]
        z = zi[k]
        new = b0 * cur + z[:, 0]
        z[:, 0] = (b1 * cur - a1 * new) + z[:, 1]
        z[:, 1] = b2 * cur - a2 * new
        cur = new
    return cur[:, None, :]


def _trailing_fir(extended: np.ndarray, kernels: np.ndarray, n_out: int, axis: int) -> np.ndarray:
    """``out[d, ..., k, ...] = sum_j kernels[d, j] · extended[..., k + j, ...]`` for k < n_out (time on ``axis``).

    The sum is taken in the same order (j = 0, 1, ...) for every output sample, elementwise, so the result for a
    sample does not depend on how many samples are computed at once (bit-identical block vs. streaming).
    """
    window = kernels.shape[1]
    if n_out == 1 and axis == 1 and extended.ndim == 3:  # one tick: all products at once, then the same ordered sum
        prod = kernels[:, :, None, None] * np.moveaxis(extended, 1, 0)[None]  # (2, window, B, n)
        return np.add.reduce(prod, axis=1)[:, :, None, :]  # reduction over a non-inner axis: sequential in j
    coeff = kernels.reshape(kernels.shape + (1,) * extended.ndim)  # (2, window, 1, ...)
    index = [slice(None)] * extended.ndim
    index[axis] = slice(0, n_out)
    out = coeff[:, 0] * extended[tuple(index)]
    term = np.empty_like(out)
    for j in range(1, window):
        index[axis] = slice(j, j + n_out)
        np.multiply(coeff[:, j], extended[tuple(index)], out=term)
        out += term
    return out


def causal_savgol_derivatives(
    q: np.ndarray, fs_hz: float, window: int = 31, polyorder: int = 3, axis: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Strictly causal Savitzky-Golay first and second derivatives (authors' ``CausalDiff_SavGol``).

    A cubic (``polyorder``) is fitted to the trailing ``window`` samples ``q[k−window+1 .. k]`` and differentiated at
    its last sample k. The signal is replicate-padded with ``window − 1`` copies of ``q[0]`` at the start, so a
    ramp starting at k = 0 has zero derivatives there. Exact for polynomials of degree <= ``polyorder`` once
    ``k >= window − 1``. Changing ``q[k']`` never changes outputs at ``k < k'``.

    Args:
        q: signal (e.g. joint position [rad]) with time along ``axis`` at ``fs_hz`` [Hz].
        fs_hz: sampling rate in Hz; window: odd or even window length (authors: 31); polyorder: fit degree (3).
        axis: time axis.

    Returns:
        ``(qdot, qddot)`` float64 arrays of the shape of ``q`` [unit/s, unit/s²].
    """
    arr = _as_float_array(q, "causal_savgol_derivatives")
    if arr.ndim == 0 or arr.shape[axis] == 0:
        raise ValueError(f"causal_savgol_derivatives: q needs samples along axis {axis}, got shape {arr.shape}")
    kernels = savgol_kernels(window, polyorder, fs_hz)
    axis = axis % arr.ndim
    first = np.take(arr, [0], axis=axis)
    reps = [1] * arr.ndim
    reps[axis] = kernels.shape[1] - 1
    extended = np.concatenate([np.tile(first, reps), arr], axis=axis)
    out = _trailing_fir(extended, kernels, arr.shape[axis], axis)
    return out[0], out[1]


_STEP_CACHE: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
_STEP_SAMPLES = 2048


def _step_states(sos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Zero-state unit-step response of ``sos``: outputs (M,) and states after each sample (M, n_sections, 2).

    M = 2048 samples, computed once per filter; by then the response of a stable low-pass has settled to machine
    precision, so callers use the last entry for later samples.
    """
    key = sos.tobytes()
    if key not in _STEP_CACHE:
        ys, zs = np.empty(_STEP_SAMPLES), np.empty((_STEP_SAMPLES, sos.shape[0], 2))
        z = np.zeros((sos.shape[0], 2))
        one = np.ones(1)
        for k in range(_STEP_SAMPLES):
            y, z = scipy.signal.sosfilt(sos, one, zi=z)
            ys[k], zs[k] = y[0], z
        _STEP_CACHE[key] = (ys, zs)
    return _STEP_CACHE[key]


class CausalInputFilter:
    """Stateful, batched, strictly causal computation of the model input features ``[Δq, q̇, q̈, u, q0]``.

    For each of ``n_streams`` independent streams (e.g. vectorised environments) it keeps:

    * ``q0``: the raw joint position of the stream's first sample after a reset; ``Δq = q − q0``;
    * a Butterworth low-pass (``input_denoise_sos``: order 4, 15 Hz) with zero initial state applied to ``Δq``
      and to ``u − u_offset``;
    * the last ``window − 1`` filtered ``Δq`` samples for the causal Savitzky-Golay derivatives (replicate padding
      with the first filtered sample after a reset).

    ``update`` accepts blocks of any length (including one sample) and returns bit-identical features whether an
    episode is processed in one block or sample by sample; ``prepare_episode`` uses it in block mode and the online
    estimator per control tick.

    Feature layout along the last axis (``n = n_joints``): ``[Δq_f (0:n) | q̇ (n:2n) | q̈ (2n:3n) | u_f (3n:4n) |
    q0 (4n:5n)]``, units rad, rad/s, rad/s², unit of u (Pa), rad.

    Args:
        n_streams: number of independent streams B.
        n_joints: number of joints n.
        fs_hz: sampling rate in Hz (100).
        cutoff_hz: input denoising cutoff in Hz (15).
        butter_order: order of the causal Butterworth denoiser (4).
        savgol_window: Savitzky-Golay window length in samples (31).
        savgol_polyorder: Savitzky-Golay polynomial order (3).
        u_offset: (n,) or (B, n) actuation offset subtracted from ``u`` before filtering; None → zeros.
    """

    def __init__(
        self,
        n_streams: int,
        n_joints: int,
        fs_hz: float = 100.0,
        *,
        cutoff_hz: float = DEFAULT_DENOISE_CUTOFF_HZ,
        butter_order: int = 4,
        savgol_window: int = 31,
        savgol_polyorder: int = 3,
        u_offset: np.ndarray | None = None,
    ) -> None:
        if int(n_streams) != n_streams or n_streams < 1:
            raise ValueError(f"CausalInputFilter: n_streams must be a positive integer, got {n_streams!r}")
        if int(n_joints) != n_joints or n_joints < 1:
            raise ValueError(f"CausalInputFilter: n_joints must be a positive integer, got {n_joints!r}")
        self.n_streams = int(n_streams)
        self.n_joints = int(n_joints)
        self.fs_hz = _check_fs(fs_hz, "CausalInputFilter")
        self.sos = input_denoise_sos(self.fs_hz, cutoff_hz, butter_order)
        self.kernels = savgol_kernels(savgol_window, savgol_polyorder, self.fs_hz)
        self.window = self.kernels.shape[1]
        b, n = self.n_streams, self.n_joints
        self._zi = np.zeros((self.sos.shape[0], b, 2, 2 * n))
        self._history = np.zeros((b, self.window - 1, n))
        self._q0 = np.zeros((b, n))
        self._u_offset = np.zeros((b, n))
        self._fresh = np.ones(b, dtype=bool)
        self._n_seen = np.zeros(b, dtype=np.int64)
        if u_offset is not None:
            self.set_u_offset(u_offset)

    @property
    def n_features(self) -> int:
        """Number of feature channels, ``5 · n_joints``."""
        return 5 * self.n_joints

    @property
    def n_seen(self) -> np.ndarray:
        """(B,) samples processed per stream since its last reset."""
        return self._n_seen.copy()

    @property
    def warm(self) -> np.ndarray:
        """(B,) bool: the derivative window holds only real samples (``n_seen >= window``)."""
        return self._n_seen >= self.window

    @property
    def q0(self) -> np.ndarray:
        """(B, n) initial joint positions [rad] (meaningless for streams that have not seen a sample)."""
        return self._q0.copy()

    @property
    def u_offset(self) -> np.ndarray:
        """(B, n) actuation offsets subtracted from ``u``."""
        return self._u_offset.copy()

    def stream_mask(self, streams: Any) -> np.ndarray:
        """(B,) bool mask of the streams named by ``streams`` (None = all; an int, indices, or a bool mask)."""
        mask = np.zeros(self.n_streams, dtype=bool)
        if streams is None:
            mask[:] = True
            return mask
        sel = np.asarray(streams)
        if sel.dtype == bool:
            if sel.shape != (self.n_streams,):
                raise ValueError(f"CausalInputFilter: boolean streams mask must have shape ({self.n_streams},)")
            return sel.copy()
        idx = np.atleast_1d(sel).astype(np.int64)
        if idx.size and (idx.min() < -self.n_streams or idx.max() >= self.n_streams):
            raise IndexError(f"CausalInputFilter: stream index out of range for {self.n_streams} streams: {idx}")
        mask[idx] = True
        return mask

    def set_u_offset(self, u_offset: np.ndarray, streams: Any = None) -> None:
        """Set the actuation offset (n,) or (B_sel, n) for the selected streams (default all)."""
        mask = self.stream_mask(streams)
        off = np.asarray(u_offset, dtype=np.float64)
        if off.shape not in ((self.n_joints,), (int(mask.sum()), self.n_joints)):
            raise ValueError(
                f"CausalInputFilter: u_offset must have shape ({self.n_joints},) or ({int(mask.sum())}, "
                f"{self.n_joints}), got {off.shape}"
            )
        if not np.all(np.isfinite(off)):
            raise ValueError("CausalInputFilter: u_offset contains non-finite values")
        self._u_offset[mask] = off

    def reset(self, streams: Any = None, u_offset: np.ndarray | None = None) -> None:
        """Forget the state of the selected streams (indices or (B,) bool mask; default all).

        The next sample of a reset stream defines its ``q0`` and starts the filters from zero state. When
        ``u_offset`` is given it replaces the offset of those streams (otherwise the offset is kept).
        """
        mask = self.stream_mask(streams)
        self._zi[:, mask] = 0.0
        self._history[mask] = 0.0
        self._q0[mask] = 0.0
        self._fresh[mask] = True
        self._n_seen[mask] = 0
        if u_offset is not None:
            self.set_u_offset(u_offset, mask)

    def u_step_response(self, n_samples: int) -> np.ndarray:
        """(n_samples,) zero-state response of the input Butterworth to a unit step (sample 0 = first sample).

        ``filter(u − c) = filter(u) − c · u_step_response`` for a filter started from zero state at a reset, which
        is how :meth:`rebase_u_offset` and :meth:`estimator.online.StreamingEstimator.rebase_u_offset` correct
        features computed with a provisional offset.
        """
        ys, _ = _step_states(self.sos)
        return ys[np.minimum(np.arange(int(n_samples)), ys.shape[0] - 1)]

    def rebase_u_offset(self, u_offset: np.ndarray, streams: Any = None) -> np.ndarray:
        """Replace the offset of the selected streams *as if it had been used since their last reset*.

        The filter state is corrected exactly (linearity and the zero initial state at the reset); features
        already returned are not touched: the caller corrects a stored ``u`` feature of sample ``k`` (0 = first
        sample after the reset) by ``-delta · u_step_response(k + 1)[k]``.

        Args:
            u_offset: (n,) or (B_sel, n) new offset for the selected streams.
            streams: indices or (B,) bool mask; None = all.

        Returns:
            (B, n) ``delta = new − old`` offset (zero rows for unselected streams).
        """
        mask = self.stream_mask(streams)
        old = self._u_offset.copy()
        self.set_u_offset(u_offset, mask)
        delta = np.where(mask[:, None], self._u_offset - old, 0.0)
        seen = mask & (self._n_seen > 0)
        if seen.any():
            idx = np.flatnonzero(seen)
            _, states = _step_states(self.sos)
            z = states[np.minimum(self._n_seen[idx] - 1, states.shape[0] - 1)]  # (B_sel, n_sections, 2) after n_seen
            n = self.n_joints
            self._zi[:, idx, :, n:] -= z.transpose(1, 0, 2)[..., None] * delta[idx][None, :, None, :]
        return delta

    _STATE = ("_zi", "_history", "_q0", "_u_offset", "_fresh", "_n_seen")

    def update(self, q: np.ndarray, u: np.ndarray, streams: Any = None) -> np.ndarray:
        """Consume the next block of raw samples of every stream (or of the selected ones) and return their features.

        Args:
            q: (B, M, n) raw joint positions [rad] for M >= 1 consecutive samples, or (B, n) for one sample.
            u: actuation signal of the same shape as ``q`` (Pa).
            streams: None (all streams) or indices / a (B,) bool mask: only these streams consume their rows of
                ``q``/``u``; the others keep their state and get zero feature rows.

        Returns:
            (B, M, 5n) float64 features, or (B, 5n) for single-sample input.
        """
        if streams is not None:
            mask = self.stream_mask(streams)
            if not mask.all():
                return self._update_subset(np.flatnonzero(mask), q, u)
        q_arr = np.asarray(q, dtype=np.float64)
        u_arr = np.asarray(u, dtype=np.float64)
        single = q_arr.ndim == 2
        if single:
            q_arr = q_arr[:, None, :]
            u_arr = u_arr[:, None, :] if u_arr.ndim == 2 else u_arr
        b, n = self.n_streams, self.n_joints
        if q_arr.ndim != 3 or q_arr.shape[0] != b or q_arr.shape[2] != n or q_arr.shape[1] < 1:
            raise ValueError(f"CausalInputFilter.update: q must have shape ({b}, M, {n}) or ({b}, {n}), got {q.shape}")
        if u_arr.shape != q_arr.shape:
            raise ValueError(f"CausalInputFilter.update: u shape {np.shape(u)} does not match q shape {np.shape(q)}")
        if not (np.isfinite(q_arr).all() and np.isfinite(u_arr).all()):
            bad = "q" if not np.isfinite(q_arr).all() else "u"
            raise ValueError(f"CausalInputFilter.update: non-finite values in {bad}; the filter state is unchanged")
        m = q_arr.shape[1]
        fresh = self._fresh
        any_fresh = bool(fresh.any())
        if any_fresh:
            self._q0[fresh] = q_arr[fresh, 0]
        raw = np.concatenate([q_arr - self._q0[:, None, :], u_arr - self._u_offset[:, None, :]], axis=2)
        if m == 1:  # one tick (the online case): the same recursion as sosfilt, without its per-call overhead
            filtered = _sosfilt_one(self.sos, raw, self._zi)
        else:
            filtered, self._zi = scipy.signal.sosfilt(self.sos, raw, axis=1, zi=self._zi)
        dq_f = filtered[:, :, :n]
        if any_fresh:
            self._history[fresh] = dq_f[fresh, :1, :]
        extended = np.concatenate([self._history, dq_f], axis=1)
        derivs = _trailing_fir(extended, self.kernels, m, axis=1)
        self._history = extended[:, m:, :].copy()
        self._fresh[:] = False
        self._n_seen += m
        features = np.concatenate(
            [dq_f, derivs[0], derivs[1], filtered[:, :, n:], np.broadcast_to(self._q0[:, None, :], (b, m, n))],
            axis=2,
        )
        return features[:, 0, :] if single else features

    def _update_subset(self, idx: np.ndarray, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`update` of the streams ``idx`` only (the state of the others is untouched)."""
        q_arr, u_arr = np.asarray(q, dtype=np.float64), np.asarray(u, dtype=np.float64)
        if q_arr.ndim not in (2, 3) or q_arr.shape[0] != self.n_streams or u_arr.shape != q_arr.shape:
            raise ValueError(f"CausalInputFilter.update: q and u must have shape ({self.n_streams}, [M,] "
                             f"{self.n_joints}), got {q_arr.shape} and {u_arr.shape}")
        out = np.zeros((*q_arr.shape[:-1], self.n_features))
        if idx.size == 0:
            return out
        sub = object.__new__(CausalInputFilter)
        sub.__dict__.update(self.__dict__)
        sub.n_streams = int(idx.size)
        sub._zi = self._zi[:, idx]
        for name in self._STATE[1:]:
            setattr(sub, name, getattr(self, name)[idx])
        out[idx] = sub.update(q_arr[idx], u_arr[idx])
        self._zi[:, idx] = sub._zi
        for name in self._STATE[1:]:
            getattr(self, name)[idx] = getattr(sub, name)
        return out


# ----------------------------------------------------------------------------------------------------------------
# Synchronisation, offsets and frames
# ----------------------------------------------------------------------------------------------------------------


def zero_order_hold(
    t_src: np.ndarray,
    x_src: np.ndarray,
    t_dst: np.ndarray,
    *,
    before: Literal["error", "first", "nan"] = "error",
) -> np.ndarray:
    """Resample a stream onto other time stamps by zero-order hold (last source sample at or before each target).

    ``y[k] = x_src[i]`` with ``i = max{i : t_src[i] <= t_dst[k]}`` (an exactly equal stamp selects that sample).

    Args:
        t_src: (N_src,) strictly increasing source time stamps [s].
        x_src: (N_src, ...) source samples.
        t_dst: (N_dst,) target time stamps [s] (any order).
        before: what to do for targets earlier than ``t_src[0]``: ``"error"`` (raise), ``"first"`` (hold the first
            sample backwards) or ``"nan"`` (fill NaN; float output).

    Returns:
        (N_dst, ...) array with the dtype of ``x_src`` (float64 for ``before="nan"``).
    """
    ts = np.asarray(t_src, dtype=np.float64)
    td = np.asarray(t_dst, dtype=np.float64)
    xs = np.asarray(x_src)
    if ts.ndim != 1 or ts.shape[0] < 1:
        raise ValueError(f"zero_order_hold: t_src must have shape (N_src,) with N_src >= 1, got {ts.shape}")
    if xs.ndim < 1 or xs.shape[0] != ts.shape[0]:
        raise ValueError(f"zero_order_hold: x_src must have first dimension {ts.shape[0]}, got shape {xs.shape}")
    if td.ndim != 1:
        raise ValueError(f"zero_order_hold: t_dst must be one-dimensional, got shape {td.shape}")
    if not (np.isfinite(ts).all() and np.isfinite(td).all()):
        raise ValueError("zero_order_hold: time stamps must be finite")
    if ts.shape[0] > 1 and not np.all(np.diff(ts) > 0):
        raise ValueError("zero_order_hold: t_src must be strictly increasing")
    if before not in ("error", "first", "nan"):
        raise ValueError(f"zero_order_hold: before must be 'error', 'first' or 'nan', got {before!r}")
    idx = np.searchsorted(ts, td, side="right") - 1
    early = idx < 0
    if early.any() and before == "error":
        k = int(np.argmax(early))
        raise ValueError(
            f"zero_order_hold: t_dst[{k}]={td[k]!r} is before the first source stamp t_src[0]={ts[0]!r} "
            f"({int(early.sum())} targets); pass before='first' or 'nan' to allow it"
        )
    out = xs[np.maximum(idx, 0)]
    if early.any() and before == "nan":
        out = out.astype(np.float64)
        out[early] = np.nan
    return out


def _window_mask(t: np.ndarray, window_s: tuple[float, float] | list[float], where: str) -> np.ndarray:
    if len(window_s) != 2 or not window_s[0] <= window_s[1]:
        raise ValueError(
            f"{where}: window_s must be [t1, t2] with t1 <= t2 (s since the first sample), got {window_s!r}"
        )
    rel = t - t[0]
    mask = (rel >= window_s[0]) & (rel <= window_s[1])
    if not mask.any():
        raise ValueError(
            f"{where}: no samples in window {list(window_s)} s (episode spans 0..{float(rel[-1]):.3f} s since t[0])"
        )
    return mask


def static_offset(x: np.ndarray, t: np.ndarray, window_s: tuple[float, float] | list[float]) -> np.ndarray:
    """Per-channel mean of ``x`` over ``t1 <= t − t[0] <= t2`` (the static, non-contact phase).

    Args:
        x: (N, ...) samples; t: (N,) time stamps [s]; window_s: ``[t1, t2]`` in seconds since the first sample.

    Returns:
        (...) float64 offset (``x.shape[1:]``).
    """
    arr = _as_float_array(x, "static_offset")
    tt = np.asarray(t, dtype=np.float64)
    if tt.ndim != 1 or arr.ndim < 1 or arr.shape[0] != tt.shape[0]:
        raise ValueError(f"static_offset: x must have first dimension len(t)={tt.shape[0]}, got shape {arr.shape}")
    return arr[_window_mask(tt, window_s, "static_offset")].mean(axis=0)


def remove_static_offset(x: np.ndarray, t: np.ndarray, window_s: tuple[float, float] | list[float]) -> np.ndarray:
    """``x − static_offset(x, t, window_s)``: subtract the static-phase mean of each channel (sensor offset removal).

    Returns:
        float64 array of the shape of ``x``.
    """
    arr = _as_float_array(x, "remove_static_offset")
    return arr - static_offset(arr, t, window_s)


def estimate_u_offset(u: np.ndarray, t: np.ndarray, window_s: float = 3.0) -> np.ndarray:
    """Actuation offset as the authors estimate it: the mean of ``u`` over ``t − t[0] <= window_s`` (3 s).

    Give the same offset to an online ``CausalInputFilter`` (``u_offset=``) to reproduce ``prepare_episode``.

    Args:
        u: (N, n) actuation signal; t: (N,) time stamps [s]; window_s: length of the initial window [s].

    Returns:
        (n,) float64 offset.
    """
    return static_offset(u, t, (0.0, float(window_s)))


def wrench_sensor_to_base(wrench_sensor: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Rotate a wrench from the sensor frame to the base frame: ``f_b = R f_s``, ``m_b = R m_s``.

    The moment stays about the sensor origin (only its coordinates change), as in the authors' processing.

    Args:
        wrench_sensor: (N, 6) ``fx, fy, fz`` [N], ``mx, my, mz`` [Nm] in the sensor frame.
        rotation: (N, 3, 3) or (3, 3) rotation base <- sensor.

    Returns:
        (N, 6) float64 wrench in the base frame.
    """
    w = _as_float_array(wrench_sensor, "wrench_sensor_to_base")
    r = _as_float_array(rotation, "wrench_sensor_to_base")
    if w.ndim != 2 or w.shape[1] != 6:
        raise ValueError(f"wrench_sensor_to_base: wrench_sensor must have shape (N, 6), got {w.shape}")
    if r.shape == (3, 3):
        r = r[None]
    elif r.shape != (w.shape[0], 3, 3):
        raise ValueError(
            f"wrench_sensor_to_base: rotation must have shape ({w.shape[0]}, 3, 3) or (3, 3), got {r.shape}"
        )
    forces = np.einsum("nij,nj->ni", np.broadcast_to(r, (w.shape[0], 3, 3)), w[:, :3])
    moments = np.einsum("nij,nj->ni", np.broadcast_to(r, (w.shape[0], 3, 3)), w[:, 3:])
    return np.concatenate([forces, moments], axis=1)


# ----------------------------------------------------------------------------------------------------------------
# Episode pipeline
# ----------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PreparedEpisode:
    """Model-ready arrays of one episode plus what was estimated on the way.

    Attributes:
        name: episode name.
        t: (N,) time stamps [s].
        x: (N, 5n) inputs ``[Δq, q̇, q̈, u, q0]`` (see ``CausalInputFilter``), physical units.
        wrench: (N, 6) processed base-frame wrench [N, Nm] (offset removed, 15 Hz zero-phase denoised).
        u_offset: (n,) actuation offset subtracted from ``u``.
        wrench_offset: (6,) base-frame static-phase wrench offset subtracted (zeros when not removed).
        fs_hz: sampling rate [Hz].
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    wrench: np.ndarray
    u_offset: np.ndarray
    wrench_offset: np.ndarray
    fs_hz: float


def _episode_fs(episode: Episode, name: str, rtol: float = 0.01) -> float:
    fs = float(episode.metadata["sampling_rate_hz"])
    dt = np.diff(np.asarray(episode.t, dtype=np.float64))
    median_dt = float(np.median(dt))
    if abs(median_dt * fs - 1.0) > rtol:
        raise ValueError(
            f"prepare_episode: episode {name!r}: field 't' has median step {median_dt:.6g} s, inconsistent with "
            f"metadata.sampling_rate_hz={fs} Hz (filters assume a uniform grid; resample with zero_order_hold first)"
        )
    return fs


def preprocess_episode(
    episode: Episode,
    *,
    u_offset: np.ndarray | None = None,
    u_offset_window_s: float = 3.0,
    static_window_s: tuple[float, float] | list[float] | None = None,
    remove_wrench_offset: bool = True,
    denoise_cutoff_hz: float = DEFAULT_DENOISE_CUTOFF_HZ,
    fpf_order: int = DEFAULT_FPF_ORDER,
    input_cutoff_hz: float = DEFAULT_DENOISE_CUTOFF_HZ,
    butter_order: int = 4,
    savgol_window: int = 31,
    savgol_polyorder: int = 3,
    dtype: type[np.floating] = np.float64,
) -> PreparedEpisode:
    """The authors' episode pipeline (digest §4.2) with every setting exposed; returns a ``PreparedEpisode``.

    See ``prepare_episode`` for the steps and the common arguments.
    """
    name = episode.name
    episode.validate(source=f"episode {name!r}")
    fs = _episode_fs(episode, name)
    t = np.asarray(episode.t, dtype=np.float64)

    # outputs: base frame -> static-phase offset -> episode-level zero-phase denoising
    wrench = wrench_sensor_to_base(episode.wrench_raw, episode.sensor_rotation)
    wrench_offset = np.zeros(6)
    if remove_wrench_offset:
        window = episode.metadata["static_window_s"] if static_window_s is None else static_window_s
        try:
            wrench_offset = static_offset(wrench, t, window)
        except ValueError as exc:
            raise EpisodeFormatError(f"episode {name!r}", "metadata.static_window_s", str(exc)) from None
        wrench = wrench - wrench_offset
    wrench = denoise_wrench(wrench, fs, denoise_cutoff_hz, fpf_order)

    # inputs: u offset -> causal Butterworth on dq and u -> causal Savitzky-Golay derivatives of filtered dq
    n = episode.n_joints
    if u_offset is None:
        u_off = estimate_u_offset(episode.u, t, u_offset_window_s)
    else:
        u_off = np.asarray(u_offset, dtype=np.float64)
        if u_off.shape != (n,) or not np.isfinite(u_off).all():
            raise ValueError(
                f"prepare_episode: episode {name!r}: field 'u_offset' must be a finite ({n},) array, got {u_off.shape}"
            )
    input_filter = CausalInputFilter(
        1,
        n,
        fs,
        cutoff_hz=input_cutoff_hz,
        butter_order=butter_order,
        savgol_window=savgol_window,
        savgol_polyorder=savgol_polyorder,
        u_offset=u_off,
    )
    x = input_filter.update(episode.q[None], episode.u[None])[0]
    return PreparedEpisode(
        name=name,
        t=t,
        x=x.astype(dtype, copy=False),
        wrench=wrench.astype(dtype, copy=False),
        u_offset=u_off,
        wrench_offset=wrench_offset,
        fs_hz=fs,
    )


def prepare_episode(
    episode: Episode,
    *,
    u_offset: np.ndarray | None = None,
    u_offset_window_s: float = 3.0,
    static_window_s: tuple[float, float] | list[float] | None = None,
    remove_wrench_offset: bool = True,
    denoise_cutoff_hz: float = DEFAULT_DENOISE_CUTOFF_HZ,
    dtype: type[np.floating] = np.float64,
) -> tuple[np.ndarray, np.ndarray]:
    """Model-ready inputs and labels of one episode, in physical units (authors' §4.2 pipeline).

    Outputs (labels): ``wrench_raw`` rotated to the base frame (``f_b = R f_s``, ``m_b = R m_s``), minus its mean
    over the static phase ``metadata["static_window_s"]`` (s since the first sample), then the zero-phase FFT
    low-pass at 15 Hz (order 8) over the whole episode.

    Inputs: ``Δq = q − q[0]`` and ``u − u_offset`` (default offset: mean of ``u`` over the first 3 s) through the
    causal Butterworth (order 4, 15 Hz, zero initial state); ``q̇``, ``q̈`` by the causal Savitzky-Golay filter
    (31, 3) of the filtered ``Δq``; ``q0 = q[0]`` repeated. Computed by ``CausalInputFilter`` in one block, so an
    online filter given the same ``u_offset`` reproduces ``x`` exactly.

    Args:
        episode: a valid ``estimator.episodes.Episode`` on a uniform time grid.
        u_offset: (n,) actuation offset; None → ``estimate_u_offset(u, t, u_offset_window_s)``.
        u_offset_window_s: initial window for the offset estimate [s].
        static_window_s: override of ``metadata["static_window_s"]``.
        remove_wrench_offset: False skips the static-phase offset removal (as for pretraining data).
        denoise_cutoff_hz: wrench denoising cutoff ``f_c^dn`` [Hz].
        dtype: output dtype (float64 or float32).

    Returns:
        ``(x, wrench)``: (N, 5n) inputs ``[Δq, q̇, q̈, u, q0]`` and (N, 6) processed base-frame wrench.

    Raises:
        EpisodeFormatError / ValueError naming the episode and the field.
    """
    prepared = preprocess_episode(
        episode,
        u_offset=u_offset,
        u_offset_window_s=u_offset_window_s,
        static_window_s=static_window_s,
        remove_wrench_offset=remove_wrench_offset,
        denoise_cutoff_hz=denoise_cutoff_hz,
        dtype=dtype,
    )
    return prepared.x, prepared.wrench
