"""Delay-compensated episode reconstruction and the paper's band-specific metrics (Sec. IV-C; digest §5).

Reconstruction under a delay ``t_d`` (in samples, e.g. 10 = 100 ms at 100 Hz). Every prediction is *made* at the
absolute sample index ``t`` of the last input sample of its window and is compared with the label at ``t + t_d``:

* sequence forecasters (``forecast_episode``): window ``j`` has its last input at ``t_j = first_index + j`` and
  forecasts ``label[t_j + 1 .. t_j + T]``; the horizon index ``t_d − 1`` is taken (``reconstruct_forecast``), so
  ``pred[j, t_d − 1]`` is compared with ``label[t_j + t_d]`` ("delay-compensated prediction"). With the authors'
  windows (``first_index = L − 1``, ``N_win = N − L − T + 1``) the compared label indices are
  ``L + t_d − 1 … N − T + t_d − 1``.
* point / sequence-to-point estimators (``point_episode``): the estimate of ``W[t_j]`` made at ``t_j`` is held for
  ``t_d`` samples (``reconstruct_point``) and compared with ``label[t_j + t_d]`` ("delayed zero-order hold");
  estimates with ``t_j + t_d > N − 1`` have no label and are dropped. With one estimate per sample from
  ``first_index = L − 1`` the compared indices are ``L + t_d − 1 … N − 1`` (at ``t_d < T`` that is ``T − t_d``
  more samples than the forecasters get; digest §7 item 13). ``EpisodePrediction.time_index`` records them.

Metrics (``evaluate_reconstructions``), every one pooled over all episodes as sums and counts:

* LF/HF split of the *reconstructed episode* with ``FPF_low`` at 1 Hz along the episode axis (axis 0);
* pRMSE: RMSE of the 1 Hz trends of the predictive mean and of the label;
* wRMSE: RMSE between windowed RMS (``w = 10``, valid mode) of the HF parts; for probabilistic predictions the
  predicted energy is ``E[x²] = μ_hf² + σ²``;
* CRPS: Gaussian closed form on the full-band mean and std; MAE for deterministic predictions;
* beyond the paper: PIT values ``Φ((y − μ)/σ)`` and empirical coverage of the central 50 % and 90 % intervals.

Channel groups: ``F`` = channels 0:3 [N], ``T`` = 3:6 [Nm], ``All`` = 0:6 (mixes units in physical scale). Given the
training statistics ``std_o`` every figure is also reported on the normalised scale (z-scored outputs; the mean
cancels in every metric, so normalised = per-channel physical / ``std_o``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import ndtr, ndtri

from estimator.signal import DEFAULT_FPF_ORDER, DEFAULT_TREND_CUTOFF_HZ, lowpass

__all__ = [
    "CHANNEL_GROUPS",
    "GROUP_UNITS",
    "windowed_rms",
    "crps_gaussian",
    "pit_gaussian",
    "reconstruct_forecast",
    "reconstruct_point",
    "EpisodePrediction",
    "forecast_episode",
    "point_episode",
    "MetricReport",
    "evaluate_reconstructions",
    "evaluate",
]

#: channel groups of the (…, 6) wrench used to pool the metrics
CHANNEL_GROUPS: dict[str, tuple[int, ...]] = {"F": (0, 1, 2), "T": (3, 4, 5), "All": (0, 1, 2, 3, 4, 5)}
#: physical unit of each group
GROUP_UNITS: dict[str, str] = {"F": "N", "T": "Nm", "All": "N|Nm"}
#: central interval levels whose empirical coverage is reported
COVERAGE_LEVELS: tuple[float, ...] = (0.5, 0.9)


# ----------------------------------------------------------------------------------------------------------------
# Elementwise building blocks
# ----------------------------------------------------------------------------------------------------------------


def _windowed_mean(x: np.ndarray, w: int, axis: int) -> np.ndarray:
    """Valid-mode moving average of length ``w`` along ``axis`` (explicit sum of shifted slices, no cumsum drift)."""
    n = x.shape[axis]
    n_out = n - w + 1
    if n_out < 1:
        shape = list(x.shape)
        shape[axis] = 0
        return np.zeros(shape)
    index = [slice(None)] * x.ndim
    index[axis] = slice(0, n_out)
    acc = np.array(x[tuple(index)], dtype=np.float64)
    for k in range(1, w):
        index[axis] = slice(k, k + n_out)
        acc += x[tuple(index)]
    return acc / w


def windowed_rms(x: np.ndarray, w: int = 10, axis: int = 0) -> np.ndarray:
    """Sliding-window RMS (paper Eq. 9), valid mode, stride 1: ``r_t = sqrt(mean(x[t : t + w]²))``.

    Args:
        x: array with time along ``axis``; w: window length in samples (10 = 0.1 s at 100 Hz).

    Returns:
        float64 array with ``N − w + 1`` samples along ``axis`` (zero samples if ``N < w``).
    """
    if int(w) != w or w < 1:
        raise ValueError(f"windowed_rms: w must be a positive integer, got {w!r}")
    arr = np.asarray(x, dtype=np.float64)
    axis = axis % arr.ndim
    return np.sqrt(_windowed_mean(arr * arr, int(w), axis))


def crps_gaussian(y: np.ndarray, mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Closed-form CRPS of a Gaussian ``N(mu, sigma²)`` at observation ``y`` (elementwise, broadcasting).

    ``CRPS = σ [z (2Φ(z) − 1) + 2φ(z) − 1/√π]`` with ``z = (y − μ)/σ``; where ``σ = 0`` it is ``|y − μ|`` (the
    deterministic limit, i.e. MAE). Same unit as ``y``.
    """
    y_arr, mu_arr, s_arr = np.broadcast_arrays(
        np.asarray(y, dtype=np.float64), np.asarray(mu, dtype=np.float64), np.asarray(sigma, dtype=np.float64)
    )
    if np.any(s_arr < 0):
        raise ValueError("crps_gaussian: sigma must be non-negative")
    err = y_arr - mu_arr
    positive = s_arr > 0
    safe_sigma = np.where(positive, s_arr, 1.0)
    z = err / safe_sigma
    pdf = np.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi)
    crps = safe_sigma * (z * (2.0 * ndtr(z) - 1.0) + 2.0 * pdf - 1.0 / np.sqrt(np.pi))
    return np.where(positive, crps, np.abs(err))


