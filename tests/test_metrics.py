"""Tests for estimator.metrics: CRPS oracles, windowed RMS, hand-computed wRMSE/pRMSE, alignment, PIT/coverage."""

from __future__ import annotations

import json

import numpy as np
import properscoring
import pytest
import scoringrules

from estimator.metrics import (
    EpisodePrediction,
    crps_gaussian,
    evaluate_reconstructions,
    forecast_episode,
    pit_gaussian,
    point_episode,
    reconstruct_forecast,
    reconstruct_point,
    windowed_rms,
)


def test_crps_gaussian_matches_properscoring_and_scoringrules() -> None:
    rng = np.random.default_rng(0)
    y = rng.normal(0, 3, 5000)
    mu = rng.normal(0, 3, 5000)
    sigma = rng.uniform(0.01, 5.0, 5000)
    ours = crps_gaussian(y, mu, sigma)
    np.testing.assert_allclose(ours, properscoring.crps_gaussian(y, mu, sigma), atol=1e-6, rtol=0)
    np.testing.assert_allclose(ours, np.asarray(scoringrules.crps_normal(y, mu, sigma)), atol=1e-6, rtol=0)
    # deterministic limit and broadcasting
    np.testing.assert_allclose(crps_gaussian(y, mu, 0.0), np.abs(y - mu))
    assert crps_gaussian(np.zeros((2, 3)), 0.0, 1.0).shape == (2, 3)
    with pytest.raises(ValueError):
        crps_gaussian(0.0, 0.0, -1.0)


