"""FDN loss: MSE trend + Gaussian NLL residual (authors' clamps) and the single-head ablation variants."""

from __future__ import annotations

import math

import pytest
import torch

from estimator.losses import FDNLoss, gaussian_nll
from estimator.models import FDN, FDNConfig, FDNOutput

torch.set_num_threads(1)


def _out(trend: torch.Tensor, mu: torch.Tensor, logvar: torch.Tensor) -> FDNOutput:
    return FDNOutput(trend, mu, logvar, None)


def test_gaussian_nll_values() -> None:
    y = torch.ones(2, 10, 6)
    assert gaussian_nll(y, y, torch.zeros_like(y)).item() == pytest.approx(0.0)
    assert gaussian_nll(y, torch.zeros_like(y), torch.zeros_like(y)).item() == pytest.approx(0.5)
    lv = torch.full_like(y, math.log(4.0))
    assert gaussian_nll(2 * y, torch.zeros_like(y), lv).item() == pytest.approx(0.5 * (4 / 4 + math.log(4.0)))


def test_gaussian_nll_clamps() -> None:
    y = torch.zeros(1, 4, 6)
    mu = torch.ones_like(y)
    big = gaussian_nll(y, mu, torch.full_like(y, 50.0)).item()
    assert big == pytest.approx(0.5 * (math.exp(-10.0) + 10.0), rel=1e-6)  # logvar clamped at 10
    small = gaussian_nll(y, mu, torch.full_like(y, -50.0)).item()
    assert small == pytest.approx(0.5 * (1 / math.exp(-10.0) - 10.0), rel=1e-5)  # clamped at -10


def test_full_loss_is_mse_plus_nll() -> None:
    g = torch.Generator().manual_seed(0)
    shape = (3, 100, 6)
    trend, mu, logvar, yt, yr = (torch.randn(shape, generator=g) for _ in range(5))
    logvar = logvar.clamp(-10, 2)
    terms = FDNLoss(FDNConfig())(_out(trend, mu, logvar), yt, yr)
    mse = ((trend - yt) ** 2).mean()
    nll = (0.5 * ((yr - mu) ** 2 / logvar.exp() + logvar)).mean()
    assert terms.trend.item() == pytest.approx(mse.item(), rel=1e-6)
    assert terms.residual.item() == pytest.approx(nll.item(), rel=1e-6)
    assert terms.total.item() == pytest.approx((mse + nll).item(), rel=1e-6)


def test_ablation_losses_use_full_target() -> None:
    shape = (2, 100, 6)
    yt, yr = torch.full(shape, 1.0), torch.full(shape, 2.0)
    zeros = torch.zeros(shape)
    wo_res = FDNLoss(FDNConfig.ablation("wo_reshead"))(_out(zeros, zeros, zeros), yt, yr)
    assert wo_res.total.item() == pytest.approx(9.0) and wo_res.residual.item() == 0.0
    wo_trd = FDNLoss(FDNConfig.ablation("wo_trdhead"))(_out(zeros, zeros, zeros), yt, yr)
    assert wo_trd.total.item() == pytest.approx(4.5) and wo_trd.trend.item() == 0.0


def test_weights_and_logvar_regulariser() -> None:
    shape = (1, 100, 6)
    out = _out(torch.zeros(shape), torch.zeros(shape), torch.full(shape, 1.0))
    yt, yr = torch.ones(shape), torch.zeros(shape)
    base = FDNLoss(FDNConfig())(out, yt, yr)
    weighted = FDNLoss(FDNConfig(), trend_weight=2.0, residual_weight=0.0, logvar_reg_weight=3.0)(out, yt, yr)
    assert weighted.total.item() == pytest.approx(2 * base.trend.item() + 3.0)


def test_shape_mismatch_is_an_error() -> None:
    out = _out(*(torch.zeros(1, 100, 6) for _ in range(3)))
    with pytest.raises(ValueError, match="forecast shape"):
        FDNLoss(FDNConfig())(out, torch.zeros(1, 50, 6), torch.zeros(1, 50, 6))


def test_loss_trains_both_heads() -> None:
    model = FDN(FDNConfig(init="pytorch"), seed=0).train()
    x = torch.randn(2, 100, 30)
    out = model(x, sample=False)
    FDNLoss(model.config)(out, torch.randn(2, 100, 6), torch.randn(2, 100, 6)).total.backward()
    for name in ("trend", "mu", "logvar"):
        assert model.heads.linears[name].weight.grad.abs().sum() > 0
