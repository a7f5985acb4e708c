"""Kalman fusion of a learned wrench forecast (FDN) with the model-based observer, as a wrench source.

One :class:`filterpy.kalman.KalmanFilter` per stream over the state ``x = [w (6), ẇ (6), b (3)]`` (wrench in the
base frame, sensor convention, its rate, and the slowly varying bias of the model observer on fx, fz, my; N, Nm,
N/s, Nm/s), a constant-rate model with a random-walk bias

    ``w_{k+1} = w_k + dt ẇ_k``,  ``ẇ_{k+1} = ẇ_k + noise``,  ``b_{k+1} = b_k + noise``

(wrench/rate noise ``filterpy.common.Q_discrete_white_noise`` ⊗ ``diag(rate_noise²)``; bias noise ``bias_noise²
dt``). The state is the *low-frequency* wrench a force controller regulates: the cutting force's broadband
fluctuation (tens of N at 2–15 Hz) is not modelled, so the reported std is that of the smoothed wrench, smaller than
the instantaneous error against the raw force. The bias
state is what lets the filter coast on the observer: while the learned estimate is present the observer's error
(dominated by the unmeasured chamber-pressure level, see :mod:`policies.observer`) is learnt as ``b``; when the
learned estimate drops out, the observer corrected by ``b`` carries fx, fz, my.
Two measurements per tick, each used only when its source reports ``valid``:

* **primary** (FDN): the delay-compensated forecast at horizon ``h`` = ``primary.horizons_s[primary_horizon]``,
  a measurement of ``w(t + h) ≈ w + h ẇ`` → ``H = [I, h I, 0]`` (all 6 components; for a zero-order-hold source
  such as the sensor ``h`` is ``−delay_s`` instead, ``primary_lead_s``), with per-step covariance
  ``R_t = diag(max((inflation · σ_FDN,t)² − f², f²))`` from the FDN's own predicted std. The FDN's std covers its
  error against the *instantaneous* wrench, part of which is cutting fluctuation its smooth mean does not carry —
  and neither does the low-frequency state — so that part is not measurement noise about the state and is
  subtracted (``fluctuation_std`` f, 10 N / 2 Nm, also the floor: calibrated so that the mean NIS per dof is 1 —
  0.98 — on tuning episodes, seeds 100–102 of both sessions, not the closed-loop table's seeds 0–9; counting the
  fluctuation instead, ``max(σ, 25 N)``, gave 0.70, and subtracting the whole 25 N fluctuation level 1.76). A
  zero-order-hold primary (the sensor) carries the fluctuation in its reading: ``R_t = diag(max(inflation · σ,
  std_floor)²)``, ``std_floor`` 25 N / 5 Nm, the fluctuation level of the simulated normal force. ``std_inflation``
  (default 1.0: the shipped FDN's intervals are calibrated — 50 % / 90 % coverage 0.48 / 0.86 on the test episodes
  — so its std is used as it comes; raise it for an over-confident forecaster) scales both. All are reported with
  the NIS so they can be re-tuned. The
  FDN's in-loop error is also correlated in time (a slowly varying bias, see the closed-loop table's
  ``estimate_bias_N``), which this white-noise measurement model does not describe;
* **observer**: the model-based observer (:mod:`policies.observer`), which sees only fx, fz, my, lagged by
  ``observer_lag_s`` and biased → ``H = [I_obs, −lag I_obs, I]`` (3 rows), ``R = diag(observer_noise_std²)``.

filterpy 2.0.0 trap: ``KalmanFilter.update`` only reshapes ``z`` when ``H`` is None; here ``H`` and ``R`` change
every step, so ``z`` is always passed as a column vector ``(dim_z, 1)``.

Consistency: the normalised innovation squared ``NIS = yᵀ S⁻¹ y`` of every update is logged with its degrees of
freedom (the number of measurement rows used); :func:`nis_consistency` compares the time-averaged NIS with the
χ² 95 % interval (Bar-Shalom's test) and reports the fraction of steps within the per-step 95 % interval.

Degradation (no exception): a source that raises, returns non-finite values or reports ``valid`` False is skipped
for that tick; the filter predicts (coasts) on whatever remains — the observer when the FDN drops out — and its
covariance grows on the components nobody measures. The fused estimate is ``valid`` while a measurement was used
within the last ``max_coast_s`` seconds and the filter has been initialised; mean and std are always finite.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.stats
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from policies._protocol import WrenchEstimate, stream_mask

__all__ = ["FusionConfig", "FusedSource", "make_fused_source", "nis_consistency"]

OBSERVED = (0, 2, 4)  # fx, fz, my: what the J2–J4 observer measures


def _six(value: Any, name: str, positive: bool = True) -> np.ndarray:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (6,)).copy()
    except ValueError:
        raise ValueError(f"FusionConfig.{name} must be a scalar or 6 values, got {value!r}") from None
    if not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)):
        raise ValueError(f"FusionConfig.{name} must be finite{' and > 0' if positive else ''} (scalar or 6 values), "
                         f"got {value!r}")
    return arr


@dataclass(frozen=True)
class FusionConfig:
    """Settings of :class:`FusedSource` (SI units; per-component values in the order fx, fy, fz, mx, my, mz).

    Attributes:
        dt: filter period, s.
        rate_noise: std of the wrench-rate change per √s (process noise), N/s^1.5 | Nm/s^1.5.
        primary_horizon: index of the primary source's horizon used as the measurement.
        std_inflation: multiplier on the primary's predicted std (>= 1 for over-confident forecasts).
        std_floor: lower bound on the measurement std of a zero-order-hold (privileged, sensor) primary, N | Nm:
            its reading carries the cutting force's broadband fluctuation about the low-frequency state.
        fluctuation_std: for a forecaster primary, the part of its predicted std that is cutting fluctuation its
            smooth mean does not carry, N | Nm: its std covers the error against the *instantaneous* wrench, but
            the mean (like the filter state) carries none of that fluctuation, so the measurement variance about
            the state is ``max((inflation σ)² − fluctuation_std², fluctuation_std²)``. None: the sensor rule
            ``max(inflation σ, std_floor)²`` for forecasters too.
        observer_lag_s: effective delay of the observer estimate, s (measurement ``w(t − lag)``).
        primary_lead_s: time offset of the primary's measurement, s (None: its horizon for a forecaster, minus its
            ``delay_s`` for a zero-order-hold source — one with ``privileged`` True, i.e. the sensor).
        observer_noise_std: observer measurement noise std (fx, fz, my) about its bias, N | Nm (None: half the
            observer source's reported std).
        bias_state: which source's slowly varying bias on fx, fz, my the filter estimates: ``"observer"`` (the Δp
            observer, whose chamber-pressure-level guess drifts) or ``"primary"`` (the learned estimate — right when
            the observer reads the load pressure and is the unbiased one).
        bias_noise: random-walk std of that bias per √s (fx, fz, my), N/√s | Nm/√s.
        initial_bias_std: initial std of that bias (fx, fz, my), N | Nm (None: the observer's reported std, or for
            ``bias_state="primary"`` the prior).
        initial_rate_std: initial std of ẇ, N/s | Nm/s.
        prior_std: std reported before the filter is initialised, N | Nm.
        max_coast_s: the estimate stays ``valid`` this long without any measurement, s.
        output_horizons_s: horizons of the fused output (None = the primary's), s: mean ``w + h ẇ``.
    """

    dt: float = 0.01
    rate_noise: tuple[float, ...] | float = (300.0, 300.0, 300.0, 60.0, 60.0, 60.0)
    primary_horizon: int = 0
    std_inflation: float = 1.0
    std_floor: tuple[float, ...] | float = (25.0, 25.0, 25.0, 5.0, 5.0, 5.0)
    fluctuation_std: tuple[float, ...] | float | None = (10.0, 10.0, 10.0, 2.0, 2.0, 2.0)
    observer_lag_s: float = 0.04
    primary_lead_s: float | None = None
    observer_noise_std: tuple[float, float, float] | None = None
    bias_state: str = "observer"
    bias_noise: tuple[float, float, float] = (20.0, 20.0, 5.0)
    initial_bias_std: tuple[float, float, float] | None = None
    initial_rate_std: tuple[float, ...] | float = (500.0, 500.0, 500.0, 50.0, 50.0, 50.0)
    prior_std: tuple[float, ...] | float = (300.0, 300.0, 300.0, 50.0, 50.0, 50.0)
    max_coast_s: float = 1.0
    output_horizons_s: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("dt", "max_coast_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"FusionConfig.{name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.std_inflation) and self.std_inflation > 0):
            raise ValueError(f"FusionConfig.std_inflation must be finite and > 0, got {self.std_inflation!r}")
        if not (math.isfinite(self.observer_lag_s) and self.observer_lag_s >= 0):
            raise ValueError(f"FusionConfig.observer_lag_s must be finite and >= 0, got {self.observer_lag_s!r}")
        if int(self.primary_horizon) != self.primary_horizon or self.primary_horizon < 0:
            raise ValueError(f"FusionConfig.primary_horizon must be an index >= 0, got {self.primary_horizon!r}")
        for name in ("rate_noise", "std_floor", "initial_rate_std", "prior_std"):
            _six(getattr(self, name), name)
        if self.bias_state not in ("observer", "primary"):
            raise ValueError(f"FusionConfig.bias_state must be 'observer' or 'primary', got {self.bias_state!r}")
        if self.fluctuation_std is not None:
            _six(self.fluctuation_std, "fluctuation_std", positive=False)
            if np.any(np.asarray(self.fluctuation_std, dtype=float) < 0):
                raise ValueError(f"FusionConfig.fluctuation_std must be >= 0 (scalar or 6 values), "
                                 f"got {self.fluctuation_std!r}")
        for name in ("observer_noise_std", "bias_noise", "initial_bias_std"):
            v = getattr(self, name)
            if v is None:
                continue
            o = np.asarray(v, dtype=float)
            if o.shape != (3,) or not np.all(np.isfinite(o)) or np.any(o <= 0):
                raise ValueError(f"FusionConfig.{name} must be 3 finite values > 0, got {v!r}")
        if self.primary_lead_s is not None and not math.isfinite(self.primary_lead_s):
            raise ValueError(f"FusionConfig.primary_lead_s must be finite or None, got {self.primary_lead_s!r}")

    def as_dict(self) -> dict:
        """JSON-serialisable settings."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def nis_consistency(nis: np.ndarray, dof: np.ndarray, confidence: float = 0.95) -> dict[str, float]:
    """Consistency of logged NIS values against χ².

    Args:
        nis: (N,) normalised innovation squared of N updates.  dof: (N,) measurement dimension of each update.
        confidence: two-sided interval probability.

    Returns:
        ``n``, ``mean_nis``, ``mean_dof``, ``mean_nis_per_dof`` (≈ 1 when consistent), the interval
        ``lo``/``hi`` of the time-averaged NIS (``χ²(Σdof)/N`` quantiles — independent innovations assumed),
        ``consistent`` (1.0 if the mean lies inside, else 0.0) and ``frac_in_step_interval`` (share of updates
        whose NIS lies inside its own per-step χ²(dof) interval; ≈ ``confidence`` when consistent).
        NaN-filled when ``nis`` is empty.
    """
    nis = np.asarray(nis, dtype=np.float64).reshape(-1)
    dof = np.asarray(dof, dtype=np.float64).reshape(-1)
    if nis.shape != dof.shape:
        raise ValueError(f"nis_consistency: nis {nis.shape} and dof {dof.shape} must have the same shape")
    keep = np.isfinite(nis) & (dof > 0)
    nis, dof = nis[keep], dof[keep]
    out = dict.fromkeys(("n", "mean_nis", "mean_dof", "mean_nis_per_dof", "lo", "hi", "consistent",
                         "frac_in_step_interval"), float("nan"))
    if nis.size == 0:
        out["n"] = 0.0
        return out
    a = 0.5 * (1.0 - confidence)
    n = nis.size
    total = dof.sum()
    lo = scipy.stats.chi2.ppf(a, total) / n
    hi = scipy.stats.chi2.ppf(1.0 - a, total) / n
    mean = float(nis.mean())
    step_lo = scipy.stats.chi2.ppf(a, dof)
    step_hi = scipy.stats.chi2.ppf(1.0 - a, dof)
    out.update(n=float(n), mean_nis=mean, mean_dof=float(dof.mean()), mean_nis_per_dof=float((nis / dof).mean()),
               lo=float(lo), hi=float(hi), consistent=float(lo <= mean <= hi),
               frac_in_step_interval=float(np.mean((nis >= step_lo) & (nis <= step_hi))))
    return out


def _call_source(source: Any, q, u, measurement) -> WrenchEstimate | None:
    """``source.update`` guarded: None when it raises or returns non-finite / ill-shaped values."""
    if source is None:
        return None
    try:
        est = source.update(q, u, measurement)
        mean = np.asarray(est.mean, dtype=np.float64)
        std = np.asarray(est.std, dtype=np.float64)
        if mean.ndim != 3 or mean.shape[-1] != 6 or std.shape != mean.shape:
            return None
        return est
    except Exception:  # noqa: BLE001 - any failure of an inner estimator degrades to "no measurement"
        return None


@dataclass
class FusedSource:
    """FDN (primary) + model observer Kalman fusion as a wrench source (``make_source("fused")``).

    Args:
        primary: the learned source (e.g. ``FDNSource``) or None (observer only).
        observer: the model observer source (``ObserverSource``) or None.
        n_streams: number of streams S (must match the inner sources).
        config: :class:`FusionConfig` or a dict of its fields.

    Attributes:
        nis_log: list of (stream, NIS, dof) of every update (for :meth:`consistency`).
    """

    primary: Any = None
    observer: Any = None
    n_streams: int = 1
    config: FusionConfig | dict | None = None
    nis_log: list = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        if self.primary is None and self.observer is None:
            raise ValueError("FusedSource: need at least one of primary and observer")
        for name in ("primary", "observer"):
            src = getattr(self, name)
            if src is not None and int(getattr(src, "n_streams", self.n_streams)) != self.n_streams:
                raise ValueError(f"FusedSource: {name}.n_streams = {src.n_streams} but n_streams = {self.n_streams}")
        cfg = self.config if isinstance(self.config, FusionConfig) else FusionConfig(**(self.config or {}))
        self.config = cfg
        self._primary_holds = bool(getattr(self.primary, "privileged", False))
        if self.primary is not None:
            hs = tuple(self.primary.horizons_s)
            if cfg.primary_horizon >= len(hs):
                raise ValueError(f"FusionConfig.primary_horizon {cfg.primary_horizon} out of range for the primary's "
                                 f"{len(hs)} horizons {hs}")
            if cfg.primary_lead_s is not None:
                self.primary_lead_s = float(cfg.primary_lead_s)
            elif self._primary_holds:  # a sensor: zero-order hold of w(t − delay)
                self.primary_lead_s = -float(getattr(self.primary, "delay_s", 0.0))
            else:
                self.primary_lead_s = float(hs[cfg.primary_horizon])
        else:
            self.primary_lead_s = 0.0
        base = tuple(self.primary.horizons_s) if self.primary is not None else tuple(self.observer.horizons_s)
        self.horizons_s = tuple(cfg.output_horizons_s) if cfg.output_horizons_s is not None else base
        dt = cfg.dt
        self._rate_var = _six(cfg.rate_noise, "rate_noise") ** 2
        q2 = Q_discrete_white_noise(dim=2, dt=dt, var=1.0)  # [[dt⁴/4, dt³/2], [dt³/2, dt²]]
        self._Q = np.zeros((15, 15))
        self._Q[:12, :12] = np.kron(q2, np.diag(self._rate_var))
        self._Q[12:, 12:] = np.diag(np.asarray(cfg.bias_noise, dtype=np.float64) ** 2 * dt)
        self._F = np.eye(15)
        self._F[:6, 6:12] = dt * np.eye(6)
        self._floor = _six(cfg.std_floor, "std_floor")
        self._fluct_var = (None if cfg.fluctuation_std is None
                           else _six(cfg.fluctuation_std, "fluctuation_std", positive=False) ** 2)
        self._prior = _six(cfg.prior_std, "prior_std")
        self._rate0 = _six(cfg.initial_rate_std, "initial_rate_std")
        lead = self.primary_lead_s
        sel = np.zeros((3, 6))
        sel[np.arange(3), OBSERVED] = 1.0
        on_primary = cfg.bias_state == "primary"
        self._H_primary = np.hstack([np.eye(6), lead * np.eye(6), sel.T if on_primary else np.zeros((6, 3))])
        self._H_obs = np.hstack([sel, -cfg.observer_lag_s * sel, np.zeros((3, 3)) if on_primary else np.eye(3)])
        obs_std = (np.asarray(self.observer.config.std, dtype=np.float64)[list(OBSERVED)]
                   if self.observer is not None and hasattr(self.observer, "config")
                   else self._prior[list(OBSERVED)])
        self._obs_noise = (0.5 * obs_std if cfg.observer_noise_std is None
                           else np.asarray(cfg.observer_noise_std, dtype=np.float64))
        if cfg.initial_bias_std is not None:
            self._bias0 = np.asarray(cfg.initial_bias_std, dtype=np.float64)
        else:
            self._bias0 = self._prior[list(OBSERVED)] if on_primary else obs_std
        self._max_coast = max(int(round(cfg.max_coast_s / dt)), 1)
        self.filters = [self._new_filter() for _ in range(self.n_streams)]
        self._init = np.zeros(self.n_streams, dtype=bool)
        self._since = np.full(self.n_streams, 10**9, dtype=np.int64)
        self.last_used = np.zeros((self.n_streams, 2), dtype=bool)  # (primary, observer) used this tick
        self.last_nis = np.full(self.n_streams, np.nan)

    def _new_filter(self) -> KalmanFilter:
        kf = KalmanFilter(dim_x=15, dim_z=9)
        kf.F = self._F.copy()
        kf.Q = self._Q.copy()
        kf.P = np.diag(np.concatenate([self._prior, self._rate0, self._bias0]) ** 2)
        return kf

    # --------------------------------------------------------------------------------------------
    def reset(self, stream_ids: Any = None, **kwargs: Any) -> None:
        """Reset the selected streams (None = all; indices or (S,) mask) and the inner sources' streams."""
        mask = stream_mask(stream_ids, self.n_streams)
        for src in (self.primary, self.observer):
            if src is not None:
                src.reset(mask, **kwargs)
        for i in np.flatnonzero(mask):
            self.filters[i] = self._new_filter()
        self._init[mask] = False
        self._since[mask] = 10**9

    def consistency(self, stream: int | None = None, confidence: float = 0.95) -> dict[str, float]:
        """:func:`nis_consistency` of the logged updates (of one stream, or all)."""
        rows = [r for r in self.nis_log if stream is None or r[0] == stream]
        if not rows:
            return nis_consistency(np.zeros(0), np.zeros(0), confidence)
        arr = np.asarray(rows, dtype=np.float64)
        return nis_consistency(arr[:, 1], arr[:, 2], confidence)

    # --------------------------------------------------------------------------------------------
    def _measurements(self, i: int, prim: WrenchEstimate | None, obs: WrenchEstimate | None):
        zs, hs, rs = [], [], []
        used = [False, False]
        if prim is not None and bool(np.asarray(prim.valid)[i]):
            m = np.asarray(prim.mean, dtype=np.float64)[i, self.config.primary_horizon]
            s = np.asarray(prim.std, dtype=np.float64)[i, self.config.primary_horizon]
            if np.all(np.isfinite(m)) and np.all(np.isfinite(s)):
                zs.append(m)
                hs.append(self._H_primary)
                s = self.config.std_inflation * s
                if self._fluct_var is None or self._primary_holds:
                    rs.append(np.maximum(s, self._floor) ** 2)
                else:
                    rs.append(np.maximum(s * s - self._fluct_var, self._fluct_var))
                used[0] = True
        if obs is not None and bool(np.asarray(obs.valid)[i]):
            m = np.asarray(obs.mean, dtype=np.float64)[i, 0, list(OBSERVED)]
            s = self._obs_noise
            if np.all(np.isfinite(m)) and np.all(np.isfinite(s)) and np.all(s > 0):
                zs.append(m)
                hs.append(self._H_obs)
                rs.append(s**2)
                used[1] = True
        if not zs:
            return None, None, None, used
        return np.concatenate(zs), np.vstack(hs), np.diag(np.concatenate(rs)), used

    def update(self, q: np.ndarray, u: np.ndarray, measurement: np.ndarray | None = None) -> WrenchEstimate:
        """Advance every stream one tick: update the inner sources, predict, fuse what is valid.

        Args:
            q: (S, n) joint positions, rad.  u: (S, n) actuation (Δp), Pa.
            measurement: passed to the inner sources (privileged ones use it).

        Returns:
            :class:`WrenchEstimate` (S, H, 6) over ``horizons_s``: mean ``w + h ẇ``, std from the covariance.
        """
        prim = _call_source(self.primary, q, u, measurement)
        obs = _call_source(self.observer, q, u, measurement)
        s_n, hs = self.n_streams, np.asarray(self.horizons_s, dtype=np.float64)
        mean = np.zeros((s_n, len(hs), 6))
        std = np.zeros((s_n, len(hs), 6))
        warm = np.zeros(s_n, dtype=bool)
        for src in (prim, obs):
            if src is not None:
                warm |= np.asarray(src.warm, dtype=bool)
        for i in range(s_n):
            kf = self.filters[i]
            z, H, R, used = self._measurements(i, prim, obs)
            self.last_used[i] = used
            self.last_nis[i] = np.nan
            if self._init[i]:
                kf.predict()
                self._since[i] += 1
            if z is not None:
                if not self._init[i]:
                    self._initialise(kf, z, H, R)
                    self._init[i] = True
                else:
                    kf.update(z.reshape(-1, 1), R=R, H=H)  # column vector: filterpy 2.0.0 trap
                    y = kf.y.reshape(-1)
                    nis = float(y @ kf.SI @ y)
                    self.last_nis[i] = nis
                    self.nis_log.append((i, nis, len(y)))
                self._since[i] = 0
            if not np.all(np.isfinite(kf.x)) or not np.all(np.isfinite(kf.P)):
                self.filters[i] = self._new_filter()  # numerical failure: restart this stream
                self._init[i] = False
            x = self.filters[i].x.reshape(-1)
            P = self.filters[i].P
            if self._init[i]:
                for k, h in enumerate(hs):
                    mean[i, k] = x[:6] + h * x[6:12]
                    var = np.diag(P)[:6] + 2.0 * h * np.diag(P[:6, 6:12]) + h * h * np.diag(P)[6:12]
                    std[i, k] = np.sqrt(np.maximum(var, 0.0))
            else:
                std[i] = self._prior
        valid = self._init & (self._since <= self._max_coast)
        return WrenchEstimate(mean, std, valid, warm & self._init)

    def _initialise(self, kf: KalmanFilter, z: np.ndarray, H: np.ndarray, R: np.ndarray) -> None:
        """Start the state from the first measurements (weighted least squares on the wrench, zero rate)."""
        Hw = H[:, :6]
        Ri = np.diag(1.0 / np.diag(R))
        info = Hw.T @ Ri @ Hw + np.diag(1.0 / self._prior**2)
        cov = np.linalg.inv(info)
        w = cov @ (Hw.T @ Ri @ z)
        kf.x = np.concatenate([w, np.zeros(9)]).reshape(-1, 1)
        P = np.diag(np.concatenate([np.zeros(6), self._rate0, self._bias0]) ** 2)
        P[:6, :6] = cov
        kf.P = P


def make_fused_source(
    n_streams: int = 1,
    horizons_s: Sequence[float] = (0.1,),
    static_s: float = 3.0,
    primary: str | Any = "fdn",
    primary_kwargs: dict[str, Any] | None = None,
    observer: bool = True,
    observer_kwargs: dict[str, Any] | None = None,
    config: FusionConfig | dict | None = None,
    **kwargs: Any,
) -> FusedSource:
    """The ``"fused"`` source: ``primary`` (a registered source name, default ``"fdn"``, or a source object) + the
    model observer, fused by :class:`FusedSource`.

    Args:
        n_streams, horizons_s, static_s: passed to both inner sources (static_s: their offset / tare window, s).
        primary_kwargs: extra keywords of the primary (e.g. ``forecaster="default"`` or a checkpoint path).
        observer: include the model observer.  observer_kwargs: extra keywords of :class:`ObserverSource`.
        config: :class:`FusionConfig` or dict.  **kwargs: further primary keywords (e.g. ``forecaster``).
    """
    from estimator.sources import make_source
    from policies.observer import ObserverSource

    pk = {**dict(primary_kwargs or {}), **kwargs}
    if isinstance(primary, str):
        primary = make_source(primary, n_streams=n_streams, horizons_s=tuple(horizons_s), static_s=static_s, **pk)
    obs = None
    if observer:
        obs = ObserverSource(n_streams=n_streams, horizons_s=tuple(horizons_s), static_s=static_s,
                             **dict(observer_kwargs or {}))
    return FusedSource(primary=primary, observer=obs, n_streams=n_streams, config=config)