def test_windowed_rms_hand_example() -> None:
    x = np.array([3.0, 4.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(windowed_rms(x, w=2), np.sqrt([12.5, 8.0, 0.0, 0.5]))
    np.testing.assert_allclose(windowed_rms(x, w=5), [np.sqrt(26.0 / 5)])
    assert windowed_rms(x, w=6).shape == (0,)
    two_d = np.stack([x, 2 * x], axis=1)
    out = windowed_rms(two_d, w=2)
    assert out.shape == (4, 2)
    np.testing.assert_allclose(out[:, 1], 2 * out[:, 0])
    np.testing.assert_allclose(windowed_rms(two_d.T, w=2, axis=1), out.T)


def _hand_episode(n: int, level: np.ndarray, bias: np.ndarray, amp: np.ndarray, sigma: float | None):
    """Label = constant ``level``; mean = level + bias + amp·(−1)^k (a Nyquist tone: exactly HF, RMS = amp)."""
    alt = (-1.0) ** np.arange(n)
    label = np.tile(level, (n, 1))
    mean = label + bias + np.outer(alt, amp)
    std = None if sigma is None else np.full((n, 6), sigma)
    return EpisodePrediction(label, mean, std)


def test_wrmse_prmse_crps_hand_computed_and_pooled() -> None:
    n1, n2 = 400, 250
    level = np.array([100.0, -50.0, 20.0, 5.0, -3.0, 1.0])
    b1, a1 = np.array([2.0, 2, 2, 0.5, 0.5, 0.5]), np.array([4.0, 4, 4, 1, 1, 1])
    b2, a2 = np.array([-1.0, -1, -1, 0.25, 0.25, 0.25]), np.array([3.0, 3, 3, 2, 2, 2])
    report = evaluate_reconstructions([_hand_episode(n1, level, b1, a1, None), _hand_episode(n2, level, b2, a2, None)])
    w1, w2 = n1 - 9, n2 - 9  # valid windows of length 10
    # pooled over episodes as sums and counts (not a mean of per-episode figures)
    assert report.prmse["F"] == pytest.approx(np.sqrt((n1 * 4.0 + n2 * 1.0) / (n1 + n2)), rel=1e-6)
    assert report.prmse["T"] == pytest.approx(np.sqrt((n1 * 0.25 + n2 * 0.0625) / (n1 + n2)), rel=1e-6)
    assert report.wrmse["F"] == pytest.approx(np.sqrt((w1 * 16.0 + w2 * 9.0) / (w1 + w2)), rel=1e-6)
    assert report.wrmse["T"] == pytest.approx(np.sqrt((w1 * 1.0 + w2 * 4.0) / (w1 + w2)), rel=1e-6)
    all_w = np.sqrt((3 * w1 * 16 + 3 * w2 * 9 + 3 * w1 * 1 + 3 * w2 * 4) / (6 * (w1 + w2)))
    assert report.wrmse["All"] == pytest.approx(all_w, rel=1e-6)
    # |bias| < amp: |b + a| and |b − a| alternate, so the MAE is amp
    assert report.crps["F"] == pytest.approx((n1 * 4.0 + n2 * 3.0) / (n1 + n2), rel=1e-9)
    assert report.crps["T"] == pytest.approx((n1 * 1.0 + n2 * 2.0) / (n1 + n2), rel=1e-9)
    assert report.coverage is None and report.pit is None and not report.probabilistic
    assert report.n_samples == n1 + n2 and report.n_windows_rms == w1 + w2 and report.n_episodes == 2


def test_probabilistic_wrmse_uses_expected_energy() -> None:
    n, sigma = 300, 1.5
    level = np.zeros(6)
    bias, amp = np.full(6, 0.0), np.full(6, 2.0)
    report = evaluate_reconstructions([_hand_episode(n, level, bias, amp, sigma)])
    # label HF = 0, predicted amplitude sqrt(mu_hf^2 + sigma^2) = sqrt(4 + 2.25) = 2.5
    assert report.wrmse["All"] == pytest.approx(2.5, rel=1e-6)
    assert report.prmse["All"] == pytest.approx(0.0, abs=1e-6)
    assert report.crps["All"] == pytest.approx(float(crps_gaussian(2.0, 0.0, sigma)), rel=1e-9)
    assert report.probabilistic and report.coverage is not None
    # |y − mu| = 2 is inside the 90 % interval (1.645·1.5 = 2.47) but outside the 50 % one (0.674·1.5 = 1.01)
    assert report.coverage[0.9]["All"] == 1.0 and report.coverage[0.5]["All"] == 0.0


def test_normalised_scale_equals_metrics_of_z_scored_data() -> None:
    rng = np.random.default_rng(1)
    mean_o = rng.normal(0, 10, 6)
    std_o = rng.uniform(0.5, 20, 6)
    eps = []
    for n in (700, 450):
        label = rng.normal(size=(n, 6)).cumsum(axis=0) * std_o
        noise = rng.normal(size=(n, 6)) * std_o
        eps.append(EpisodePrediction(label, label + noise, rng.uniform(0.5, 2, (n, 6)) * std_o))
    report = evaluate_reconstructions(eps, norm={"mean_o": mean_o, "std_o": std_o})
    z_eps = [EpisodePrediction((p.label - mean_o) / std_o, (p.mean - mean_o) / std_o, p.std / std_o) for p in eps]
    z_report = evaluate_reconstructions(z_eps)
    for key in ("wrmse", "prmse", "crps"):
        for group in ("F", "T", "All"):
            assert getattr(report, key + "_norm")[group] == pytest.approx(getattr(z_report, key)[group], rel=1e-8)
    assert report.coverage == z_report.coverage
    json.dumps(report.to_dict())
    assert "wRMSE norm" in report.table()


def test_calibrated_gaussian_has_nominal_coverage_and_uniform_pit() -> None:
    rng = np.random.default_rng(2)
    n = 20000
    mu = rng.normal(0, 5, (n, 6))
    sigma = rng.uniform(0.5, 3.0, (n, 6))
    y = mu + sigma * rng.normal(size=(n, 6))
    report = evaluate_reconstructions([EpisodePrediction(y, mu, sigma)])
    assert report.coverage[0.5]["All"] == pytest.approx(0.5, abs=0.01)
    assert report.coverage[0.9]["All"] == pytest.approx(0.9, abs=0.01)
    hist = report.pit_histogram(10)
    assert max(abs(h - 0.1) for h in hist) < 0.01
    assert report.pit.shape == (n, 6)
    overconfident = evaluate_reconstructions([EpisodePrediction(y, mu, sigma / 2)])
    assert overconfident.coverage[0.9]["All"] < 0.7
    np.testing.assert_allclose(pit_gaussian(1.0, 1.0, 0.0), 1.0)


def test_reconstruct_helpers_follow_the_authors_indexing() -> None:
    pred = np.arange(5 * 4 * 2, dtype=float).reshape(5, 4, 2)
    np.testing.assert_array_equal(reconstruct_forecast(pred, 3), pred[:, 2])
    with pytest.raises(ValueError):
        reconstruct_forecast(pred, 0)
    with pytest.raises(ValueError):
        reconstruct_forecast(pred, 5)
    point = np.arange(20, dtype=float).reshape(10, 2)
    np.testing.assert_array_equal(reconstruct_point(point, 3), point[:-3])
    np.testing.assert_array_equal(reconstruct_point(point, 0), point)


def test_forecast_and_point_alignment_in_absolute_time() -> None:
    n, hist_len, horizon, t_d = 400, 100, 100, 10
    label = np.repeat(np.arange(n, dtype=float)[:, None], 6, axis=1)  # label value = its time index
    n_win = n - hist_len - horizon + 1
    t0 = hist_len - 1
    # a perfect forecaster: window j (last input t0 + j) forecasts label[t0 + j + 1 .. t0 + j + T]
    fc = np.stack([label[t0 + j + 1 : t0 + j + 1 + horizon] for j in range(n_win)])
    p = forecast_episode(label, fc, t_delay_steps=t_d, first_index=t0)
    np.testing.assert_array_equal(p.mean, p.label)
    np.testing.assert_array_equal(p.time_index, np.arange(hist_len + t_d - 1, n - horizon + t_d))  # L+t_d−1..N−T+t_d−1
    all_steps = forecast_episode(label, fc, np.ones_like(fc), t_delay_steps=t_d, first_index=t0, all_steps=True)
    assert all_steps.label.shape == (n_win, horizon, 6)
    np.testing.assert_array_equal(all_steps.mean, all_steps.label)
    # a perfect *current* estimator held for t_d samples lags the label by exactly t_d
    est = label[t0:]
    q = point_episode(label, est, t_delay_steps=t_d, first_index=t0)
    np.testing.assert_array_equal(q.label - q.mean, t_d)
    np.testing.assert_array_equal(q.time_index, np.arange(hist_len + t_d - 1, n))  # L+t_d−1..N−1
    # same pairs as the authors' label[t_d:] vs pred[:-t_d] on per-window labels
    np.testing.assert_array_equal(q.mean, reconstruct_point(est, t_d))
    np.testing.assert_array_equal(q.label, label[t0:][t_d:])
    with pytest.raises(ValueError, match="needs label index"):
        forecast_episode(label[:-1], fc, t_delay_steps=horizon, first_index=t0)


def test_input_validation() -> None:
    y = np.zeros((20, 6))
    with pytest.raises(ValueError, match="mean shape"):
        EpisodePrediction(y, np.zeros((20, 5)))
    with pytest.raises(ValueError, match="'std'"):
        EpisodePrediction(y, y, -np.ones((20, 6)))
    bad = y.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="'label'"):
        EpisodePrediction(bad, y, name="ep1")
    with pytest.raises(ValueError, match="mix"):
        evaluate_reconstructions([EpisodePrediction(y, y), EpisodePrediction(y, y, np.ones((20, 6)))])
    with pytest.raises(ValueError, match="std_o"):
        evaluate_reconstructions([EpisodePrediction(y, y)], norm={"mean_o": np.zeros(6), "std_o": np.zeros(6)})
