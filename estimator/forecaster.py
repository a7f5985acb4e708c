"""Forecast API: ``estimator.load(path).forecast(x)`` in physical units.

A :class:`Forecaster` wraps a trained network, its config and the training normalisation statistics.
For a batch of input histories ``x`` (B, L, 5n) = ``[dq, qdot, qddot, u, q0]`` in physical units it
returns the wrench forecast over the next T samples (rows t+1 .. t+T after the last input row t):

- ``trend``          (B, T, 6) 1 Hz trend, N / Nm
- ``residual_mean``  (B, T, 6) mean of the 1-15 Hz residual, N / Nm
- ``residual_std``   (B, T, 6) std of the residual distribution, N / Nm (0 for deterministic models)
- ``mean`` = trend + residual_mean,  ``std`` = residual_std

Unscaling follows the authors (digest §5.1): ``trend·std_o + mean_o``, ``mu·std_o`` (the residual is
zero-mean by construction), ``exp(logvar/2)·std_o``. No noise is sampled.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from estimator.data import NormStats

__all__ = ["Forecast", "Forecaster", "load"]


@dataclass
class Forecast:
    """Wrench forecast, each field (B, T, 6) in N (fx, fy, fz) and Nm (mx, my, mz); numpy or torch like the input."""

    trend: Any
    residual_mean: Any
    residual_std: Any
    mean: Any
    std: Any

    def at(self, horizon_index: int) -> Forecast:
        """Slice one horizon step: fields become (B, 6)."""
        return Forecast(*(getattr(self, f)[:, horizon_index] for f in ("trend", "residual_mean", "residual_std",
                                                                        "mean", "std")))


class Forecaster:
    """Inference wrapper around a trained FDN (or any model returning ``trend, mu, logvar``).

    Args:
        model: the network; ``model(x, channel_mask, sample=False)`` -> object with ``trend``, ``mu``,
            ``logvar`` (B, T, 6) in normalised units.
        config: its config (``FDNConfig``); ``residual_head=False`` makes the forecast deterministic.
        norm_stats: training normalisation statistics.
        meta: checkpoint metadata (optional, informational).
        fast: use the model's fused inference snapshot (``model.fast_forecaster()``) when it has one; it is
            taken at construction, so later weight changes need a new Forecaster.
        probabilistic: None = the config's ``probabilistic`` (baselines) or ``residual_head`` (FDN); False scores
            a probabilistic model by its mean only (std 0), e.g. GPR as the authors did.

    Baselines (``estimator.models.baselines``) return the same ``(trend, mu, logvar)`` triple: deterministic models
    put their prediction in ``trend`` (mu = 0, std = 0); point and sequence-to-point estimators broadcast their
    estimate of W_t over the whole horizon (the delayed zero-order hold the paper scores them with), so they run
    unchanged in :func:`estimator.evaluate.reconstruct` and :class:`estimator.online.StreamingEstimator`.
    """

    def __init__(self, model: torch.nn.Module, config: Any, norm_stats: NormStats, meta: dict | None = None,
                 fast: bool = True, probabilistic: bool | None = None) -> None:
        self.model = model.eval()
        self.config = config
        self.norm_stats = norm_stats
        self.meta = meta or {}
        self.seq_len = int(getattr(config, "seq_len", 100))
        self.pred_len = int(getattr(config, "pred_len", 100))
        self.n_inputs = int(norm_stats.mean_i.shape[0])
        self.fs_hz = float(getattr(config, "fs_hz", 100.0))
        if probabilistic is None:
            probabilistic = getattr(config, "probabilistic", getattr(config, "residual_head", True))
        self.probabilistic = bool(probabilistic)
        make_fast = getattr(model, "fast_forecaster", None) if fast else None
        self._fast = make_fast() if callable(make_fast) else None
        self._mean_i = torch.as_tensor(norm_stats.mean_i, dtype=torch.float32)
        self._std_i = torch.as_tensor(norm_stats.std_i, dtype=torch.float32)
        self._mean_o = torch.as_tensor(norm_stats.mean_o, dtype=torch.float32)
        self._std_o = torch.as_tensor(norm_stats.std_o, dtype=torch.float32)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str], fast: bool = True,
                        probabilistic: bool | None = None) -> Forecaster:
        """Load a checkpoint directory written by :func:`estimator.checkpoint.save_checkpoint`."""
        from estimator.checkpoint import load_checkpoint

        ckpt = load_checkpoint(path)
        return cls(ckpt.model, ckpt.config, ckpt.norm_stats, ckpt.meta, fast=fast, probabilistic=probabilistic)

    @property
    def dt(self) -> float:
        """Sample period in s."""
        return 1.0 / self.fs_hz

    @property
    def u_kind(self) -> str:
        """What the actuation input ``u`` must be (the training data's ``u_kind``; checkpoints written before it
        was recorded were trained on differential pressure)."""
        from estimator.data import checkpoint_u_kind

        return checkpoint_u_kind(self.meta)

    def horizon_index(self, t_delay_s: float) -> int:
        """Horizon index ``round(t_delay/dt) - 1`` of the prediction for ``t + t_delay`` (0-based)."""
        steps = int(round(t_delay_s * self.fs_hz))
        if not 1 <= steps <= self.pred_len:
            raise ValueError(f"t_delay_s={t_delay_s} is {steps} samples; must be within 1..{self.pred_len}")
        return steps - 1

    def _check(self, x: torch.Tensor) -> torch.Tensor:
        L, c = self.seq_len, self.n_inputs
        if x.ndim == 2:
            x = x[None]
        if x.ndim != 3 or x.shape[1] != L or x.shape[2] != c:
            shape = tuple(x.shape[1:] if x.shape[0] == 1 else x.shape)
            hint = " (it looks transposed: time must be the first axis of a history)" if shape[-2:] == (c, L) else ""
            raise ValueError(
                f"Forecaster.forecast: x must be (B, L, 5n) = (B, {L}, {c}) or one history (L, 5n) = ({L}, {c}), "
                f"got {tuple(x.shape)}{hint}"
            )
        if not torch.isfinite(x).all():
            raise ValueError("Forecaster.forecast: x contains NaN or Inf")
        return x

    @torch.inference_mode()
    def forecast_normalized(self, x_norm: torch.Tensor, channel_mask: torch.Tensor | None = None
                            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, L, 5n) z-scored inputs -> ``(trend, mu, std)`` (B, T, 6) in normalised units."""
        if self._fast is not None and channel_mask is None:
            trend, mu, logvar = self._fast(x_norm)
        else:
            out = self.model(x_norm, channel_mask, sample=False)
            trend, mu, logvar = out.trend, out.mu, out.logvar
        std = torch.exp(0.5 * logvar)
        if not self.probabilistic:
            std = torch.zeros_like(std)
        return trend, mu, std

    def forecast(self, x, channel_mask=None) -> Forecast:
        """Forecast from physical-unit histories.

        Args:
            x: (B, L, 5n) or one history (L, 5n) ``[dq, qdot, qddot, u, q0]`` (rad, rad/s, rad/s², Pa, rad);
                numpy array or torch tensor. A single history is treated as a batch of one, so the result is
                always (B, T, 6) and ``.at(h)`` works.
            channel_mask: optional (B, 5n) bool, False for absent channels (7-joint/pretraining use).

        Returns:
            :class:`Forecast`; numpy float32 arrays for numpy input, float32 tensors for tensor input.
        """
        is_numpy = not isinstance(x, torch.Tensor)
        xt = torch.from_numpy(np.array(x, dtype=np.float32)) if is_numpy else x.to(torch.float32)
        xt = self._check(xt)
        x_norm = (xt - self._mean_i) / self._std_i
        if channel_mask is not None:
            channel_mask = torch.as_tensor(channel_mask, dtype=torch.bool)
        trend_n, mu_n, std_n = self.forecast_normalized(x_norm, channel_mask)
        trend = trend_n * self._std_o + self._mean_o
        mu = mu_n * self._std_o
        std = std_n * self._std_o
        fields = [trend, mu, std, trend + mu, std]
        if is_numpy:
            fields = [f.numpy() for f in fields]
        return Forecast(*fields)

    def __repr__(self) -> str:
        n = sum(p.numel() for p in self.model.parameters())
        return (f"Forecaster({type(self.model).__name__}, {n:,} parameters, L={self.seq_len}, T={self.pred_len}, "
                f"inputs={self.n_inputs}, probabilistic={self.probabilistic})")


def load(path: str | os.PathLike[str], fast: bool = True, probabilistic: bool | None = None) -> Forecaster:
    """Load a checkpoint directory (FDN or any baseline) and return its :class:`Forecaster` (``estimator.load``)."""
    return Forecaster.from_checkpoint(path, fast=fast, probabilistic=probabilistic)
