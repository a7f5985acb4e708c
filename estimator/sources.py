"""Wrench sources: one protocol for everything that turns a stream of proprioception into a wrench estimate.

A :class:`WrenchSource` is batched over ``S`` streams (vectorised envs) and returns, every 100 Hz tick, a
:class:`WrenchEstimate` for ``H`` horizons ``horizons_s`` (the forecast of the base-frame wrench at ``t + h``). The
observation wrappers (``fdn_env.wrappers``), the impedance controller and the closed-loop harness all consume this
one protocol, so every estimator can be scored in the loop.

====================  =====================================================================================
source                what it returns
====================  =====================================================================================
``"fdn"``             :class:`FDNSource`: the streaming FDN (:class:`estimator.online.StreamingEstimator`); the
                      actuation offset ``u_offset`` is estimated automatically from the first ``static_s`` s of
                      each stream (as ``estimator.signal.estimate_u_offset`` offline) and applied retroactively
                      (exactly), so the features equal the offline pipeline's.
``"sensor"``          :class:`SensorSource`: the privileged F/T sensor processed like the estimator's target: the
                      raw reading in the base frame (``measurement``) minus its mean over the first ``static_s`` s
                      of the stream; optional ``delay_s`` and seeded Gaussian ``noise_std``. The same value for
                      every horizon (a zero-order hold; std = ``noise_std``); mean 0 and std
                      :data:`PRIOR_STD` until warm.
``"delayed"``         :class:`DelayedSensorSource`: the sensor delayed by 100 ms.
``"none"``            :class:`NoneSource`: no information: ``valid`` False, mean 0, std :data:`PRIOR_STD`.
====================  =====================================================================================

More names can be added with :func:`register_source`; :func:`make_source` builds any of them.

Never NaN: the built-in sources hold the last valid sample on non-finite input and flag it; :class:`GuardedSource`
(which the wrappers always use) turns a source that raises or returns non-finite or mis-shaped values into
``valid=False`` with a finite fallback (the stream's last good mean with its std inflated, or mean 0 with
:data:`PRIOR_STD`). Pure numpy/torch: this module never imports Gymnasium or MuJoCo.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "PRIOR_STD",
    "WrenchEstimate",
    "WrenchSource",
    "FDNSource",
    "SensorSource",
    "DelayedSensorSource",
    "NoneSource",
    "GuardedSource",
    "make_source",
    "register_source",
    "source_names",
    "stream_mask",
    "supports_stream_ids",
]

#: (6,) prior std of the offset-free base-frame wrench, N (fx, fy, fz) and Nm (mx, my, mz): the spread a source
#: reports when it knows nothing (``NoneSource``, fallbacks). About the magnitude of the simulated and the
#: paper's recorded grinding wrench (forces 100-600 N, torques 30-190 Nm peak).
PRIOR_STD = np.array([150.0, 150.0, 150.0, 50.0, 50.0, 50.0])


@dataclass
class WrenchEstimate:
    """One tick of a :class:`WrenchSource` for S streams and H horizons.

    Attributes:
        mean: (S, H, 6) float64, base frame, N / Nm: the estimate of the wrench at ``t + horizons_s[h]``.
        std: (S, H, 6) float64 >= 0 predictive std (0 for deterministic sources).
        valid: (S,) bool: the estimate is usable (warm, finite input, source healthy).
        warm: (S,) bool: the source has enough history (e.g. L samples and a complete offset window).
    """

    mean: np.ndarray
    std: np.ndarray
    valid: np.ndarray
    warm: np.ndarray


@runtime_checkable
class WrenchSource(Protocol):
    """Anything that turns proprioception (and, if privileged, the F/T reading) into a wrench estimate."""

    n_streams: int
    horizons_s: tuple[float, ...]

    def reset(self, stream_ids: Any = None, **kwargs: Any) -> None:
        """Forget the selected streams (None = all; indices or an (S,) bool mask)."""
        ...

    def update(self, q: np.ndarray, u: np.ndarray, measurement: np.ndarray | None = None) -> WrenchEstimate:
        """One sample per stream: q (S, n) rad, u (S, n) actuation (Pa), measurement (S, 6) raw base-frame F/T.

        Optional extension (the built-in sources have it): a keyword ``stream_ids`` (None = all; indices or an (S,)
        bool mask) makes only the selected streams consume their row; the others are unchanged and their rows of
        the result repeat their last estimate. The vectorised wrappers use it to feed the first observation of an
        env that was just reset; see :func:`supports_stream_ids`.
        """
        ...


def _accepts(fn: Callable, keyword: str) -> bool:
    """True when callable ``fn`` takes the keyword argument ``keyword`` (or ``**kwargs``)."""
    import inspect

    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return keyword in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def supports_stream_ids(source: Any) -> bool:
    """True when ``source.update`` accepts the optional ``stream_ids`` keyword (see :class:`WrenchSource`)."""
    return isinstance(source, GuardedSource) or _accepts(source.update, "stream_ids")


# ----------------------------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------------------------


def stream_mask(stream_ids: Any, n_streams: int, where: str = "stream_mask") -> np.ndarray:
    """(S,) bool mask from None (all), an int, indices or a bool mask; ``where`` names the caller in errors."""
    mask = np.zeros(n_streams, dtype=bool)
    if stream_ids is None:
        mask[:] = True
        return mask
    sel = np.asarray(stream_ids)
    if sel.dtype == bool:
        if sel.shape != (n_streams,):
            raise ValueError(f"{where}: a boolean stream mask must have shape ({n_streams},), got {sel.shape}")
        return sel.copy()
    idx = np.atleast_1d(sel).astype(np.int64)
    if idx.size and (idx.min() < -n_streams or idx.max() >= n_streams):
        raise IndexError(f"{where}: stream index out of range for {n_streams} streams: {idx.tolist()}")
    mask[idx] = True
    return mask


def _check_horizons(horizons_s: Sequence[float] | float, where: str) -> tuple[float, ...]:
    hs = tuple(float(h) for h in np.atleast_1d(np.asarray(horizons_s, dtype=np.float64)))
    if not hs or not all(np.isfinite(h) and h >= 0 for h in hs):
        raise ValueError(f"{where}: horizons_s must be a non-empty sequence of finite times >= 0 s, got {horizons_s!r}")
    return hs


def _check_streams(n_streams: int, where: str) -> int:
    if isinstance(n_streams, bool) or int(n_streams) != n_streams or n_streams < 1:
        raise ValueError(f"{where}: n_streams must be a positive integer, got {n_streams!r}")
    return int(n_streams)


def _rows(x: np.ndarray | None, n_streams: int, width: int | None, name: str, where: str
          ) -> tuple[np.ndarray, np.ndarray]:
    """(S, width) float64 array (NaN when ``x`` is None) and the (S,) mask of its finite rows."""
    if x is None:
        w = 6 if width is None else width
        return np.full((n_streams, w), np.nan), np.zeros(n_streams, dtype=bool)
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1 and n_streams == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[0] != n_streams or (width is not None and arr.shape[1] != width):
        want = f"({n_streams}, {width if width is not None else 'n'})"
        raise ValueError(f"{where}: {name} must have shape {want}, got {arr.shape}")
    return arr, np.isfinite(arr).all(axis=1)


class _OffsetWindow:
    """Per-stream mean of a signal over the first ``n_static + 1`` samples (``t − t0 <= static_s``) of a stream.

    A stream starts at its first valid sample after a reset; invalid samples inside the window are skipped.
    """

    def __init__(self, n_streams: int, width: int, n_static: int) -> None:
        self.n_static = int(n_static)
        self.sum = np.zeros((n_streams, width))
        self.count = np.zeros(n_streams, dtype=np.int64)
        self.ticks = np.zeros(n_streams, dtype=np.int64)  # samples since the stream started
        self.started = np.zeros(n_streams, dtype=bool)
        self.final = np.zeros(n_streams, dtype=bool)

    def reset(self, mask: np.ndarray, final: bool = False) -> None:
        self.sum[mask] = 0.0
        self.count[mask] = 0
        self.ticks[mask] = 0
        self.started[mask] = False
        self.final[mask] = final

    def step(self, x: np.ndarray, valid: np.ndarray, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Account one sample of the streams ``sel``; returns (first, completing, collecting): streams whose first
        sample this is, whose window completes with it, and which are inside their window (this sample included)."""
        valid = valid & sel
        first = valid & ~self.started
        self.started |= valid
        inside = sel & self.started & ~self.final & (self.ticks <= self.n_static)
        add = inside & valid
        self.sum[add] += x[add]
        self.count[add] += 1
        completing = sel & self.started & ~self.final & (self.ticks >= self.n_static)
        return first, completing, inside

    def mean(self) -> np.ndarray:
        return self.sum / np.maximum(self.count, 1)[:, None]

    def advance(self, completing: np.ndarray, sel: np.ndarray) -> None:
        self.final |= completing
        self.ticks[self.started & sel] += 1


