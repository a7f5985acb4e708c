"""Real-time streaming wrench estimation for one or a batch of streams (e.g. vectorised envs).

:class:`StreamingEstimator` consumes one raw sample ``(q, u)`` per stream per control tick and returns
the delay-compensated wrench estimate: the forecast for time ``t + t_delay`` made from the last L
samples (paper §IV-C). Input features are computed causally by
:class:`estimator.signal.CausalInputFilter` — the very class that :func:`estimator.signal.prepare_episode`
runs in block mode offline — so a replayed episode gives the offline features and forecasts.

Robustness contract (never emits NaN):

- before a stream has L feature rows (``warm`` False) it returns the training mean and std of the
  wrench (the constant predictor);
- a NaN/Inf or missing sample is replaced by the stream's last valid sample (held), the sample is
  flagged (``valid`` False), and while the history window holds any held sample (``degraded`` True)
  the std is multiplied by ``invalid_std_factor``;
- a non-finite forecast falls back to the constant predictor for that stream (``degraded`` True).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimator.forecaster import Forecaster
from estimator.signal import CausalInputFilter

__all__ = ["OnlineEstimate", "StreamingEstimator"]


@dataclass
class OnlineEstimate:
    """Result of one :meth:`StreamingEstimator.update` (S = number of streams).

    For one unbatched stream (``n_streams=1`` and ``q`` given as (n,)) every field is squeezed consistently:
    ``mean``/``std`` (6,) and the flags 0-d bool arrays (``bool(r.warm)``); otherwise mean/std are (S, 6) and the
    flags (S,).

    Attributes:
        mean: (S, 6) wrench estimate for t + horizon_s, N / Nm (base frame).
        std: (S, 6) predictive std, N / Nm.
        warm: (S,) the history holds L samples since the last reset (otherwise mean/std are the
            training mean/std).
        valid: (S,) this tick's input sample was present and finite.
        degraded: (S,) the history window contains held (invalid) samples, or the forecast was not finite;
            std is inflated.
        refreshed: (S,) a new forecast was computed this tick.
        horizon_s: the horizon t_delay in s.
    """

    mean: np.ndarray
    std: np.ndarray
    warm: np.ndarray
    valid: np.ndarray
    degraded: np.ndarray
    refreshed: np.ndarray
    horizon_s: float


class StreamingEstimator:
    """Per-sample, batched, causal FDN wrench estimator.

    Args:
        forecaster: a loaded :class:`~estimator.forecaster.Forecaster` (``estimator.load(path)``).
        n_streams: number of independent streams S.
        t_delay_s: horizon of the returned estimate in s (paper: 0.1 s = 10 samples); within 1..T samples.
        refresh_period: k, compute a new forecast every k samples per stream and index into the last
            forecast in between (horizon index ``t_delay/dt - 1 + age``); needs ``t_delay/dt + k - 1 <= T``.
        stagger: with k > 1, spread the refreshes of different streams over the k ticks (stream s is
            offset by ``s mod k``) so each tick runs about S/k forecasts instead of S every k-th tick.
        invalid_std_factor: std multiplier while the history window holds held (invalid) samples.
        u_offset: (n,) or (S, n) actuation offset subtracted from u before filtering, as offline
            (``estimator.signal.estimate_u_offset`` of a static phase); None = zeros.
    """

    def __init__(
        self,
        forecaster: Forecaster,
        n_streams: int = 1,
        t_delay_s: float = 0.1,
        refresh_period: int = 1,
        stagger: bool = False,
        invalid_std_factor: float = 3.0,
        u_offset: np.ndarray | None = None,
    ) -> None:
        if int(n_streams) != n_streams or n_streams < 1:
            raise ValueError(f"StreamingEstimator: n_streams must be a positive integer, got {n_streams!r}")
        if int(refresh_period) != refresh_period or refresh_period < 1:
            raise ValueError(f"StreamingEstimator: refresh_period must be a positive integer, got {refresh_period!r}")
        if not np.isfinite(invalid_std_factor) or invalid_std_factor < 1.0:
            raise ValueError(f"StreamingEstimator: invalid_std_factor must be >= 1, got {invalid_std_factor!r}")
        self.forecaster = forecaster
        self.n_streams = int(n_streams)
        self.seq_len = forecaster.seq_len
        self.pred_len = forecaster.pred_len
        self.n_joints = forecaster.n_inputs // 5
        self.horizon_index = forecaster.horizon_index(t_delay_s)
        self.t_delay_s = (self.horizon_index + 1) / forecaster.fs_hz
        if self.horizon_index + refresh_period > self.pred_len:
            raise ValueError(
                f"StreamingEstimator: t_delay {self.horizon_index + 1} samples + refresh_period {refresh_period} - 1"
                f" exceeds the horizon T={self.pred_len}"
            )
        self.refresh_period = int(refresh_period)
        self.invalid_std_factor = float(invalid_std_factor)
        s, n, L, T = self.n_streams, self.n_joints, self.seq_len, self.pred_len
        self.features = CausalInputFilter(s, n, forecaster.fs_hz, u_offset=u_offset)
        self._phase = (np.arange(s) % self.refresh_period) if stagger else np.zeros(s, dtype=np.int64)
        self._history = np.zeros((s, L, 5 * n))
        self._pos = np.zeros(s, dtype=np.int64)  # next ring position per stream
        self._last_valid = np.zeros(s, dtype=bool)
        self._fc_failed = np.zeros(s, dtype=bool)
        self._count = np.zeros(s, dtype=np.int64)
        self._started = np.zeros(s, dtype=bool)
        self._last_q = np.zeros((s, n))
        self._last_u = np.zeros((s, n))
        self._since_held = np.full(s, L, dtype=np.int64)
        self._has_forecast = np.zeros(s, dtype=bool)
        self._age = np.zeros(s, dtype=np.int64)
        self._fc_mean = np.zeros((s, T, 6))
        self._fc_std = np.zeros((s, T, 6))
        self._fallback_mean = np.asarray(forecaster.norm_stats.mean_o, dtype=np.float64)
        self._fallback_std = np.asarray(forecaster.norm_stats.std_o, dtype=np.float64)
        self.n_forecasts = 0

    # ------------------------------------------------------------------------------------------
    @property
    def warm(self) -> np.ndarray:
        """(S,) streams with L samples since their last reset."""
        return self._count >= self.seq_len

    @property
    def usable(self) -> np.ndarray:
        """(S,) the last :meth:`update` returned a forecast (warm and finite), not the constant predictor."""
        return getattr(self, "_last_use", np.zeros(self.n_streams, dtype=bool)).copy()

    def history(self) -> np.ndarray:
        """(S, L, 5n) the last L feature rows of every stream, oldest first (physical units)."""
        return self._ordered(np.arange(self.n_streams))

    def reset(self, stream_ids=None, u_offset: np.ndarray | None = None) -> None:
        """Forget the selected streams (indices or (S,) bool mask; default all), e.g. at an env reset.

        The next valid sample of a reset stream defines its q0; ``u_offset`` replaces its actuation offset.
        """
        mask = self.features.stream_mask(stream_ids)
        self.features.reset(mask, u_offset=u_offset)
        self._count[mask] = 0
        self._started[mask] = False
        self._last_q[mask] = 0.0
        self._last_u[mask] = 0.0
        self._since_held[mask] = self.seq_len
        self._has_forecast[mask] = False
        self._fc_failed[mask] = False
        self._last_valid[mask] = False
        self._age[mask] = 0

    # ------------------------------------------------------------------------------------------
    def _inputs(self, q, u) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        s, n = self.n_streams, self.n_joints
        single = False
        if q is None or u is None:
            return np.zeros((s, n)), np.zeros((s, n)), np.zeros(s, dtype=bool), s == 1
        q = np.asarray(q, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        if q.ndim == 1 and s == 1:
            q, u, single = q[None], u.reshape(1, -1), True
        if q.shape != (s, n) or u.shape != (s, n):
            raise ValueError(f"StreamingEstimator.update: q and u must be ({s}, {n}) (or ({n},) for one stream), "
                             f"got q {q.shape}, u {u.shape}")
        valid = np.isfinite(q).all(axis=1) & np.isfinite(u).all(axis=1)
        return q, u, valid, single

    def update(self, q: np.ndarray | None, u: np.ndarray | None, stream_ids=None) -> OnlineEstimate:
        """Consume one sample per stream and return the estimate for ``t + t_delay``.

        Args:
            q: (S, n) raw joint positions in rad (or (n,) for one stream); rows with NaN/Inf, or None for
                "no sample this tick" (all streams), are treated as missing.
            u: (S, n) actuation signal (Pa), same shape as ``q``.
            stream_ids: None (all streams) or indices / an (S,) bool mask: only these streams consume their row
                (e.g. the first sample of an env that was just reset); the others are unchanged and their rows of
                the result repeat their last estimate.
        """
        q, u, valid, single = self._inputs(q, u)
        sel = self.features.stream_mask(stream_ids)
        part = not sel.all()
        valid_sel = valid & sel
        held = sel & ~valid
        q_in = np.where(valid[:, None], q, self._last_q)
        u_in = np.where(valid[:, None], u, self._last_u)
        self._last_q[valid_sel] = q[valid_sel]
        self._last_u[valid_sel] = u[valid_sel]
        never = held & ~self._started
        feats = self.features.update(q_in, u_in, streams=sel if part else None)
        if never.any():  # nothing valid since the reset: keep these streams un-started
            self.features.reset(never)
        self._started |= valid_sel
        rows = np.arange(self.n_streams)
        self._history[rows[sel], self._pos[sel]] = feats[sel]
        self._pos[sel] = (self._pos[sel] + 1) % self.seq_len
        self._count[self._started & sel] += 1
        self._since_held = np.where(
            sel, np.where(held & self._started, 0, np.minimum(self._since_held + 1, self.seq_len)), self._since_held
        )
        self._age[sel] += 1

        warm = self.warm
        due = (self._count - self.seq_len + self._phase) % self.refresh_period == 0
        need = sel & warm & (~self._has_forecast | due)
        degraded = (self._since_held < self.seq_len) | self._fc_failed
        if need.any():
            idx = np.flatnonzero(need)
            fc = self.forecaster.forecast(self._ordered(idx))
            mean = np.asarray(fc.mean, dtype=np.float64)
            std = np.asarray(fc.std, dtype=np.float64)
            ok = np.isfinite(mean).all(axis=(1, 2)) & np.isfinite(std).all(axis=(1, 2))
            self._fc_mean[idx[ok]] = mean[ok]
            self._fc_std[idx[ok]] = std[ok]
            self._has_forecast[idx] = ok
            self._fc_failed[idx] = ~ok
            self._age[idx] = 0
            degraded[idx] = (self._since_held[idx] < self.seq_len) | ~ok
            self.n_forecasts += len(idx)
        use = warm & self._has_forecast
        h = np.minimum(self.horizon_index + self._age, self.pred_len - 1)
        out_mean = np.where(use[:, None], self._fc_mean[rows, h], self._fallback_mean)
        out_std = np.where(use[:, None], self._fc_std[rows, h], self._fallback_std)
        out_std = np.where(degraded[:, None], out_std * self.invalid_std_factor, out_std)
        self._last_valid = np.where(sel, valid, self._last_valid)
        valid = self._last_valid.copy()
        result = OnlineEstimate(out_mean, out_std, warm.copy(), valid, degraded, need, self.t_delay_s)
        self._last_use = use
        self._last_degraded = degraded
        if single:
            result = OnlineEstimate(out_mean[0], out_std[0], np.array(warm[0]), np.array(valid[0]),
                                    np.array(degraded[0]), np.array(need[0]), self.t_delay_s)
        return result

    def _ordered(self, idx: np.ndarray) -> np.ndarray:
        """(len(idx), L, 5n) the histories of streams ``idx``, oldest row first."""
        order = (self._pos[idx, None] + np.arange(self.seq_len)[None, :]) % self.seq_len
        return self._history[idx[:, None], order]

    def horizon_estimate(self, horizons_s) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std at several horizons from the state of the last :meth:`update` (same fallbacks and flags).

        Args:
            horizons_s: H horizons in s, each within 1..T samples; with ``refresh_period`` k each must satisfy
                ``h/dt + k - 1 <= T`` (checked).

        Returns:
            ``(mean, std)``, each (S, H, 6) float64, N / Nm: the forecast for ``t + horizons_s[h]`` (``t`` = the
            last sample), or the constant predictor for streams without a usable forecast; std inflated by
            ``invalid_std_factor`` for degraded streams.
        """
        key = tuple(np.atleast_1d(horizons_s).tolist())
        cache = self.__dict__.setdefault("_horizon_steps", {})
        steps = cache.get(key)
        if steps is None:
            steps = np.array([self.forecaster.horizon_index(h) for h in key], dtype=np.int64)
            if steps.size and steps.max() + self.refresh_period > self.pred_len:
                raise ValueError(f"StreamingEstimator.horizon_estimate: horizon {int(steps.max()) + 1} samples + "
                                 f"refresh_period {self.refresh_period} - 1 exceeds the horizon T={self.pred_len}")
            cache[key] = steps
        use = getattr(self, "_last_use", np.zeros(self.n_streams, dtype=bool))
        degraded = getattr(self, "_last_degraded", np.zeros(self.n_streams, dtype=bool))
        h = np.minimum(steps[None, :] + self._age[:, None], self.pred_len - 1)  # (S, H)
        rows = np.arange(self.n_streams)[:, None]
        mean = np.where(use[:, None, None], self._fc_mean[rows, h], self._fallback_mean)
        std = np.where(use[:, None, None], self._fc_std[rows, h], self._fallback_std)
        std = np.where(degraded[:, None, None], std * self.invalid_std_factor, std)
        return mean, std

    def rebase_u_offset(self, u_offset: np.ndarray, stream_ids=None) -> None:
        """Replace the actuation offset of the selected streams as if it had been used since their reset.

        The input filter state and the stored feature history are corrected exactly (see
        :meth:`estimator.signal.CausalInputFilter.rebase_u_offset`) and those streams' next :meth:`update`
        computes a fresh forecast, so an offset estimated from the first seconds of a stream (its static phase)
        gives the features and forecasts that the offline pipeline computes with that offset.

        Args:
            u_offset: (n,) or (S_sel, n) new offset (Pa).
            stream_ids: indices or (S,) bool mask; None = all.
        """
        mask = self.features.stream_mask(stream_ids)
        delta = self.features.rebase_u_offset(u_offset, mask)
        idx = np.flatnonzero(mask & (self._count > 0))
        if idx.size:
            L, n = self.seq_len, self.n_joints
            # sample index (since the reset) stored at each ring position; negative = not written since the reset
            back = (self._pos[idx, None] - 1 - np.arange(L)[None, :]) % L  # (S_sel, L) ring slot of the j-th newest
            k = self._count[idx, None] - 1 - np.arange(L)[None, :]  # its sample index since the reset
            step = self.features.u_step_response(int(k.max()) + 1)
            corr = np.where(k >= 0, step[np.maximum(k, 0)], 0.0)  # (S_sel, L)
            self._history[idx[:, None], back, 3 * n:4 * n] -= corr[:, :, None] * delta[idx][:, None, :]
        self._has_forecast[mask] = False
