"""estimator.evaluate: reconstruction alignment, constant baseline, explicit segment limit, figure."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from numpy.lib.stride_tricks import sliding_window_view

from estimator.data import EpisodeArrays, compute_norm_stats
from estimator.evaluate import (
    all_horizon_metrics,
    centre_segment,
    constant_predictions,
    evaluate_forecaster,
    plot_reconstruction,
    reconstruct,
)
from estimator.forecaster import Forecaster
from estimator.metrics import evaluate_reconstructions, forecast_episode
from estimator.models.fdn import FDN
from estimator.models.fdn_config import FDNConfig

TINY = FDNConfig(d_model=16, d_ff=32, n_heads=2, e_layers=1, n_filters=4, init="pytorch")


@pytest.fixture(scope="module")
def setup():
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    eps = []
    for k, n in enumerate((330, 410)):
        x = rng.normal(size=(n, 30))
        x[:, 24:] = rng.normal(size=6)
        eps.append(EpisodeArrays(f"e{k}", "soft", x, rng.normal(size=(n, 6)) * 20 + 5))
    stats = compute_norm_stats(eps)
    return eps, Forecaster(FDN(TINY, seed=0).eval(), TINY, stats)


def test_reconstruction_matches_metrics_alignment(setup) -> None:
    eps, fc = setup
    recs = reconstruct(fc, eps, [10, 100], batch_size=37)  # odd batch size: last batch partial, nothing dropped
    for ep, rec in zip(eps, recs, strict=True):
        windows = np.ascontiguousarray(sliding_window_view(ep.x, 100, axis=0).transpose(0, 2, 1))[: ep.n_samples - 199]
        full = fc.forecast(windows)
        for k, d in enumerate((10, 100)):
            ref = forecast_episode(ep.wrench, full.mean, full.std, t_delay_steps=d, first_index=99)
            np.testing.assert_array_equal(rec.time_index[k], ref.time_index)
            np.testing.assert_allclose(rec.label[k], ref.label)
            np.testing.assert_allclose(rec.mean[k], ref.mean, rtol=1e-5, atol=1e-4)
            np.testing.assert_allclose(rec.std[k], ref.std, rtol=1e-5, atol=1e-4)
        assert rec.time_index.shape == (2, ep.n_samples - 199)


def test_constant_baseline_and_result(setup, tmp_path) -> None:
    eps, fc = setup
    result = evaluate_forecaster(fc, eps, (100, 1000), batch_size=64)
    assert result.model[100].n_samples == sum(e.n_samples - 199 for e in eps)
    const = constant_predictions(result.reconstructions, fc.norm_stats, 0)
    np.testing.assert_allclose(const[0].mean[5], fc.norm_stats.mean_o, rtol=1e-6)
    np.testing.assert_allclose(const[1].std[0], fc.norm_stats.std_o, rtol=1e-6)
    again = evaluate_reconstructions(const, {"mean_o": fc.norm_stats.mean_o, "std_o": fc.norm_stats.std_o})
    assert again.crps["All"] == pytest.approx(result.constant[100].crps["All"])
    d = result.to_dict()
    assert set(d["model"]) == {"100", "1000"} and d["episodes"] == ["e0", "e1"]
    assert "t_delay = 1000 ms" in result.summary()
    png = plot_reconstruction(result.reconstructions[1], tmp_path / "fig.png", k=1, seconds=1.0)
    assert png.stat().st_size > 1000


def test_segment_limit_is_explicit_and_counted(setup) -> None:
    eps, fc = setup
    seg = centre_segment(eps[1], 50)
    assert seg.n_samples == 50 + 199 and seg.name.startswith("e1[")
    assert centre_segment(eps[0], 10_000) is eps[0]
    result = evaluate_forecaster(fc, eps, (100,), segment_s=0.5)
    assert result.model[100].n_samples == 2 * 50
    assert result.episodes[0].startswith("e0[")


def test_all_horizon_metrics_equal_the_stacked_evaluation(setup) -> None:
    eps, fc = setup
    recs = reconstruct(fc, eps, range(1, 101), batch_size=128)
    got = all_horizon_metrics(recs, fc.norm_stats, chunk=7)
    stacked = []
    for ep in eps:
        windows = np.ascontiguousarray(sliding_window_view(ep.x, 100, axis=0).transpose(0, 2, 1))[: ep.n_samples - 199]
        full = fc.forecast(windows)
        stacked.append(forecast_episode(ep.wrench, full.mean, full.std, t_delay_steps=1, first_index=99,
                                        all_steps=True))
    ref = evaluate_reconstructions(stacked, {"mean_o": fc.norm_stats.mean_o, "std_o": fc.norm_stats.std_o})
    for key in ("wrmse", "prmse", "crps", "wrmse_norm", "prmse_norm", "crps_norm"):
        for g in ("F", "T", "All"):
            assert got[key][g] == pytest.approx(getattr(ref, key)[g], rel=1e-4), (key, g)
    const = all_horizon_metrics(recs, fc.norm_stats, constant=True)
    assert const["crps_norm"]["All"] > 0