# ----------------------------------------------------------------------------------------------------------------
# FDN
# ----------------------------------------------------------------------------------------------------------------


def _load_forecaster(forecaster: Any) -> Any:
    from estimator.forecaster import Forecaster, load
    from estimator.weights import resolve_checkpoint

    if isinstance(forecaster, Forecaster):
        return forecaster
    if isinstance(forecaster, (str, os.PathLike)):
        return load(resolve_checkpoint(forecaster))
    raise TypeError(f"FDNSource: forecaster must be a Forecaster, a checkpoint path or 'default', got "
                    f"{type(forecaster).__name__}")


class FDNSource:
    """The streaming FDN estimator as a wrench source (proprioception only; ``measurement`` is ignored).

    Args:
        forecaster: a :class:`estimator.forecaster.Forecaster`, a checkpoint directory, or ``"default"`` (the
            shipped checkpoint, :data:`estimator.weights.DEFAULT_CHECKPOINT_DIR`).
        n_streams: S.
        horizons_s: H horizons in s (each 1..T samples; paper: 0.1 s, the sensor delay it compensates).
        static_s: length of each stream's initial window whose mean of ``u`` is the actuation offset, s (the
            training pipeline's ``estimate_u_offset`` window, 3 s). Until it has passed, the stream uses the
            first sample's ``u`` as a provisional offset and reports ``warm`` False; when it completes, the
            offset is applied retroactively and exactly (``StreamingEstimator.rebase_u_offset``).
        u_offset: (n,) or (S, n) known actuation offset (Pa); given, no offset is estimated.
        refresh_period, stagger, invalid_std_factor: see :class:`estimator.online.StreamingEstimator`
            (``max(horizons)/dt + refresh_period - 1 <= T``).
        backend: ``"torch"`` (the fused eager forward) or ``"onnx"`` (export once to ``onnx_path`` or a temporary
            file and run ONNX Runtime with one thread; falls back to eager with a warning if unavailable).
        onnx_path: where to write/read the exported model for ``backend="onnx"`` (None = a temporary directory).

    ``warm`` = L samples since the reset and the offset window complete; ``valid`` = warm, this tick's (q, u)
    finite, and the value comes from a finite forecast (not the constant predictor).
    """

    privileged = False

    def __init__(
        self,
        forecaster: Any = "default",
        n_streams: int = 1,
        horizons_s: Sequence[float] = (0.1,),
        static_s: float = 3.0,
        u_offset: np.ndarray | None = None,
        refresh_period: int = 1,
        stagger: bool = False,
        invalid_std_factor: float = 3.0,
        backend: str = "torch",
        onnx_path: str | os.PathLike[str] | None = None,
    ) -> None:
        from estimator.online import StreamingEstimator

        self.n_streams = _check_streams(n_streams, "FDNSource")
        self.horizons_s = _check_horizons(horizons_s, "FDNSource")
        if not (np.isfinite(static_s) and static_s >= 0):
            raise ValueError(f"FDNSource: static_s must be a finite number of seconds >= 0, got {static_s!r}")
        if backend not in ("torch", "onnx"):
            raise ValueError(f"FDNSource: backend must be 'torch' or 'onnx', got {backend!r}")
        self.forecaster = _load_forecaster(forecaster)
        self.backend = backend
        self.onnx_path = None if onnx_path is None else str(onnx_path)
        if backend == "onnx":
            self._use_onnx()
        self.static_s = float(static_s)
        self.fs_hz = self.forecaster.fs_hz
        self.n_joints = self.forecaster.n_inputs // 5
        self.estimator = StreamingEstimator(
            self.forecaster, self.n_streams, t_delay_s=max(self.horizons_s), refresh_period=refresh_period,
            stagger=stagger, invalid_std_factor=invalid_std_factor, u_offset=u_offset,
        )
        self.estimator.horizon_estimate(self.horizons_s)  # validates every horizon against T and refresh_period
        self.auto_offset = u_offset is None
        self._offset = _OffsetWindow(self.n_streams, self.n_joints, int(round(self.static_s * self.fs_hz)))
        self._offset.reset(np.ones(self.n_streams, dtype=bool), final=not self.auto_offset)

    def _use_onnx(self) -> None:
        import tempfile

        from estimator.export import export_onnx, load_onnx, onnx_available

        if not onnx_available():
            warnings.warn("FDNSource(backend='onnx'): onnx/onnxruntime are not installed (the 'export' extra); "
                          "using the eager torch forward", RuntimeWarning, stacklevel=3)
            self.backend = "torch"
            return
        path = self.onnx_path
        if path is None:
            path = os.path.join(tempfile.mkdtemp(prefix="fdn_onnx_"), "fdn.onnx")
        if not os.path.isfile(path):
            export_onnx(self.forecaster.model, path)
        self.onnx_path = path
        self.forecaster._fast = load_onnx(path, model=self.forecaster.model)  # same (x_norm) -> (trend, mu, logvar)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        if self.backend == "onnx":  # an ONNX Runtime session does not pickle: rebuilt from onnx_path on load
            import copy

            clone = _copy_without_fast(self.forecaster)
            estimator = copy.copy(self.estimator)
            estimator.forecaster = clone
            state["forecaster"], state["estimator"] = clone, estimator
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.backend == "onnx":
            self._use_onnx()
            self.estimator.forecaster = self.forecaster

    @property
    def warm(self) -> np.ndarray:
        """(S,) L samples since the reset and the offset window complete."""
        return self.estimator.warm & self._offset.final

    @property
    def u_offset(self) -> np.ndarray:
        """(S, n) actuation offsets in use (provisional until the offset window completes), Pa."""
        return self.estimator.features.u_offset

    def reset(self, stream_ids: Any = None, u_offset: np.ndarray | None = None, **kwargs: Any) -> None:
        """Forget the selected streams; ``u_offset`` (n,) or (S_sel, n) fixes their offset (else it is estimated
        again when ``u_offset`` was not given at construction). Other keywords (e.g. ``seed``) are ignored."""
        mask = stream_mask(stream_ids, self.n_streams, "FDNSource.reset")
        self.estimator.reset(mask, u_offset=u_offset)
        self._offset.reset(mask, final=not self.auto_offset or u_offset is not None)

    def update(self, q: np.ndarray, u: np.ndarray, measurement: np.ndarray | None = None,
               stream_ids: Any = None) -> WrenchEstimate:
        """One (q, u) sample per stream -> the FDN forecast at every horizon (see the class docstring);
        ``stream_ids``: only these streams consume their row (see :class:`WrenchSource`)."""
        s, n = self.n_streams, self.n_joints
        q_arr, ok_q = _rows(q, s, n, "q", "FDNSource.update")
        u_arr, ok_u = _rows(u, s, n, "u", "FDNSource.update")
        sel = stream_mask(stream_ids, s, "FDNSource.update")
        ok = ok_q & ok_u
        win = self._offset
        first, completing, _ = win.step(u_arr, ok, sel)
        if first.any() and (first & ~win.final).any():  # provisional offset: the stream's first sample
            fresh = first & ~win.final
            self.estimator.rebase_u_offset(u_arr[fresh], fresh)
        if completing.any():  # the window's mean (this sample included), applied as if used from the start
            self.estimator.rebase_u_offset(win.mean()[completing], completing)
        result = self.estimator.update(q_arr, u_arr, stream_ids=None if sel.all() else sel)
        win.advance(completing, sel)
        mean, std = self.estimator.horizon_estimate(self.horizons_s)
        warm = self.warm
        valid = warm & np.asarray(result.valid, dtype=bool) & self.estimator.usable
        return WrenchEstimate(mean, std, valid, warm)


