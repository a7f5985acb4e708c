"""estimator.data: normalisation statistics, windows, decomposition targets, episode split, loaders."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from estimator.data import (
    EpisodeArrays,
    NormStats,
    WindowDataset,
    WindowLoader,
    compute_norm_stats,
    decompose_targets,
    default_split,
    prepare_dataset,
    split_episodes,
)
from estimator.episodes import load_dataset, save_dataset
from estimator.signal import lowpass
from estimator.testing import synthetic_episode


def _arrays(n: int, seed: int, name: str = "e", session: str = "soft", n_joints: int = 6) -> EpisodeArrays:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 5 * n_joints)) * np.arange(1, 5 * n_joints + 1) + 3.0
    x[:, 4 * n_joints :] = rng.normal(size=n_joints)  # q0: constant over the episode
    wrench = rng.normal(size=(n, 6)) * 50 + 10
    return EpisodeArrays(name, session, x, wrench)


def test_norm_stats_match_pooled_float64_unbiased() -> None:
    eps = [_arrays(300, 0, "a"), _arrays(517, 1, "b"), _arrays(1000, 2, "c")]
    stats = compute_norm_stats(eps)
    dyn = np.concatenate([e.x[:, :24] for e in eps])
    np.testing.assert_allclose(stats.mean_i[:24], dyn.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats.std_i[:24], dyn.std(0, ddof=1), rtol=1e-6)
    w = np.concatenate([e.wrench for e in eps])
    np.testing.assert_allclose(stats.mean_o, w.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats.std_o, w.std(0, ddof=1), rtol=1e-6)
    q0 = np.stack([e.x[0, 24:] for e in eps])  # one initial pose per episode
    np.testing.assert_allclose(stats.mean_i[24:], q0.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats.std_i[24:], q0.std(0, ddof=1), rtol=1e-5)


def test_norm_stats_large_offset_is_stable_and_clamped() -> None:
    ep = _arrays(2000, 3)
    ep.x[:, 0] = 1e8 + np.random.default_rng(0).normal(size=2000)  # big offset, unit spread
    ep.x[:, 1] = 5.0  # constant -> clamped std
    stats = compute_norm_stats([ep], min_std=1e-6, q0_min_std=0.01)
    assert abs(stats.std_i[0] - ep.x[:, 0].std(ddof=1)) < 1e-3
    assert stats.std_i[1] == pytest.approx(1e-6)
    assert np.all(stats.std_i[24:] == pytest.approx(0.01))  # one episode: no spread of q0 -> floor


def test_zero_u_channels_are_skipped_per_episode() -> None:
    a, b = _arrays(400, 0, "a"), _arrays(400, 1, "b")
    b.x[:, 18:24] = 0.0  # no actuation recorded in b
    stats = compute_norm_stats([a, b])
    np.testing.assert_allclose(stats.mean_i[18:24], a.x[:, 18:24].mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats.mean_i[:18], np.concatenate([a.x, b.x])[:, :18].mean(0), rtol=1e-6)


def test_norm_stats_round_trip_and_validation() -> None:
    stats = compute_norm_stats([_arrays(200, 0)])
    again = NormStats.from_dict(stats.to_dict())
    for k in ("mean_i", "std_i", "mean_o", "std_o"):
        np.testing.assert_array_equal(getattr(again, k), getattr(stats, k))
    with pytest.raises(ValueError, match="std_o"):
        NormStats(stats.mean_i, stats.std_i, stats.mean_o, np.zeros(6))
    with pytest.raises(KeyError, match="mean_o"):
        NormStats.from_dict({"mean_i": [0.0] * 30, "std_i": [1.0] * 30})


def test_window_indexing_follows_authors() -> None:
    ep = _arrays(260, 0)
    stats = compute_norm_stats([ep])
    ds = WindowDataset([ep], stats, seq_len=100, pred_len=100, stride=1)
    assert len(ds) == 260 - 200 + 1
    s = 37
    x, y = ds[s]
    np.testing.assert_allclose(x.numpy(), stats.normalize_inputs(ep.x[s : s + 100]), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(y.numpy(), stats.normalize_outputs(ep.wrench[s + 100 : s + 200]), rtol=1e-5,
                               atol=1e-5)
    strided = WindowDataset([ep], stats, stride=10)
    assert strided.start.tolist() == list(range(0, 61, 10))


def test_short_episode_gives_no_windows_and_is_reported() -> None:
    long, short = _arrays(300, 0, "long"), _arrays(150, 1, "short")
    ds = WindowDataset([long, short], compute_norm_stats([long]))
    assert ds.windows_per_episode() == [101, 0]
    assert ds.skipped_episodes == ["short"]


def test_decomposition_targets_are_per_window_lowpass() -> None:
    y = torch.randn(3, 100, 6)
    trend, res = decompose_targets(y)
    torch.testing.assert_close(trend + res, y)
    np.testing.assert_allclose(trend.numpy(), lowpass(y.numpy().astype(np.float64), 1.0, 100.0, axis=1),
                               atol=1e-5)


def test_loader_counts_everything_and_is_seeded() -> None:
    ep = _arrays(500, 0)
    ds = WindowDataset([ep], compute_norm_stats([ep]))
    ev = WindowLoader(ds, batch_size=64, shuffle=False, drop_last=False)
    sizes = [len(b) for b in ev]
    assert sum(sizes) == len(ds) == ev.samples_returned == ev.n_samples and sizes[-1] == len(ds) % 64
    tr = WindowLoader(ds, batch_size=64, shuffle=True, seed=3, drop_last=True)
    tr.set_epoch(1)
    first = np.concatenate([b.start for b in tr])
    again = np.concatenate([b.start for b in tr])
    tr.set_epoch(2)
    other = np.concatenate([b.start for b in tr])
    assert len(first) == (len(ds) // 64) * 64
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    batch = next(iter(tr))
    assert batch.y_trend.shape == batch.y.shape == (64, 100, 6)


def _info(name: str, session: str, n: int, fmax: float) -> EpisodeArrays:
    ep = _arrays(n, hash(name) % 1000, name, session)
    ep.wrench[:] = 0.0
    ep.wrench[n // 2, 0] = fmax
    return ep


def test_default_split_maps_the_paper_rule() -> None:
    eps = [
        _info("soft0", "soft", 400, 100), _info("soft1", "soft", 900, 120), _info("soft2", "soft", 300, 90),
        _info("soft3", "soft", 500, 110),
        _info("stiff0", "stiff", 600, 700), _info("stiff1", "stiff", 1000, 200), _info("stiff2", "stiff", 700, 300),
        _info("stiff3", "stiff", 500, 250),
    ]
    split = default_split(eps)
    # soft: longest (soft1) + shortest (soft2); stiff: most extreme (stiff0) + longest (stiff1)
    assert set(split.test) == {"soft1", "soft2", "stiff0", "stiff1"}
    assert set(split.train) == {"soft0", "soft3", "stiff2", "stiff3"}
    assert not set(split.train) & set(split.test)


def test_default_split_keeps_a_globally_extreme_soft_episode() -> None:
    eps = [_info("s0", "soft", 400, 100), _info("s1", "soft", 900, 120), _info("s2", "soft", 300, 90),
           _info("s3", "soft", 500, 999), _info("t0", "stiff", 600, 700), _info("t1", "stiff", 1000, 200),
           _info("t2", "stiff", 700, 300)]
    split = default_split(eps)
    assert {"s1", "s3"} <= set(split.test) and "s2" not in split.test  # longest kept, shortest swapped out


def test_explicit_split_and_errors() -> None:
    eps = [_arrays(300, i, f"e{i}") for i in range(4)]
    split = split_episodes(eps, test=["e1"])
    assert split.train == ("e0", "e2", "e3") and split.test == ("e1",)
    with pytest.raises(KeyError, match="nope"):
        split_episodes(eps, test=["nope"])
    with pytest.raises(ValueError, match="both"):
        split_episodes(eps, test=["e1"], train=["e1", "e2"])
    with pytest.raises(ValueError, match="empty"):
        split_episodes(eps, test=["e0", "e1", "e2", "e3"])


def test_prepare_dataset_reads_records(tmp_path) -> None:
    episodes = [synthetic_episode(400, seed=i, session="soft" if i < 2 else "stiff", name=f"ep{i}") for i in range(3)]
    save_dataset(episodes, tmp_path)
    arrays = prepare_dataset(load_dataset(tmp_path))
    assert [a.name for a in arrays] == ["ep0", "ep1", "ep2"]
    assert [a.session for a in arrays] == ["soft", "soft", "stiff"]
    assert arrays[0].x.shape == (400, 30) and arrays[0].wrench.shape == (400, 6)
    assert arrays[0].u_offset.shape == (6,)
    only = prepare_dataset(load_dataset(tmp_path), names=["ep2"])
    assert [a.name for a in only] == ["ep2"]


def test_mixed_actuation_signals_are_refused_by_name():
    from estimator.data import DEFAULT_U_KIND, EpisodeArrays, common_u_kind

    x, w = np.zeros((10, 30)), np.zeros((10, 6))
    a = EpisodeArrays("soft-1", "soft", x, w)
    b = EpisodeArrays("load-1", "soft", x, w, u_kind="load_pressure_pa")
    assert common_u_kind([a], "t") == DEFAULT_U_KIND and common_u_kind([b], "t") == "load_pressure_pa"
    with pytest.raises(ValueError, match=r"u_kind.*load-1"):
        common_u_kind([a, b], "fdn train")
