"""FDN training loss (paper Eq. 18-20, digest §3): MSE on the trend + Gaussian NLL on the residual.

All tensors are (B, T, 6) in normalised output units. Reductions are means over every element (B*T*6), as the
authors. The NLL has no 0.5*log(2*pi) constant and clamps the log-variance to [-10, 10] and the variance at 1e-6
(no effect after the model's own [-10, 2] clamp). Ablations: without the residual head the loss is the MSE of the
trend on the full wrench; without the trend head it is the NLL of the full wrench.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from estimator.models.fdn import FDNOutput
from estimator.models.fdn_config import FDNConfig

__all__ = ["gaussian_nll", "FDNLoss", "FDNLossTerms", "NLL_LOGVAR_MIN", "NLL_LOGVAR_MAX", "NLL_VAR_MIN"]

NLL_LOGVAR_MIN = -10.0
NLL_LOGVAR_MAX = 10.0
NLL_VAR_MIN = 1e-6


def gaussian_nll(target: Tensor, mu: Tensor, logvar: Tensor) -> Tensor:
    """Mean of ``0.5 * ((target - mu)^2 / max(exp(logvar), 1e-6) + logvar)`` with logvar clamped to [-10, 10]."""
    logvar = logvar.clamp(NLL_LOGVAR_MIN, NLL_LOGVAR_MAX)
    var = logvar.exp().clamp_min(NLL_VAR_MIN)
    return 0.5 * ((target - mu).square() / var + logvar).mean()


@dataclass(frozen=True)
class FDNLossTerms:
    """Scalar loss tensors: ``total`` (for backward), ``trend`` (MSE) and ``residual`` (NLL); absent terms are 0."""

    total: Tensor
    trend: Tensor
    residual: Tensor


class FDNLoss:
    """Callable loss for an FDN config.

    Args:
        config: decides the variant (full, w/o ResHead, w/o TrdHead).
        trend_weight, residual_weight: term weights (authors: 1, 1).
        logvar_reg_weight: weight of ``mean(relu(logvar)^2)`` (authors' option, default 0).
    """

    def __init__(self, config: FDNConfig, trend_weight: float = 1.0, residual_weight: float = 1.0,
                 logvar_reg_weight: float = 0.0):
        self.config = config
        self.trend_weight = float(trend_weight)
        self.residual_weight = float(residual_weight)
        self.logvar_reg_weight = float(logvar_reg_weight)

    def __call__(self, output: FDNOutput, y_trend: Tensor, y_residual: Tensor) -> FDNLossTerms:
        """Loss of ``output`` against the decomposed targets ``y_trend``, ``y_residual`` (B, T, 6).

        The full target is ``y_trend + y_residual`` (used by the single-head ablations).
        """
        if y_trend.shape != output.trend.shape or y_residual.shape != output.trend.shape:
            raise ValueError(f"FDNLoss: targets {tuple(y_trend.shape)}, {tuple(y_residual.shape)} do not match the "
                             f"forecast shape {tuple(output.trend.shape)}")
        cfg = self.config
        zero = output.trend.new_zeros(())
        if cfg.trend_head and cfg.residual_head:
            trend = torch.mean((output.trend - y_trend).square())
            residual = gaussian_nll(y_residual, output.mu, output.logvar)
        elif cfg.trend_head:  # w/o ResHead: the trend models the full wrench
            trend = torch.mean((output.trend - (y_trend + y_residual)).square())
            residual = zero
        else:  # w/o TrdHead: the residual distribution models the full wrench
            trend = zero
            residual = gaussian_nll(y_trend + y_residual, output.mu, output.logvar)
        total = self.trend_weight * trend + self.residual_weight * residual
        if self.logvar_reg_weight and cfg.residual_head:
            total = total + self.logvar_reg_weight * torch.relu(output.logvar).square().mean()
        return FDNLossTerms(total=total, trend=trend, residual=residual)