def _copy_without_fast(forecaster: Any) -> Any:
    import copy

    clone = copy.copy(forecaster)
    clone._fast = None
    return clone


# ----------------------------------------------------------------------------------------------------------------
# privileged sensor
# ----------------------------------------------------------------------------------------------------------------


class SensorSource:
    """The privileged F/T sensor, processed like the estimator's training target (base frame, offset-free).

    ``measurement`` is the raw reading rotated into the base frame (``info["ft_base"]`` of the fdn_env envs). Per
    stream the offset is the mean of the first ``static_s`` s of valid readings (``t − t0 <= static_s``, as
    ``estimator.signal.static_offset`` offline); before the window completes the running mean is used and
    ``warm`` is False. The returned value is ``reading(t − delay_s) − offset + noise`` for every horizon (a
    zero-order hold: a sensor does not forecast); the offline target is additionally zero-phase low-passed at
    15 Hz, which a causal source cannot do.

    Args:
        n_streams: S.
        horizons_s: H horizons in s (all get the same value).
        static_s: offset window, s [3.0].
        delay_s: transport delay, s, rounded to samples [0].
        noise_std: std of added white Gaussian noise, N / Nm; a scalar or (6,) [0]. Also the reported ``std``.
        seed: seed of the per-stream noise generators (stream i uses ``seed + i``; None = fresh entropy;
            ``reset(..., seed=k)`` reseeds the reset streams).
        fs_hz: sample rate, Hz [100].
    """

    privileged = True

    def __init__(
        self,
        n_streams: int = 1,
        horizons_s: Sequence[float] = (0.1,),
        static_s: float = 3.0,
        delay_s: float = 0.0,
        noise_std: float | Sequence[float] = 0.0,
        seed: int | None = None,
        fs_hz: float = 100.0,
    ) -> None:
        self.n_streams = _check_streams(n_streams, type(self).__name__)
        self.horizons_s = _check_horizons(horizons_s, type(self).__name__)
        for name, value in (("static_s", static_s), ("delay_s", delay_s), ("fs_hz", fs_hz)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{type(self).__name__}: {name} must be a finite number >= 0, got {value!r}")
        noise = np.broadcast_to(np.asarray(noise_std, dtype=np.float64), (6,)).copy()
        if not (np.isfinite(noise).all() and (noise >= 0).all()):
            raise ValueError(f"{type(self).__name__}: noise_std must be finite and >= 0, got {noise_std!r}")
        self.static_s, self.delay_s, self.fs_hz = float(static_s), float(delay_s), float(fs_hz)
        self.noise_std = noise
        self.delay_samples = int(round(self.delay_s * self.fs_hz))
        s = self.n_streams
        self._offset = _OffsetWindow(s, 6, int(round(self.static_s * self.fs_hz)))
        self._buffer = np.zeros((s, self.delay_samples + 1, 6))  # raw base-frame readings, ring
        self._buffer_ok = np.zeros((s, self.delay_samples + 1), dtype=bool)
        self._pos = np.zeros(s, dtype=np.int64)
        self._last = np.zeros((s, 6))
        h = len(self.horizons_s)
        self._mean = np.zeros((s, h, 6))  # last estimate per stream
        self._std = np.broadcast_to(PRIOR_STD, (s, h, 6)).copy()
        self._valid = np.zeros(s, dtype=bool)
        self._warm = np.zeros(s, dtype=bool)
        self._rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(s)]
        self.reset(seed=seed)

    def reset(self, stream_ids: Any = None, seed: int | Sequence[int] | None = None, **kwargs: Any) -> None:
        """Forget the selected streams; ``seed`` reseeds their noise generators: an int ``k`` gives the selected
        streams, in order, ``k, k + 1, ...`` (like SB3's ``VecEnv.seed``), a sequence gives one seed per stream."""
        mask = stream_mask(stream_ids, self.n_streams, f"{type(self).__name__}.reset")
        self._offset.reset(mask)
        self._buffer[mask] = 0.0
        self._buffer_ok[mask] = False
        self._pos[mask] = 0
        self._last[mask] = 0.0
        self._mean[mask] = 0.0
        self._std[mask] = PRIOR_STD
        self._valid[mask] = False
        self._warm[mask] = False
        if seed is not None:
            idx = np.flatnonzero(mask)
            seeds = [int(seed) + j for j in range(idx.size)] if np.ndim(seed) == 0 else [int(k) for k in seed]
            if len(seeds) != idx.size:
                raise ValueError(f"{type(self).__name__}.reset: {len(seeds)} seeds for {idx.size} streams")
            for i, k in zip(idx, seeds, strict=True):
                self._rngs[i] = np.random.default_rng(k)

    def update(self, q: np.ndarray | None, u: np.ndarray | None, measurement: np.ndarray | None = None,
               stream_ids: Any = None) -> WrenchEstimate:
        """One raw base-frame reading per stream (``measurement`` (S, 6); None or non-finite rows = missing);
        ``stream_ids``: only these streams consume their row (see :class:`WrenchSource`)."""
        s = self.n_streams
        meas, ok = _rows(measurement, s, 6, "measurement", f"{type(self).__name__}.update")
        sel = stream_mask(stream_ids, s, f"{type(self).__name__}.update")
        idx = np.flatnonzero(sel)
        win = self._offset
        _, completing, _ = win.step(meas, ok, sel)
        ok_sel = ok & sel
        held = np.where(ok[:, None], meas, self._last)
        self._last[ok_sel] = meas[ok_sel]
        pos = self._pos[idx]
        self._buffer[idx, pos] = held[idx]
        self._buffer_ok[idx, pos] = ok[idx]
        out_pos = (pos - self.delay_samples) % (self.delay_samples + 1)
        self._pos[idx] = (pos + 1) % (self.delay_samples + 1)
        delayed = self._buffer[idx, out_pos]
        delayed_ok = self._buffer_ok[idx, out_pos]
        ticks = win.ticks[idx]  # sample index of this reading since the stream started
        win.advance(completing, sel)
        value = delayed - win.mean()[idx]
        if self.noise_std.any():
            value = value + np.stack([self._rngs[i].normal(0.0, 1.0, 6) for i in idx]) * self.noise_std
        warm = win.final[idx] & (ticks >= self.delay_samples) & win.started[idx]
        self._mean[idx] = np.where(warm[:, None], value, 0.0)[:, None, :]
        self._std[idx] = np.where(warm[:, None, None], self.noise_std, PRIOR_STD)
        self._valid[idx] = warm & delayed_ok
        self._warm[idx] = warm
        return WrenchEstimate(self._mean.copy(), self._std.copy(), self._valid.copy(), self._warm.copy())


