"""Evaluate a forecaster on test episodes: delay-compensated reconstruction and the paper's metrics.

For every test episode, windows with stride 1 (input rows ``[s, s+L)``, last input row
``t = s + L - 1``) are forecast; for each delay ``t_d`` the horizon index ``t_d - 1`` is kept, giving
the reconstructed series ``ŷ[t + t_d]`` (paper §IV-C, digest §5.2). The compared label indices are
``L + t_d - 1 … N - T + t_d - 1``. Metrics are pooled over all test episodes
(:func:`estimator.metrics.evaluate_reconstructions`).

The sanity baseline is the constant predictor: the training mean and std of the wrench at every sample.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from estimator.data import EpisodeArrays, NormStats, WindowDataset, WindowLoader
from estimator.forecaster import Forecaster
from estimator.metrics import EpisodePrediction, MetricReport, evaluate_reconstructions

__all__ = [
    "centre_segment",
    "EpisodeReconstruction",
    "EvaluationResult",
    "reconstruct",
    "constant_predictions",
    "evaluate_forecaster",
    "evaluate_checkpoint",
    "plot_reconstruction",
]


@dataclass
class EpisodeReconstruction:
    """Reconstructed test episode for several delays (physical units).

    Attributes:
        name: episode name.
        delays: delays in samples, (D,).
        time_index: (D, M) absolute label index of each row.
        label, mean, std, trend: (D, M, 6) float32; ``std`` is None for deterministic models.
    """

    name: str
    delays: tuple[int, ...]
    time_index: np.ndarray
    label: np.ndarray
    mean: np.ndarray
    std: np.ndarray | None
    trend: np.ndarray

    def index_of(self, delay_steps: int) -> int:
        """Position of ``delay_steps`` in :attr:`delays`."""
        return self.delays.index(int(delay_steps))

    def prediction(self, k: int) -> EpisodePrediction:
        """The :class:`EpisodePrediction` of delay number ``k``."""
        return EpisodePrediction(self.label[k], self.mean[k], None if self.std is None else self.std[k], self.name,
                                 self.time_index[k])


def reconstruct(
    forecaster: Forecaster,
    episodes: Sequence[EpisodeArrays],
    delays_steps: Sequence[int],
    batch_size: int = 512,
    progress: bool = False,
) -> list[EpisodeReconstruction]:
    """Forecast every stride-1 window of every episode and keep the horizon steps ``delays_steps``.

    Every window is scored exactly once: the loader never drops samples and the count is checked.
    """
    delays = tuple(int(d) for d in delays_steps)
    if not delays or min(delays) < 1 or max(delays) > forecaster.pred_len:
        raise ValueError(f"reconstruct: delays {delays} must lie in 1..{forecaster.pred_len} samples")
    horizon = torch.as_tensor([d - 1 for d in delays])
    stats = forecaster.norm_stats
    dataset = WindowDataset(episodes, stats, forecaster.seq_len, forecaster.pred_len, stride=1)
    loader = WindowLoader(dataset, batch_size=batch_size, shuffle=False, drop_last=False, decompose=False)
    n = len(dataset)
    mean = np.zeros((n, len(delays), 6), np.float32)
    std = np.zeros((n, len(delays), 6), np.float32)
    trend = np.zeros((n, len(delays), 6), np.float32)
    std_o = torch.as_tensor(stats.std_o)
    mean_o = torch.as_tensor(stats.mean_o)
    iterator = loader
    if progress:
        from tqdm import tqdm

        iterator = tqdm(loader, desc="evaluate", unit="batch", leave=False)
    pos = 0
    for batch in iterator:
        t_n, mu_n, sd_n = forecaster.forecast_normalized(batch.x)
        t_n, mu_n, sd_n = t_n[:, horizon], mu_n[:, horizon], sd_n[:, horizon]
        b = len(batch)
        trend[pos:pos + b] = (t_n * std_o + mean_o).numpy()
        mean[pos:pos + b] = (t_n * std_o + mean_o + mu_n * std_o).numpy()
        std[pos:pos + b] = (sd_n * std_o).numpy()
        pos += b
    if pos != n or loader.samples_returned != n:
        raise RuntimeError(f"reconstruct: scored {pos} of {n} windows")
    out = []
    L = forecaster.seq_len
    for e, ep in enumerate(episodes):
        sel = dataset.episode_index == e
        if not sel.any():
            continue
        starts = dataset.start[sel]
        index = np.stack([starts + L - 1 + d for d in delays])  # (D, M)
        label = np.asarray(ep.wrench, dtype=np.float32)[index]
        out.append(EpisodeReconstruction(
            ep.name, delays, index, label,
            np.moveaxis(mean[sel], 1, 0), np.moveaxis(std[sel], 1, 0) if forecaster.probabilistic else None,
            np.moveaxis(trend[sel], 1, 0),
        ))
    return out


def centre_segment(ep: EpisodeArrays, n_windows: int, seq_len: int = 100, pred_len: int = 100) -> EpisodeArrays:
    """The centred part of an episode that holds exactly ``n_windows`` stride-1 windows (whole episode if shorter).

    Used only when an evaluation is explicitly limited (``TrainConfig.eval_segment_s``); the result says so in
    its name (``<name>[a:b]`` with the kept sample rows).
    """
    total = ep.n_samples - seq_len - pred_len + 1
    if n_windows >= total:
        return ep
    first = (total - n_windows) // 2
    rows = slice(first, first + n_windows + seq_len + pred_len - 1)
    return EpisodeArrays(f"{ep.name}[{rows.start}:{rows.stop}]", ep.session, ep.x[rows], ep.wrench[rows], ep.u_offset)


def constant_predictions(recs: Sequence[EpisodeReconstruction], stats: NormStats, k: int) -> list[EpisodePrediction]:
    """The constant predictor (training mean and std of the wrench) on the same samples as delay number ``k``."""
    preds = []
    for r in recs:
        label = r.label[k]
        preds.append(EpisodePrediction(label, np.broadcast_to(stats.mean_o.astype(np.float64), label.shape),
                                       np.broadcast_to(stats.std_o.astype(np.float64), label.shape), r.name,
                                       r.time_index[k]))
    return preds


def _pooled_sums(report: MetricReport) -> dict[str, np.ndarray]:
    """Per-channel sums and counts behind a report (inverse of the pooling in ``evaluate_reconstructions``)."""
    n_pt, n_w = float(report.n_samples), float(report.n_windows_rms)
    pc = {k: np.asarray(v, dtype=np.float64) for k, v in report.per_channel.items()}
    return {"sse_w": pc["wrmse"] ** 2 * n_w, "sse_lf": pc["prmse"] ** 2 * n_pt, "crps": pc["crps"] * n_pt,
            "n_pt": np.full(pc["crps"].shape, n_pt), "n_w": np.full(pc["crps"].shape, n_w)}


def all_horizon_metrics(
    recs: Sequence[EpisodeReconstruction], stats: NormStats, fs_hz: float = 100.0, constant: bool = False,
    chunk: int = 10,
) -> dict[str, dict[str, float]]:
    """Metrics over every horizon step at once (paper Tables V-VII protocol, digest §5.2 ``stepwise=False``).

    Each horizon step h gives a reconstructed series per episode (axis 0 = episode time); the LF/HF split, the
    windowed RMS and the sums are per series and pooled over all steps and episodes, exactly as
    ``evaluate_reconstructions`` on (M, H, C) arrays, but in chunks of ``chunk`` steps to bound memory.
    ``recs`` must hold every delay 1..T. Returns ``{"wrmse"|"prmse"|"crps"[_norm]: {"F","T","All": value}}``.
    """
    from estimator.metrics import CHANNEL_GROUPS

    delays = recs[0].delays
    totals: dict[str, np.ndarray] = {}
    for start in range(0, len(delays), chunk):
        ks = range(start, min(start + chunk, len(delays)))
        preds = []
        for r in recs:
            for k in ks:
                if constant:
                    label = r.label[k]
                    preds.append(EpisodePrediction(label, np.broadcast_to(stats.mean_o, label.shape),
                                                   np.broadcast_to(stats.std_o, label.shape), r.name))
                else:
                    preds.append(r.prediction(k))
        sums = _pooled_sums(evaluate_reconstructions(preds, fs_hz=fs_hz, keep_pit=False))
        for key, value in sums.items():
            totals[key] = totals.get(key, 0.0) + value
    s1 = np.asarray(stats.std_o, dtype=np.float64)
    out: dict[str, dict[str, float]] = {}
    for suffix, scale in (("", np.ones(6)), ("_norm", s1)):
        for name, key, count, root, power in (("wrmse", "sse_w", "n_w", True, 2), ("prmse", "sse_lf", "n_pt", True, 2),
                                              ("crps", "crps", "n_pt", False, 1)):
            vals = totals[key] / scale**power
            out[name + suffix] = {}
            for g, idx in CHANNEL_GROUPS.items():
                v = float(vals[list(idx)].sum() / totals[count][list(idx)].sum())
                out[name + suffix][g] = float(np.sqrt(v)) if root else v
    out["n_series_samples"] = {"All": float(totals["n_pt"][0])}
    return out


@dataclass
class EvaluationResult:
    """Metric reports per delay (ms) for the model and the constant baseline, plus the reconstructions."""

    model: dict[int, MetricReport]
    constant: dict[int, MetricReport]
    reconstructions: list[EpisodeReconstruction] = field(repr=False, default_factory=list)
    episodes: tuple[str, ...] = ()
    all_horizons: dict[str, dict] | None = None

    def to_dict(self) -> dict:
        return {
            "episodes": list(self.episodes),
            "n_samples": {str(ms): rep.n_samples for ms, rep in self.model.items()},
            "model": {str(ms): rep.to_dict() for ms, rep in self.model.items()},
            "constant_baseline": {str(ms): rep.to_dict() for ms, rep in self.constant.items()},
            "all_horizons": self.all_horizons,
        }

    def summary(self) -> str:
        """Human-readable tables (model and constant baseline per delay)."""
        lines = []
        for ms, rep in self.model.items():
            lines.append(f"== t_delay = {ms} ms: model ({len(self.episodes)} test episodes) ==")
            lines.append(rep.table())
            lines.append(f"-- t_delay = {ms} ms: constant predictor (training mean/std) --")
            lines.append(self.constant[ms].table())
        if self.all_horizons is not None:
            lines.append("== all horizon steps 1..T, normalised scale (paper Table V protocol) ==")
            lines.append(f"{'':<10}{'wRMSE':>10}{'pRMSE':>10}{'CRPS':>10}   (All channels)")
            for who in ("model", "constant"):
                m = self.all_horizons[who]
                lines.append(f"{who:<10}{m['wrmse_norm']['All']:>10.4f}{m['prmse_norm']['All']:>10.4f}"
                             f"{m['crps_norm']['All']:>10.4f}")
        return "\n".join(lines)


def evaluate_forecaster(
    forecaster: Forecaster,
    episodes: Sequence[EpisodeArrays],
    delays_ms: Sequence[int] = (100, 1000),
    batch_size: int = 512,
    progress: bool = False,
    segment_s: float | None = None,
    all_horizons: bool = False,
) -> EvaluationResult:
    """Metrics at each delay for the forecaster and the constant (training mean/std) predictor.

    ``segment_s``: None (default) scores every window of every episode; a number limits each episode to its
    centred part with ``segment_s · fs`` windows (reported in the episode names and sample counts).
    ``all_horizons``: also score every horizon step 1..T (:func:`all_horizon_metrics`, the protocol of the
    paper's ablation table; memory ~ windows x T x 6 x 16 bytes).
    """
    steps = [int(round(ms * forecaster.fs_hz / 1000.0)) for ms in delays_ms]
    if segment_s is not None:
        n_win = max(1, int(round(segment_s * forecaster.fs_hz)))
        episodes = [centre_segment(e, n_win, forecaster.seq_len, forecaster.pred_len) for e in episodes]
    wanted = sorted(set(steps) | (set(range(1, forecaster.pred_len + 1)) if all_horizons else set()))
    recs = reconstruct(forecaster, episodes, wanted, batch_size=batch_size, progress=progress)
    if not recs:
        raise ValueError("evaluate_forecaster: no test episode is long enough for one window (L + T samples)")
    norm = {"mean_o": forecaster.norm_stats.mean_o, "std_o": forecaster.norm_stats.std_o}
    model, const = {}, {}
    for ms, d in zip(delays_ms, steps, strict=True):
        k = recs[0].index_of(d)
        model[int(ms)] = evaluate_reconstructions([r.prediction(k) for r in recs], norm, fs_hz=forecaster.fs_hz)
        const[int(ms)] = evaluate_reconstructions(constant_predictions(recs, forecaster.norm_stats, k), norm,
                                                  fs_hz=forecaster.fs_hz)
    extra = None
    if all_horizons:
        extra = {"model": all_horizon_metrics(recs, forecaster.norm_stats, forecaster.fs_hz),
                 "constant": all_horizon_metrics(recs, forecaster.norm_stats, forecaster.fs_hz, constant=True)}
    return EvaluationResult(model, const, recs, tuple(r.name for r in recs), extra)


def plot_reconstruction(
    rec: EpisodeReconstruction, path: str | os.PathLike[str], k: int = 0, channels: Sequence[int] = (0, 4),
    seconds: float | None = 10.0, fs_hz: float = 100.0,
) -> Path:
    """PNG of a reconstructed episode (paper Fig. 7 style): label, mean, trend and the mean ± 3σ band.

    Args:
        rec: the reconstruction; k: delay number; channels: wrench channels to draw (default fx, my).
        seconds: length of the excerpt drawn (from the middle of the episode), None for all.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ("fx [N]", "fy [N]", "fz [N]", "mx [Nm]", "my [Nm]", "mz [Nm]")
    idx = rec.time_index[k]
    sl = slice(None)
    if seconds is not None and len(idx) > seconds * fs_hz:
        mid, half = len(idx) // 2, int(seconds * fs_hz / 2)
        sl = slice(mid - half, mid + half)
    t = idx[sl] / fs_hz
    fig, axes = plt.subplots(len(channels), 1, figsize=(11, 2.6 * len(channels)), sharex=True, squeeze=False)
    for ax, c in zip(axes[:, 0], channels, strict=True):
        if rec.std is not None:
            m, s = rec.mean[k][sl, c], rec.std[k][sl, c]
            ax.fill_between(t, m - 3 * s, m + 3 * s, color="tab:blue", alpha=0.2, lw=0, label="mean ± 3σ")
        ax.plot(t, rec.label[k][sl, c], color="0.35", lw=0.7, label="label", zorder=2)
        # the trend dashed and under the mean, so the mean (trend + residual) stays visible where they coincide
        ax.plot(t, rec.trend[k][sl, c], color="tab:orange", lw=1.0, ls="--", label="trend", zorder=3)
        ax.plot(t, rec.mean[k][sl, c], color="tab:blue", lw=0.9, label="mean (trend + residual)", zorder=4)
        ax.set_ylabel(names[c])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=4)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{rec.name}: t_delay = {rec.delays[k] * 1000 / fs_hz:.0f} ms")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def evaluate_checkpoint(
    checkpoint: str | os.PathLike[str],
    data_dir: str | os.PathLike[str],
    test_episodes: Sequence[str] | None = None,
    delays_ms: Sequence[int] = (100, 1000),
    batch_size: int = 512,
    out_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
    segment_s: float | None = None,
    all_horizons: bool = False,
) -> EvaluationResult:
    """Evaluate a checkpoint on the test split of a dataset.

    The test split is the one recorded in the checkpoint's train state (when present), else
    ``test_episodes``, else the default paper rule. Every stride-1 window is scored unless ``segment_s``
    limits each episode to its centred segment. Writes ``metrics.json`` and ``reconstruction.png`` into
    ``out_dir`` when given.
    """
    from estimator.data import common_u_kind, prepare_dataset, select, split_episodes
    from estimator.episodes import load_dataset

    forecaster = Forecaster.from_checkpoint(checkpoint)
    dataset = load_dataset(data_dir)
    if test_episodes is None:
        test_episodes = forecaster.meta.get("train_state", {}).get("split", {}).get("test")
    if test_episodes is None:
        episodes = prepare_dataset(dataset)
        test_episodes = split_episodes(episodes).test
        episodes = select(episodes, test_episodes)
    else:
        episodes = prepare_dataset(dataset, names=list(test_episodes))
        episodes = select(episodes, list(test_episodes))
    kind = common_u_kind(episodes, f"evaluate {checkpoint} on {data_dir}")
    if kind != forecaster.u_kind:
        raise ValueError(f"evaluate: checkpoint {checkpoint} was trained on u_kind {forecaster.u_kind!r}, the episodes "
                         f"of {data_dir} record {kind!r} — an estimator must be fed the signal it was trained on")
    result = evaluate_forecaster(forecaster, episodes, delays_ms, batch_size=batch_size, progress=progress,
                                 segment_s=segment_s, all_horizons=all_horizons)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps({"checkpoint": str(checkpoint), **result.to_dict()}, indent=1))
        rec = result.reconstructions[0]
        k = rec.index_of(int(round(delays_ms[0] * forecaster.fs_hz / 1000.0)))
        plot_reconstruction(rec, out / "reconstruction.png", k=k, fs_hz=forecaster.fs_hz)
    return result
