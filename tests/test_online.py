"""estimator.online: replayed episodes match offline features and forecasts; warm-up; refresh; invalid input."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from numpy.lib.stride_tricks import sliding_window_view

from estimator.data import compute_norm_stats
from estimator.forecaster import Forecaster
from estimator.models.fdn import FDN
from estimator.models.fdn_config import FDNConfig
from estimator.online import StreamingEstimator
from estimator.signal import CausalInputFilter, preprocess_episode
from estimator.testing import synthetic_episode

TINY = FDNConfig(d_model=16, d_ff=32, n_heads=2, e_layers=1, n_filters=4, init="pytorch")
N = 360


@pytest.fixture(scope="module")
def setup():
    torch.set_num_threads(1)
    episodes = [synthetic_episode(N, seed=s, session="soft" if s % 2 else "stiff") for s in (1, 2, 3)]
    prepared = [preprocess_episode(e) for e in episodes]
    stats = compute_norm_stats([(p.x, p.wrench) for p in prepared])
    forecaster = Forecaster(FDN(TINY, seed=0).eval(), TINY, stats)
    return episodes, prepared, forecaster


def _offline_windows(x: np.ndarray, L: int = 100) -> np.ndarray:
    return np.ascontiguousarray(sliding_window_view(x, L, axis=0).transpose(0, 2, 1))  # (N-L+1, L, 5n)


def test_replayed_episode_matches_offline_features_and_forecasts(setup) -> None:
    episodes, prepared, fc = setup
    ep, off = episodes[0], prepared[0]
    est = StreamingEstimator(fc, n_streams=1, t_delay_s=0.1, u_offset=off.u_offset)
    feats, means, stds, warm = [], [], [], []
    for i in range(ep.n_samples):
        r = est.update(ep.q[i], ep.u[i])
        feats.append(est.history()[0, -1].copy())
        means.append(r.mean)
        stds.append(r.std)
        warm.append(bool(r.warm))
    np.testing.assert_allclose(np.array(feats), off.x, rtol=1e-5, atol=1e-5)  # same code path: in fact bit-equal
    offline = fc.forecast(_offline_windows(off.x))
    std_o = fc.norm_stats.std_o
    online_mean = np.array(means[99:]) / std_o
    online_std = np.array(stds[99:]) / std_o
    np.testing.assert_allclose(online_mean, offline.mean[:, 9] / std_o, rtol=0, atol=1e-5)
    np.testing.assert_allclose(online_std, offline.std[:, 9] / std_o, rtol=0, atol=1e-5)
    assert warm[:99] == [False] * 99 and all(warm[99:])
    # before warm-up: the constant predictor (training mean/std)
    np.testing.assert_allclose(means[0], fc.norm_stats.mean_o, rtol=1e-6)
    np.testing.assert_allclose(stds[50], fc.norm_stats.std_o, rtol=1e-6)


def test_batched_streams_equal_single_streams_and_reset(setup) -> None:
    episodes, prepared, fc = setup
    est = StreamingEstimator(fc, n_streams=3, t_delay_s=1.0, u_offset=np.stack([p.u_offset for p in prepared]))
    out = [est.update(np.stack([e.q[i] for e in episodes]), np.stack([e.u[i] for e in episodes]))
           for i in range(N)]
    for k, p in enumerate(prepared):
        offline = fc.forecast(_offline_windows(p.x)).mean[:, 99]
        got = np.array([o.mean[k] for o in out[99:]])
        np.testing.assert_allclose(got / fc.norm_stats.std_o, offline / fc.norm_stats.std_o, atol=1e-5)
    est.reset([1])
    r = est.update(np.stack([e.q[0] for e in episodes]), np.stack([e.u[0] for e in episodes]))
    assert r.warm.tolist() == [True, False, True]
    np.testing.assert_allclose(r.mean[1], fc.norm_stats.mean_o, rtol=1e-6)


def test_refresh_period_indexes_into_the_last_forecast(setup) -> None:
    episodes, prepared, fc = setup
    ep, off = episodes[1], prepared[1]
    k, d = 5, 10
    est = StreamingEstimator(fc, t_delay_s=d / 100, refresh_period=k, u_offset=off.u_offset)
    res = [est.update(ep.q[i], ep.u[i]) for i in range(N)]
    offline = fc.forecast(_offline_windows(off.x)).mean  # window w ends at sample w + 99
    refreshed = [i for i in range(N) if res[i].refreshed]
    assert refreshed[:3] == [99, 104, 109] and est.n_forecasts == len(refreshed)
    for i in range(99, N):
        made = max(j for j in refreshed if j <= i)
        expected = offline[made - 99, d - 1 + (i - made)]
        np.testing.assert_allclose(res[i].mean / fc.norm_stats.std_o, expected / fc.norm_stats.std_o, atol=1e-5)
    with pytest.raises(ValueError, match="refresh_period"):
        StreamingEstimator(fc, t_delay_s=1.0, refresh_period=2)


def test_stagger_spreads_refreshes(setup) -> None:
    episodes, _, fc = setup
    est = StreamingEstimator(fc, n_streams=4, refresh_period=4, stagger=True)
    counts = []
    for i in range(140):
        r = est.update(np.tile(episodes[0].q[i], (4, 1)), np.tile(episodes[0].u[i], (4, 1)))
        counts.append(int(r.refreshed.sum()))
    assert counts[99] == 4 and max(counts[104:]) == 1  # after the first forecast: one stream per tick


def test_nan_and_missing_samples_are_held_flagged_and_never_nan(setup) -> None:
    episodes, prepared, fc = setup
    ep, off = episodes[2], prepared[2]
    clean = StreamingEstimator(fc, u_offset=off.u_offset)
    dirty = StreamingEstimator(fc, u_offset=off.u_offset, invalid_std_factor=3.0)
    bad = {150, 151, 200}
    missing = {250}
    for i in range(N):
        c = clean.update(ep.q[i], ep.u[i])
        if i in bad:
            q = ep.q[i].copy()
            q[2] = np.nan
            u = ep.u[i].copy()
            u[0] = np.inf
            r = dirty.update(q, u)
        elif i in missing:
            r = dirty.update(None, None)
        else:
            r = dirty.update(ep.q[i], ep.u[i])
        assert np.isfinite(r.mean).all() and np.isfinite(r.std).all()
        if i < 150:
            np.testing.assert_array_equal(r.mean, c.mean)
        if i in bad or i in missing:
            assert not r.valid and r.degraded
        if 200 <= i < 299:  # history holds held samples -> inflated std
            assert r.degraded
    assert not r.degraded and r.valid
    # the invalid samples were replaced by the last valid ones: features equal an offline run on held inputs
    q_h, u_h = ep.q.copy(), ep.u.copy()
    for i in sorted(bad | missing):
        q_h[i], u_h[i] = q_h[i - 1], u_h[i - 1]
    held = CausalInputFilter(1, 6, u_offset=off.u_offset).update(q_h[None], u_h[None])[0]
    np.testing.assert_allclose(dirty.history()[0], held[-100:], rtol=1e-12, atol=1e-9)


def test_invalid_before_first_sample_stays_cold(setup) -> None:
    episodes, _, fc = setup
    est = StreamingEstimator(fc)
    r = est.update(np.full(6, np.nan), np.zeros(6))
    assert not r.warm and not r.valid
    assert np.isfinite(r.mean).all()
    est.update(episodes[0].q[0], episodes[0].u[0])
    np.testing.assert_array_equal(est.features.q0[0], episodes[0].q[0])  # q0 from the first VALID sample
    with pytest.raises(ValueError, match=r"\(1, 6\)"):
        est.update(np.zeros(5), np.zeros(5))


def test_single_stream_fields_are_squeezed_consistently(setup) -> None:
    episodes, prepared, fc = setup
    ep = episodes[0]
    one = StreamingEstimator(fc, u_offset=prepared[0].u_offset)
    r = one.update(ep.q[0], ep.u[0])
    assert r.mean.shape == (6,) and r.std.shape == (6,)
    for flag in (r.warm, r.valid, r.degraded, r.refreshed):
        assert isinstance(flag, np.ndarray) and flag.shape == () and flag.dtype == bool
    batched = StreamingEstimator(fc, u_offset=prepared[0].u_offset).update(ep.q[:1], ep.u[:1])
    assert batched.mean.shape == (1, 6) and batched.warm.shape == (1,) and batched.valid.shape == (1,)


def test_rebased_u_offset_reproduces_the_offline_features_and_forecasts(setup) -> None:
    episodes, prepared, fc = setup
    ep, off = episodes[0], prepared[0]
    ref = StreamingEstimator(fc, n_streams=2, t_delay_s=0.1, u_offset=off.u_offset)
    est = StreamingEstimator(fc, n_streams=2, t_delay_s=0.1)  # offset 0, learnt later
    q2, u2 = np.stack([ep.q, ep.q], axis=1), np.stack([ep.u, ep.u], axis=1)
    for i in range(150):
        ref.update(q2[i], u2[i])
        est.update(q2[i], u2[i])
    est.rebase_u_offset(off.u_offset, [1])
    for i in range(150, 200):
        a, b = ref.update(q2[i], u2[i]), est.update(q2[i], u2[i])
    np.testing.assert_allclose(est.history()[1], ref.history()[1], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(b.mean[1], a.mean[1], rtol=1e-5, atol=1e-4)
    assert np.abs(est.history()[0] - ref.history()[0]).max() > 1.0  # stream 0 kept its (wrong) zero offset
    mean, std = est.horizon_estimate((0.1, 0.5))
    assert mean.shape == (2, 2, 6) and std.shape == (2, 2, 6)
    np.testing.assert_allclose(mean[:, 0], b.mean)


def test_masked_update_leaves_the_other_streams_untouched(setup) -> None:
    episodes, prepared, fc = setup
    offs = np.stack([p.u_offset for p in prepared[:2]])
    both = StreamingEstimator(fc, n_streams=2, refresh_period=3, stagger=True, u_offset=offs)
    singles = [StreamingEstimator(fc, refresh_period=3, u_offset=o) for o in offs]
    singles[1]._phase[:] = 1  # stream 1's stagger phase
    lag = 37  # stream 1 starts 37 ticks late: it consumes only when selected
    for i in range(N):
        q = np.stack([episodes[0].q[i], episodes[1].q[max(i - lag, 0)]])
        u = np.stack([episodes[0].u[i], episodes[1].u[max(i - lag, 0)]])
        r = both.update(q, u, stream_ids=None if i >= lag else [0])
        a = singles[0].update(q[0], u[0])
        np.testing.assert_allclose(r.mean[0], a.mean, rtol=1e-6, atol=1e-5)  # batched float32 forward
        if i >= lag:
            b = singles[1].update(q[1], u[1])
            np.testing.assert_allclose(r.mean[1], b.mean, rtol=1e-6, atol=1e-5)
            assert r.warm[1] == b.warm and r.valid[1] == b.valid
    np.testing.assert_allclose(both.history()[1], singles[1].history()[0], rtol=1e-12)