class DelayedSensorSource(SensorSource):
    """:class:`SensorSource` delayed by ``delay_s`` = 0.1 s (the sensor latency the paper's FDN compensates)."""

    def __init__(self, n_streams: int = 1, horizons_s: Sequence[float] = (0.1,), static_s: float = 3.0,
                 delay_s: float = 0.1, noise_std: float | Sequence[float] = 0.0, seed: int | None = None,
                 fs_hz: float = 100.0) -> None:
        super().__init__(n_streams, horizons_s, static_s, delay_s, noise_std, seed, fs_hz)


class NoneSource:
    """No wrench information: ``valid`` and ``warm`` False, mean 0, std ``prior_std`` (default :data:`PRIOR_STD`)."""

    privileged = False

    def __init__(self, n_streams: int = 1, horizons_s: Sequence[float] = (0.1,),
                 prior_std: Sequence[float] | None = None, static_s: float | None = None) -> None:
        del static_s  # accepted (and unused) so every built-in source takes the same constructor keywords
        self.n_streams = _check_streams(n_streams, "NoneSource")
        self.horizons_s = _check_horizons(horizons_s, "NoneSource")
        self.prior_std = PRIOR_STD.copy() if prior_std is None else np.broadcast_to(
            np.asarray(prior_std, dtype=np.float64), (6,)).copy()

    def reset(self, stream_ids: Any = None, **kwargs: Any) -> None:
        """Nothing to forget (the stream ids are checked)."""
        stream_mask(stream_ids, self.n_streams, "NoneSource.reset")

    def update(self, q: Any = None, u: Any = None, measurement: Any = None, stream_ids: Any = None
               ) -> WrenchEstimate:
        stream_mask(stream_ids, self.n_streams, "NoneSource.update")
        s, h = self.n_streams, len(self.horizons_s)
        flags = np.zeros(s, dtype=bool)
        return WrenchEstimate(np.zeros((s, h, 6)), np.broadcast_to(self.prior_std, (s, h, 6)).copy(), flags,
                              flags.copy())