def pit_gaussian(y: np.ndarray, mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Probability integral transform ``Φ((y − μ)/σ)``; for ``σ = 0`` the step CDF (1 if ``y >= μ`` else 0)."""
    y_arr, mu_arr, s_arr = np.broadcast_arrays(
        np.asarray(y, dtype=np.float64), np.asarray(mu, dtype=np.float64), np.asarray(sigma, dtype=np.float64)
    )
    positive = s_arr > 0
    z = (y_arr - mu_arr) / np.where(positive, s_arr, 1.0)
    return np.where(positive, ndtr(z), (y_arr >= mu_arr).astype(np.float64))


# ----------------------------------------------------------------------------------------------------------------
# Reconstruction under a delay
# ----------------------------------------------------------------------------------------------------------------


def _check_delay(t_delay_steps: int, where: str) -> int:
    if int(t_delay_steps) != t_delay_steps or t_delay_steps < 0:
        raise ValueError(f"{where}: t_delay_steps must be a non-negative integer, got {t_delay_steps!r}")
    return int(t_delay_steps)


def reconstruct_forecast(pred: np.ndarray, t_delay_steps: int) -> np.ndarray:
    """Delay-compensated series from windowed forecasts: horizon index ``t_d − 1`` of every window.

    Args:
        pred: (N_win, T, C) forecasts; ``pred[j, h − 1]`` is the forecast ``h`` steps after window j's last input.
        t_delay_steps: ``t_d`` in samples, ``1 <= t_d <= T``.

    Returns:
        (N_win, C) array ``pred[:, t_d − 1]``; entry j estimates the label at ``t_j + t_d``.
    """
    arr = np.asarray(pred)
    t_d = _check_delay(t_delay_steps, "reconstruct_forecast")
    if arr.ndim != 3:
        raise ValueError(f"reconstruct_forecast: pred must have shape (N_win, T, C), got {arr.shape}")
    if not 1 <= t_d <= arr.shape[1]:
        raise ValueError(f"reconstruct_forecast: t_delay_steps must lie in [1, T={arr.shape[1]}], got {t_d}")
    return arr[:, t_d - 1]


def reconstruct_point(pred: np.ndarray, t_delay_steps: int) -> np.ndarray:
    """Delayed zero-order hold of point estimates: ``pred[:N_win − t_d]`` (the authors' ``pred[:-t_d]``).

    Args:
        pred: (N_win, C) estimates, one per consecutive sample; ``pred[j]`` estimates the label at ``t_j``.
        t_delay_steps: ``t_d`` >= 0 in samples.

    Returns:
        (N_win − t_d, C) array; entry j is compared with the label at ``t_j + t_d`` (the authors' ``label[t_d:]``).
    """
    arr = np.asarray(pred)
    t_d = _check_delay(t_delay_steps, "reconstruct_point")
    if arr.ndim != 2:
        raise ValueError(f"reconstruct_point: pred must have shape (N_win, C), got {arr.shape}")
    if t_d >= arr.shape[0]:
        raise ValueError(f"reconstruct_point: t_delay_steps={t_d} leaves no samples of N_win={arr.shape[0]}")
    return arr[: arr.shape[0] - t_d]


@dataclass(frozen=True)
class EpisodePrediction:
    """Time-aligned label and prediction of one reconstructed episode.

    Attributes:
        label: (M, C) ground truth, or (M, H, C) for "all horizon steps" scoring; axis 0 is the episode time axis.
        mean: predictive mean, same shape as ``label`` (FDN: trend + residual mean).
        std: predictive std, same shape, or None for deterministic predictions.
        name: episode name (for messages).
        time_index: (M,) absolute sample index of the label at each row (documentation / alignment), or None.
    """

    label: np.ndarray
    mean: np.ndarray
    std: np.ndarray | None = None
    name: str = ""
    time_index: np.ndarray | None = None

    def __post_init__(self) -> None:
        label = np.asarray(self.label, dtype=np.float64)
        mean = np.asarray(self.mean, dtype=np.float64)
        where = f"EpisodePrediction {self.name!r}" if self.name else "EpisodePrediction"
        if label.ndim not in (2, 3) or label.shape[0] < 1:
            raise ValueError(f"{where}: label must have shape (M, C) or (M, H, C) with M >= 1, got {label.shape}")
        if mean.shape != label.shape:
            raise ValueError(f"{where}: mean shape {mean.shape} != label shape {label.shape}")
        for field_name, value in (("label", label), ("mean", mean)):
            if not np.isfinite(value).all():
                raise ValueError(f"{where}: field {field_name!r} contains non-finite values")
        object.__setattr__(self, "label", label)
        object.__setattr__(self, "mean", mean)
        if self.std is not None:
            std = np.asarray(self.std, dtype=np.float64)
            if std.shape != label.shape:
                raise ValueError(f"{where}: std shape {std.shape} != label shape {label.shape}")
            if not np.isfinite(std).all() or np.any(std < 0):
                raise ValueError(f"{where}: field 'std' must be finite and non-negative")
            object.__setattr__(self, "std", std)
        if self.time_index is not None:
            idx = np.asarray(self.time_index, dtype=np.int64)
            if idx.shape != (label.shape[0],):
                raise ValueError(f"{where}: time_index must have shape ({label.shape[0]},), got {idx.shape}")
            object.__setattr__(self, "time_index", idx)

    @property
    def probabilistic(self) -> bool:
        """True when a predictive std is given."""
        return self.std is not None

    @property
    def n_channels(self) -> int:
        return int(self.label.shape[-1])


def _first_index(first_index: int, where: str) -> int:
    if int(first_index) != first_index or first_index < 0:
        raise ValueError(f"{where}: first_index must be a non-negative integer, got {first_index!r}")
    return int(first_index)


def forecast_episode(
    label: np.ndarray,
    mean: np.ndarray,
    std: np.ndarray | None = None,
    *,
    t_delay_steps: int,
    first_index: int,
    all_steps: bool = False,
    name: str = "",
) -> EpisodePrediction:
    """Align windowed forecasts of one episode with its label series (delay-compensated prediction).

    Args:
        label: (N, C) processed wrench of the whole episode.
        mean: (N_win, T, C) forecast means of consecutive windows (stride 1); std: same shape or None.
        t_delay_steps: ``t_d`` in samples (1..T).
        first_index: absolute index ``t_0`` of the last input sample of window 0 (``L − 1`` when the first window
            starts at sample 0). Window j forecasts ``label[t_0 + j + 1 .. t_0 + j + T]``.
        all_steps: False → score horizon index ``t_d − 1`` only (Tables 2–4); True → score all T horizon steps as an
            (N_win, T, C) reconstruction (the authors' ``stepwise=False``; ``t_delay_steps`` is then ignored).
        name: episode name.

    Returns:
        ``EpisodePrediction`` with ``time_index = t_0 + j + t_d`` (rows j = 0..N_win−1); for ``all_steps`` the
        label is ``label[t_0 + j + 1 + h]`` for h = 0..T−1 and ``time_index`` is that of horizon step 1.
    """
    where = f"forecast_episode {name!r}" if name else "forecast_episode"
    lab = np.asarray(label, dtype=np.float64)
    mu = np.asarray(mean, dtype=np.float64)
    t0 = _first_index(first_index, where)
    if lab.ndim != 2:
        raise ValueError(f"{where}: label must have shape (N, C), got {lab.shape}")
    if mu.ndim != 3 or mu.shape[2] != lab.shape[1]:
        raise ValueError(f"{where}: mean must have shape (N_win, T, {lab.shape[1]}), got {mu.shape}")
    if std is not None and np.shape(std) != mu.shape:
        raise ValueError(f"{where}: std shape {np.shape(std)} != mean shape {mu.shape}")
    n_win, horizon = mu.shape[:2]
    rows = t0 + np.arange(n_win)
    if all_steps:
        last = int(rows[-1]) + horizon
        if last > lab.shape[0] - 1:
            raise ValueError(f"{where}: last window needs label index {last} but the label has {lab.shape[0]} samples")
        label_windows = np.lib.stride_tricks.sliding_window_view(lab, horizon, axis=0)  # (N-T+1, C, T)
        aligned = np.moveaxis(label_windows[t0 + 1 : t0 + 1 + n_win], -1, 1)
        return EpisodePrediction(aligned, mu, None if std is None else np.asarray(std), name, rows + 1)
    t_d = _check_delay(t_delay_steps, where)
    pred = reconstruct_forecast(mu, t_d)
    sig = None if std is None else reconstruct_forecast(np.asarray(std), t_d)
    index = rows + t_d
    if int(index[-1]) > lab.shape[0] - 1:
        raise ValueError(
            f"{where}: window {n_win - 1} at t_d={t_d} needs label index {int(index[-1])} but the label has "
            f"{lab.shape[0]} samples"
        )
    return EpisodePrediction(lab[index], pred, sig, name, index)


def point_episode(
    label: np.ndarray,
    mean: np.ndarray,
    std: np.ndarray | None = None,
    *,
    t_delay_steps: int,
    first_index: int,
    name: str = "",
) -> EpisodePrediction:
    """Align point estimates of one episode with its label series (delayed zero-order hold).

    Args:
        label: (N, C) processed wrench of the whole episode.
        mean: (N_est, C) estimates made at consecutive samples; ``mean[j]`` estimates ``label[t_0 + j]``.
        std: same shape or None.
        t_delay_steps: ``t_d`` >= 0 in samples.
        first_index: absolute index ``t_0`` at which ``mean[0]`` was made (``L − 1`` for sequence-to-point models
            with history L whose first window starts at 0; 0 for point-to-point models on every sample).
        name: episode name.

    Returns:
        ``EpisodePrediction`` pairing ``mean[j]`` with ``label[t_0 + j + t_d]`` for every j with
        ``t_0 + j + t_d <= N − 1``; ``time_index`` holds those label indices.
    """
    where = f"point_episode {name!r}" if name else "point_episode"
    lab = np.asarray(label, dtype=np.float64)
    mu = np.asarray(mean, dtype=np.float64)
    t0 = _first_index(first_index, where)
    t_d = _check_delay(t_delay_steps, where)
    if lab.ndim != 2:
        raise ValueError(f"{where}: label must have shape (N, C), got {lab.shape}")
    if mu.ndim != 2 or mu.shape[1] != lab.shape[1]:
        raise ValueError(f"{where}: mean must have shape (N_est, {lab.shape[1]}), got {mu.shape}")
    if std is not None and np.shape(std) != mu.shape:
        raise ValueError(f"{where}: std shape {np.shape(std)} != mean shape {mu.shape}")
    if t0 + mu.shape[0] > lab.shape[0]:
        raise ValueError(f"{where}: {mu.shape[0]} estimates from index {t0} exceed the label length {lab.shape[0]}")
    n_keep = min(mu.shape[0], lab.shape[0] - t0 - t_d)
    if n_keep < 1:
        raise ValueError(f"{where}: no estimate has a label {t_d} samples later (N={lab.shape[0]}, t_0={t0})")
    # The authors' reconstruct_point(pred, t_d) == pred[:-t_d] is the same selection when the estimates reach N − 1.
    index = t0 + np.arange(n_keep) + t_d
    sig = None if std is None else np.asarray(std, dtype=np.float64)[:n_keep]
    return EpisodePrediction(lab[index], mu[:n_keep], sig, name, index)


# ----------------------------------------------------------------------------------------------------------------
# Pooled evaluation
# ----------------------------------------------------------------------------------------------------------------


def _group_value(sums: np.ndarray, counts: np.ndarray, group: tuple[int, ...], root: bool) -> float:
    total = float(counts[list(group)].sum())
    if total == 0:
        return float("nan")
    value = float(sums[list(group)].sum()) / total
    return float(np.sqrt(value)) if root else value


@dataclass
class MetricReport:
    """Pooled metrics of a set of reconstructed episodes.

    Every dict maps a channel group (``"F"``, ``"T"``, ``"All"``) to a float. ``*_norm`` are the same metrics on
    the normalised (z-scored) scale, None when no normalisation statistics were given. ``coverage`` maps the
    nominal level (0.5, 0.9) to a group dict; ``pit`` holds the PIT values (K, C) of all compared elements.
    Coverage and PIT are None for deterministic predictions.
    """

    wrmse: dict[str, float]
    prmse: dict[str, float]
    crps: dict[str, float]
    wrmse_norm: dict[str, float] | None = None
    prmse_norm: dict[str, float] | None = None
    crps_norm: dict[str, float] | None = None
    coverage: dict[float, dict[str, float]] | None = None
    pit: np.ndarray | None = None
    per_channel: dict[str, list[float]] = field(default_factory=dict)
    probabilistic: bool = False
    n_episodes: int = 0
    n_samples: int = 0
    n_windows_rms: int = 0

    def pit_histogram(self, bins: int = 10) -> list[float] | None:
        """Fraction of PIT values in ``bins`` equal bins of [0, 1] (uniform for a calibrated model), or None."""
        if self.pit is None or self.pit.size == 0:
            return None
        counts, _ = np.histogram(self.pit, bins=bins, range=(0.0, 1.0))
        return (counts / counts.sum()).tolist()

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary (PIT as a 10-bin histogram)."""
        out: dict[str, Any] = {
            "wrmse": dict(self.wrmse),
            "prmse": dict(self.prmse),
            "crps": dict(self.crps),
            "probabilistic": self.probabilistic,
            "n_episodes": self.n_episodes,
            "n_samples": self.n_samples,
            "n_windows_rms": self.n_windows_rms,
            "per_channel": {k: list(v) for k, v in self.per_channel.items()},
        }
        for key in ("wrmse_norm", "prmse_norm", "crps_norm"):
            value = getattr(self, key)
            out[key] = dict(value) if value is not None else None
        out["coverage"] = (
            {f"{level:g}": dict(groups) for level, groups in self.coverage.items()} if self.coverage else None
        )
        out["pit_histogram"] = self.pit_histogram()
        return out

    def table(self, digits: int = 3) -> str:
        """Plain-text table: rows = metrics, columns = F [N], T [Nm], All (and their normalised counterparts)."""
        groups = list(CHANNEL_GROUPS)
        header = f"{'metric':<12}" + "".join(f"{g + ' [' + GROUP_UNITS[g] + ']':>14}" for g in groups)
        lines = [header, "-" * len(header)]

        def row(label: str, values: Mapping[str, float] | None) -> None:
            if values is not None:
                lines.append(f"{label:<12}" + "".join(f"{values[g]:>14.{digits}f}" for g in groups))

        row("wRMSE", self.wrmse)
        row("pRMSE", self.prmse)
        row("CRPS" if self.probabilistic else "CRPS (MAE)", self.crps)
        row("wRMSE norm", self.wrmse_norm)
        row("pRMSE norm", self.prmse_norm)
        row("CRPS norm", self.crps_norm)
        if self.coverage:
            for level, values in self.coverage.items():
                row(f"cover {level:.0%}", values)
        episodes = f"{self.n_episodes} episode{'' if self.n_episodes == 1 else 's'}"
        lines.append(f"({episodes}, {self.n_samples} samples per channel)")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


def _norm_std(norm: Any, n_channels: int) -> np.ndarray | None:
    if norm is None:
        return None
    if isinstance(norm, Mapping):
        if "std_o" not in norm:
            raise ValueError("evaluate_reconstructions: norm mapping must contain 'std_o' (and optionally 'mean_o')")
        std = norm["std_o"]
    elif isinstance(norm, Sequence) and len(norm) == 2:
        std = norm[1]
    else:
        raise TypeError("evaluate_reconstructions: norm must be a mapping with 'mean_o'/'std_o' or a (mean, std) pair")
    std_arr = np.asarray(std, dtype=np.float64).reshape(-1)
    if std_arr.shape != (n_channels,) or not np.all(np.isfinite(std_arr)) or np.any(std_arr <= 0):
        raise ValueError(f"evaluate_reconstructions: std_o must be {n_channels} positive finite values, got {std_arr}")
    return std_arr


def evaluate_reconstructions(
    predictions: Sequence[EpisodePrediction],
    norm: Mapping[str, Any] | Sequence[Any] | None = None,
    *,
    fs_hz: float = 100.0,
    trend_cutoff_hz: float = DEFAULT_TREND_CUTOFF_HZ,
    order: int = DEFAULT_FPF_ORDER,
    window: int = 10,
    keep_pit: bool = True,
) -> MetricReport:
    """Pooled wRMSE / pRMSE / CRPS (+ PIT and coverage) over reconstructed episodes.

    Per episode (arrays (M, C) or (M, H, C), time on axis 0): ``y_lf = lowpass(label, 1 Hz)``, ``y_hf = label −
    y_lf``, the same split for the predictive mean. Sums of squared errors and counts are accumulated per channel
    over all episodes and pooled per group (never averages of per-episode figures):

    * pRMSE = sqrt(Σ (μ_lf − y_lf)² / count);
    * wRMSE = sqrt(Σ (r(pred) − r(y_hf))² / count) with ``r(y_hf) = windowed_rms(y_hf, w)`` and
      ``r(pred) = sqrt(windowed mean of μ_hf² + σ²)`` (σ = 0 for deterministic predictions);
    * CRPS = Σ crps_gaussian(y, μ, σ) / count (= MAE when deterministic).

    Args:
        predictions: aligned episodes (all probabilistic or all deterministic, same channel count, 6 for groups).
        norm: training output statistics ``{"mean_o": (C,), "std_o": (C,)}`` (or ``(mean_o, std_o)``) for the
            normalised-scale figures; None skips them.
        fs_hz: sampling rate [Hz]; trend_cutoff_hz: LF/HF split [Hz]; order: FPF order; window: RMS window [samples].
        keep_pit: store the PIT values in the report.

    Returns:
        ``MetricReport``.
    """
    preds = list(predictions)
    if not preds:
        raise ValueError("evaluate_reconstructions: no predictions given")
    kinds = {p.probabilistic for p in preds}
    if len(kinds) != 1:
        raise ValueError("evaluate_reconstructions: mix of probabilistic and deterministic predictions")
    probabilistic = kinds.pop()
    n_ch = preds[0].n_channels
    if any(p.n_channels != n_ch for p in preds):
        raise ValueError("evaluate_reconstructions: episodes have different channel counts")
    groups = CHANNEL_GROUPS if n_ch == 6 else {"All": tuple(range(n_ch))}
    std_o = _norm_std(norm, n_ch)
    z_levels = {level: float(ndtri(0.5 + level / 2)) for level in COVERAGE_LEVELS}

    sse_lf = np.zeros(n_ch)
    sse_w = np.zeros(n_ch)
    abs_crps = np.zeros(n_ch)
    n_pt = np.zeros(n_ch)
    n_w = np.zeros(n_ch)
    inside = {level: np.zeros(n_ch) for level in COVERAGE_LEVELS}
    pits: list[np.ndarray] = []
    for p in preds:
        y, mu = p.label, p.mean
        y_lf = lowpass(y, trend_cutoff_hz, fs_hz, order=order, axis=0)
        mu_lf = lowpass(mu, trend_cutoff_hz, fs_hz, order=order, axis=0)
        y_hf, mu_hf = y - y_lf, mu - mu_lf
        reduce_axes = tuple(range(y.ndim - 1))
        sse_lf += ((mu_lf - y_lf) ** 2).sum(axis=reduce_axes)
        energy_pred = mu_hf * mu_hf if p.std is None else mu_hf * mu_hf + p.std * p.std
        r_label = windowed_rms(y_hf, window, axis=0)
        r_pred = np.sqrt(_windowed_mean(energy_pred, window, 0))
        sse_w += ((r_pred - r_label) ** 2).sum(axis=reduce_axes)
        n_w += r_label.size // n_ch
        n_pt += y.size // n_ch
        if p.std is None:
            abs_crps += np.abs(y - mu).sum(axis=reduce_axes)
        else:
            abs_crps += crps_gaussian(y, mu, p.std).sum(axis=reduce_axes)
            err = np.abs(y - mu)
            for level, z in z_levels.items():
                inside[level] += (err <= z * p.std).sum(axis=reduce_axes)
            if keep_pit:
                pits.append(pit_gaussian(y, mu, p.std).reshape(-1, n_ch))

    def pooled(scale: np.ndarray | None) -> tuple[dict[str, float], dict[str, float], dict[str, float]]:
        s2 = np.ones(n_ch) if scale is None else scale**2
        s1 = np.ones(n_ch) if scale is None else scale
        wr = {g: _group_value(sse_w / s2, n_w, idx, True) for g, idx in groups.items()}
        pr = {g: _group_value(sse_lf / s2, n_pt, idx, True) for g, idx in groups.items()}
        cr = {g: _group_value(abs_crps / s1, n_pt, idx, False) for g, idx in groups.items()}
        return wr, pr, cr

    wrmse, prmse, crps = pooled(None)
    report = MetricReport(
        wrmse=wrmse,
        prmse=prmse,
        crps=crps,
        probabilistic=probabilistic,
        n_episodes=len(preds),
        n_samples=int(n_pt[0]),
        n_windows_rms=int(n_w[0]),
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        report.per_channel = {
            "wrmse": np.sqrt(sse_w / n_w).tolist(),
            "prmse": np.sqrt(sse_lf / n_pt).tolist(),
            "crps": (abs_crps / n_pt).tolist(),
        }
    if std_o is not None:
        report.wrmse_norm, report.prmse_norm, report.crps_norm = pooled(std_o)
    if probabilistic:
        report.coverage = {
            level: {g: _group_value(inside[level], n_pt, idx, False) for g, idx in groups.items()}
            for level in COVERAGE_LEVELS
        }
        if keep_pit:
            report.pit = np.concatenate(pits, axis=0)
    return report


#: short alias (the brief's ``evaluate``)
evaluate = evaluate_reconstructions