# ----------------------------------------------------------------------------------------------------------------
# guard
# ----------------------------------------------------------------------------------------------------------------


class GuardedSource:
    """Wraps any :class:`WrenchSource` so that its failures never reach the caller as NaN or an exception.

    If ``update`` raises, or returns arrays of the wrong shape, or non-finite values in a stream, that stream (all
    streams for an exception) gets ``valid`` False and a finite fallback: its last good mean with the std
    multiplied by ``std_inflation``, or mean 0 with ``prior_std`` before it had a good value. A ``RuntimeWarning``
    names the first failure; ``n_failures`` counts failed calls and ``last_error`` describes the last one.

    Args:
        source: the wrapped source.
        std_inflation: factor on the held std [3.0].
        prior_std: (6,) std before any good value [:data:`PRIOR_STD`].
    """

    def __init__(self, source: Any, std_inflation: float = 3.0, prior_std: Sequence[float] | None = None) -> None:
        if isinstance(source, GuardedSource):
            source = source.source
        self.source = source
        self.n_streams = int(source.n_streams)
        self.horizons_s = tuple(float(h) for h in source.horizons_s)
        self.privileged = bool(getattr(source, "privileged", False))
        self.std_inflation = float(std_inflation)
        self.prior_std = PRIOR_STD.copy() if prior_std is None else np.broadcast_to(
            np.asarray(prior_std, dtype=np.float64), (6,)).copy()
        s, h = self.n_streams, len(self.horizons_s)
        self._good_mean = np.zeros((s, h, 6))
        self._good_std = np.broadcast_to(self.prior_std, (s, h, 6)).copy()
        self._has_good = np.zeros(s, dtype=bool)
        self._out_mean, self._out_std = np.zeros((s, h, 6)), self._good_std.copy()  # last returned estimate
        self._out_valid, self._out_warm = np.zeros(s, dtype=bool), np.zeros(s, dtype=bool)
        self._inner_masks = supports_stream_ids(source)
        self.n_failures = 0
        self.last_error: str | None = None
        self._warned = False

    def _fail(self, message: str) -> None:
        self.n_failures += 1
        self.last_error = message
        if not self._warned:
            warnings.warn(f"wrench source {type(self.source).__name__} failed ({message}); its streams are flagged "
                          "invalid and use a fallback (further failures are counted in n_failures)", RuntimeWarning,
                          stacklevel=3)
            self._warned = True

    def reset(self, stream_ids: Any = None, **kwargs: Any) -> None:
        mask = stream_mask(stream_ids, self.n_streams, "GuardedSource.reset")
        self._good_mean[mask] = 0.0
        self._good_std[mask] = self.prior_std
        self._has_good[mask] = False
        self._out_mean[mask], self._out_std[mask] = 0.0, self.prior_std
        self._out_valid[mask], self._out_warm[mask] = False, False
        accepted = {k: v for k, v in kwargs.items() if _accepts(self.source.reset, k)}
        try:
            self.source.reset(stream_ids, **accepted)
        except Exception as exc:  # noqa: BLE001 - the guard's purpose
            self._fail(f"reset raised {type(exc).__name__}: {exc}")

    def _fallback(self, bad: np.ndarray, mean: np.ndarray, std: np.ndarray) -> None:
        held = bad & self._has_good
        mean[bad] = 0.0
        std[bad] = self.prior_std
        mean[held] = self._good_mean[held]
        std[held] = self._good_std[held] * self.std_inflation

    def update(self, q: np.ndarray, u: np.ndarray, measurement: np.ndarray | None = None,
               stream_ids: Any = None) -> WrenchEstimate:
        """The wrapped source's estimate, made safe (see the class docstring).

        ``stream_ids`` (None = all) is passed on when the source supports it (:func:`supports_stream_ids`);
        otherwise the selected streams are not fed and get the cold fallback (valid False), the others repeat
        their last estimate.
        """
        s, h = self.n_streams, len(self.horizons_s)
        sel = stream_mask(stream_ids, s, "GuardedSource.update")
        part = not sel.all()
        if part and not self._inner_masks:
            mean, std = self._out_mean.copy(), self._out_std.copy()
            mean[sel], std[sel] = 0.0, self.prior_std
            valid, warm = self._out_valid & ~sel, self._out_warm & ~sel
            return self._remember(WrenchEstimate(mean, std, valid, warm))
        try:
            est = self.source.update(q, u, measurement, stream_ids=stream_ids) if part else \
                self.source.update(q, u, measurement)
            mean = np.array(est.mean, dtype=np.float64)
            std = np.array(est.std, dtype=np.float64)
            valid = np.array(est.valid, dtype=bool).reshape(-1)
            warm = np.array(est.warm, dtype=bool).reshape(-1)
            if mean.shape != (s, h, 6) or std.shape != (s, h, 6) or valid.shape != (s,) or warm.shape != (s,):
                raise ValueError(f"returned mean {mean.shape}, std {std.shape}, valid {valid.shape}, warm "
                                 f"{warm.shape}; expected ({s}, {h}, 6), ({s}, {h}, 6), ({s},), ({s},)")
        except Exception as exc:  # noqa: BLE001 - the guard's purpose
            self._fail(f"update raised {type(exc).__name__}: {exc}")
            mean, std = self._out_mean.copy(), self._out_std.copy()
            self._fallback(sel, mean, std)
            return self._remember(WrenchEstimate(mean, std, self._out_valid & ~sel, self._out_warm & ~sel))
        bad = ~(np.isfinite(mean).all(axis=(1, 2)) & np.isfinite(std).all(axis=(1, 2)) & (std >= 0).all(axis=(1, 2)))
        if bad.any():
            self._fail(f"non-finite or negative values in streams {np.flatnonzero(bad).tolist()}")
            self._fallback(bad, mean, std)
            valid = valid & ~bad
        good = valid & ~bad & sel
        self._good_mean[good] = mean[good]
        self._good_std[good] = std[good]
        self._has_good |= good
        return self._remember(WrenchEstimate(mean, std, valid, warm))

    def _remember(self, est: WrenchEstimate) -> WrenchEstimate:
        self._out_mean, self._out_std = est.mean.copy(), est.std.copy()
        self._out_valid, self._out_warm = est.valid.copy(), est.warm.copy()
        return est

    def __getattr__(self, name: str) -> Any:
        if name == "source":
            raise AttributeError(name)
        return getattr(self.source, name)


# ----------------------------------------------------------------------------------------------------------------
# registry
# ----------------------------------------------------------------------------------------------------------------

_REGISTRY: dict[str, Callable[..., Any]] = {
    "fdn": FDNSource,
    "sensor": SensorSource,
    "delayed": DelayedSensorSource,
    "none": NoneSource,
}


def register_source(name: str, factory: Callable[..., Any], overwrite: bool = False) -> None:
    """Make ``make_source(name, **kw)`` call ``factory(**kw)`` (which must return a :class:`WrenchSource`)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_source: name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise TypeError(f"register_source({name!r}): factory must be callable, got {type(factory).__name__}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"register_source: {name!r} is already registered (pass overwrite=True to replace it)")
    _REGISTRY[name] = factory


def source_names() -> list[str]:
    """The registered source names."""
    return sorted(_REGISTRY)


def make_source(name: str, **kwargs: Any) -> Any:
    """Build the source registered as ``name`` ("fdn" | "sensor" | "delayed" | "none" | ...) with ``kwargs``."""
    if name not in _REGISTRY:
        raise KeyError(f"unknown wrench source {name!r}; registered: {source_names()}")
    return _REGISTRY[name](**kwargs)
